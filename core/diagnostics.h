// Diagnostics of a calibration: how well the geometry determines it, what
// the data say about the declared installation, and repeated points.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "core/model.h"
#include "core/point_pair.h"
#include "core/status.h"
#include "core/stop_poller.h"

namespace handclasp {

// The constrained model's tilt against the unconstrained (SO(3)) fit's.
struct InstallationCheck {
  double declared_tilt_deg = 0;
  double estimated_tilt_deg = 0;
  double ci95_deg = 0;  // 95% half-width of the estimated tilt
  // The declared tilt lies inside the 99% region of the estimate (99% so
  // that a correct declaration is reported inconsistent in ~1% of sets).
  bool consistent = true;
};

struct Diagnostics {
  int redundancy = 0;  // 3n - k over the points used
  // sqrt(max/min eigenvalue) of the information of the centred problem, with
  // the rotation part scaled by the points' RMS radius: ~1-2 for a good 3-D
  // spread, large when some parameter is barely determined.
  double condition_number = 0;
  // Plain words when condition_number is poor, e.g. "rotation about the axis
  // (0.00, 0.71, 0.71) of robot 1 is weakly determined: ...".
  std::optional<std::string> weakest_direction;
  // Repeated positions (a double push or a forgotten move), over all input
  // points: a point within tol::kDuplicate_mm in both frames of an earlier
  // point repeats it (grouped as in position_groups.h: each point against its
  // group's first point). Counts, and the first tol::kMaxDuplicateExamples
  // (first point, repeat) index pairs in input order of the repeat.
  int duplicate_count = 0;      // points that repeat an earlier position
  int duplicate_positions = 0;  // positions that are repeated
  std::vector<std::pair<int, int>> duplicate_points;
  std::optional<InstallationCheck> installation_check;  // constrained models only
};

// `use` marks the points the fit used (all when empty); `check_use` the
// points the installation check fits over SO(3) (all when empty). They
// differ after a robust fit: its outliers were judged under the declared
// model, and a wrong model makes good points look bad, so the check leaves
// out only what an SO(3) robust fit rejects. sigma_mm as in SolveOptions.
// Warnings in plain words are appended to `warnings`. O(n): the duplicates
// through a spatial hash, the installation check with closed forms. Polls
// `stop` and returns its status when it says stop. Precondition: the points
// passed ValidateCoordinates.
StatusOr<Diagnostics> Diagnose(const PointPairs& points, const Model& model,
                               const std::vector<bool>& use, const std::vector<bool>& check_use,
                               const Eigen::Matrix3d& b1_R_b2, std::optional<double> sigma_mm,
                               std::vector<std::string>& warnings, StopPoller& stop);

}  // namespace handclasp
