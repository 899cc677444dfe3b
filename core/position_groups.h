// Repeated handclasp positions in linear time, for the diagnostics' duplicate
// report (and anything else that asks "which points are the same position").
//
// Groups are formed as the pairwise checks always formed them (leader
// clustering in input order): a point within tol_mm of an earlier group
// leader in both frames joins the first such leader's group; otherwise it
// leads a new group. So leaders are pairwise apart (in at least one frame),
// and every point lies within tol_mm of its leader in both frames.
//
// Instead of comparing every pair, leaders are kept in a spatial hash: cells
// of 2 tol_mm in robot 1's frame (a point's neighbours lie in the 8 cells its
// tol_mm box touches) and, inside those, in robot 2's frame, so a point is
// compared only with the leaders close to it in both frames. Leaders that
// close are pairwise apart, so there are few of them whatever the layout: O(n)
// expected time and memory, also for 100,000 pushes of one position.
#pragma once

#include <vector>

#include "core/point_pair.h"
#include "core/status.h"
#include "core/stop_poller.h"

namespace handclasp {

struct PositionGroups {
  // Per input point, the index of its group's leader (its own for a leader).
  std::vector<int> leader;
  int groups = 0;
  // Points that repeat an earlier position: n - groups.
  int repeated_points() const { return static_cast<int>(leader.size()) - groups; }
};

// Precondition: every coordinate passed ValidateCoordinates (finite, at most
// tol::kMaxAbsCoordinate_mm) and tol_mm >= tol::kCoincident_mm (1e-3). Stops with the poller's
// status when it says so.
StatusOr<PositionGroups> GroupPositions(const PointPairs& points, double tol_mm, StopPoller& stop);

}  // namespace handclasp
