// Input checks that run before any solve, so that nothing malformed reaches
// Ceres (which aborts the process on misuse) and every refusal says what to do.
#pragma once

#include "core/model.h"
#include "core/point_pair.h"
#include "core/status.h"

namespace handclasp {

// kInvalidArgument / kNonFinite or kOutOfRange naming the row and field
// ("p1_x" .. "p2_z"), or OK.
Status ValidateCoordinates(const PointPairs& points);

// Minimum number of distinct handclasp positions that can determine the family
// (2 for the 1-DOF families, 3 for the others).
int MinimumPoints(const RotationFamily& family);

// Everything the `optimal` estimator needs: finite, in-range coordinates;
// at least MinimumPoints rows; enough distinct positions; and a spread that
// determines the family's angles:
//   kAboutZ    some pair of points differs across the rotation axis (points on
//              one vertical line leave the rotation about z undetermined;
//              collinear horizontal points are fine);
//   kKnownTilt the points are not all on one line (a line and a known tilt
//              leave two mirror solutions about the line);
//   kFree      the points are not all on one line.
//
// Linear in the number of points: the distinct-position count stops once
// enough positions are found (at most MinimumPoints scans), and the spread is
// read from the 3 x 3 scatter matrix, with an exact SVD only near the rank
// threshold.
Status ValidateForFamily(const PointPairs& points, const RotationFamily& family);

// ValidateForFamily without the coordinate checks, for subsets of points that
// passed them already (the robust estimator's minimal subsets and inlier sets,
// the installation check's points): count, distinct positions, spread.
Status ValidateGeometryForFamily(const PointPairs& points, const RotationFamily& family);

// The paper's 12-unknown linear fit needs at least 4 points that are not all
// in one plane (in robot 2's frame), whatever the family.
Status ValidateForLinearFit(const PointPairs& points);

}  // namespace handclasp
