#include "core/validation.h"

#include <Eigen/SVD>
#include <cmath>
#include <sstream>
#include <string>
#include <vector>

#include "core/rotation.h"
#include "core/tolerances.h"

namespace handclasp {
namespace {

const char* const kFieldNames[6] = {"p1_x", "p1_y", "p1_z", "p2_x", "p2_y", "p2_z"};

std::string Mm(double v) {
  std::ostringstream os;
  os.precision(6);
  os << v << " mm";
  return os.str();
}

// Rows of the centred coordinates in one frame, as an n x 3 matrix.
Eigen::MatrixX3d Centred(const PointPairs& points, bool robot1) {
  Eigen::MatrixX3d x(points.size(), 3);
  for (size_t i = 0; i < points.size(); ++i) {
    x.row(i) = (robot1 ? points[i].b1_p_mm : points[i].b2_p_mm).transpose();
  }
  x.rowwise() -= x.colwise().mean();
  return x;
}

// Singular values of the centred spread (descending), i.e. sqrt(n) times the
// RMS extent along the principal directions.
Eigen::Vector3d Spread(const PointPairs& points, bool robot1) {
  Eigen::JacobiSVD<Eigen::MatrixX3d> svd(Centred(points, robot1));
  return svd.singularValues();
}

// Rows i < j that are the same handclasp in both frames.
bool SamePosition(const PointPair& a, const PointPair& b) {
  return (a.b1_p_mm - b.b1_p_mm).norm() < tol::kCoincident_mm &&
         (a.b2_p_mm - b.b2_p_mm).norm() < tol::kCoincident_mm;
}

int CountDistinct(const PointPairs& points, std::vector<int>* first_duplicate_pair) {
  std::vector<bool> duplicate(points.size(), false);
  int distinct = 0;
  for (size_t i = 0; i < points.size(); ++i) {
    if (duplicate[i]) continue;
    ++distinct;
    for (size_t j = i + 1; j < points.size(); ++j) {
      if (!duplicate[j] && SamePosition(points[i], points[j])) {
        duplicate[j] = true;
        if (first_duplicate_pair->empty()) {
          *first_duplicate_pair = {static_cast<int>(i), static_cast<int>(j)};
        }
      }
    }
  }
  return distinct;
}

Status CheckCountAndDistinct(const PointPairs& points, int need, const std::string& who) {
  const int n = static_cast<int>(points.size());
  if (n < need) {
    return FailedPrecondition(ErrorKind::kTooFewPoints,
                              who + " needs at least " + std::to_string(need) +
                                  " handclasp points, got " + std::to_string(n));
  }
  std::vector<int> pair;
  const int distinct = CountDistinct(points, &pair);
  if (distinct < need) {
    return FailedPrecondition(
        ErrorKind::kCoincidentPoints,
        "only " + std::to_string(distinct) + " distinct handclasp position" +
            (distinct == 1 ? "" : "s") + " among " + std::to_string(n) + " points (points " +
            std::to_string(pair[0] + 1) + " and " + std::to_string(pair[1] + 1) +
            " coincide within " + Mm(tol::kCoincident_mm) + "); " + who + " needs " +
            std::to_string(need) + " distinct positions: move the robots to new positions");
  }
  return Status::Ok();
}

bool Collinear(const Eigen::Vector3d& s) { return s[1] <= tol::kRelativeRank * s[0]; }
bool Coplanar(const Eigen::Vector3d& s) { return s[2] <= tol::kRelativeRank * s[0]; }

// RMS distance from the rotation axis (z of that robot) relative to the total
// spread: zero when every point lies on one line parallel to z.
bool OnVerticalLine(const PointPairs& points, bool robot1) {
  const Eigen::MatrixX3d x = Centred(points, robot1);
  const double horizontal = x.leftCols<2>().norm();
  return horizontal <= tol::kRelativeRank * x.norm();
}

}  // namespace

Status ValidateCoordinates(const PointPairs& points) {
  for (size_t i = 0; i < points.size(); ++i) {
    for (int k = 0; k < 6; ++k) {
      const double v = k < 3 ? points[i].b1_p_mm[k] : points[i].b2_p_mm[k - 3];
      const std::string where = "point " + std::to_string(i + 1) + ", " + kFieldNames[k];
      if (!std::isfinite(v)) {
        return InvalidArgument(ErrorKind::kNonFinite, where + ": coordinate is not a finite number",
                               static_cast<int>(i), kFieldNames[k]);
      }
      if (std::abs(v) > tol::kMaxAbsCoordinate_mm) {
        return InvalidArgument(
            ErrorKind::kOutOfRange,
            where + ": " + Mm(v) + " is beyond the 100 m limit " + "(coordinates are millimetres)",
            static_cast<int>(i), kFieldNames[k]);
      }
    }
  }
  return Status::Ok();
}

int MinimumPoints(const RotationFamily& family) {
  return family.kind == FamilyKind::kAboutZ ? 2 : 3;
}

Status ValidateForFamily(const PointPairs& points, const RotationFamily& family) {
  if (Status s = ValidateCoordinates(points); !s.ok()) return s;
  const std::string who = "the " + family.Describe() + " model";
  if (Status s = CheckCountAndDistinct(points, MinimumPoints(family), who); !s.ok()) return s;

  switch (family.kind) {
    case FamilyKind::kAboutZ:
      for (const bool robot1 : {true, false}) {
        if (OnVerticalLine(points, robot1)) {
          return FailedPrecondition(
              ErrorKind::kDegenerateGeometry,
              std::string("all points lie on one vertical line (parallel to robot ") +
                  (robot1 ? "1" : "2") +
                  "'s z axis), so the rotation about z is undetermined; add a point that is "
                  "offset horizontally from that line");
        }
      }
      return Status::Ok();
    case FamilyKind::kKnownTilt:
    case FamilyKind::kFree:
      for (const bool robot1 : {true, false}) {
        if (Collinear(Spread(points, robot1))) {
          return FailedPrecondition(
              ErrorKind::kDegenerateGeometry,
              std::string("all points lie on one line (in robot ") + (robot1 ? "1" : "2") +
                  "'s frame), so the rotation about that line is undetermined" +
                  (family.kind == FamilyKind::kKnownTilt
                       ? " (the known tilt leaves two mirror-image solutions)"
                       : "") +
                  "; add a point off the line");
        }
      }
      return Status::Ok();
  }
  return Status::Ok();
}

Status ValidateForLinearFit(const PointPairs& points) {
  if (Status s = ValidateCoordinates(points); !s.ok()) return s;
  const std::string who = "the paper's 12-unknown linear fit";
  if (Status s = CheckCountAndDistinct(points, 4, who); !s.ok()) return s;
  if (Coplanar(Spread(points, false))) {
    return FailedPrecondition(
        ErrorKind::kDegenerateGeometry,
        "all points lie in one plane (in robot 2's frame), which leaves the paper's "
        "12-unknown linear fit undetermined; add a point off the plane or use "
        "--method optimal");
  }
  return Status::Ok();
}

}  // namespace handclasp
