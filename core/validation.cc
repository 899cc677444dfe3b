#include "core/validation.h"

#include <Eigen/Eigenvalues>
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

const Eigen::Vector3d& Position(const PointPair& p, bool robot1) {
  return robot1 ? p.b1_p_mm : p.b2_p_mm;
}

// The centred second moments of one frame, S = sum (p_i - c)(p_i - c)^T:
// O(n), no n x 3 copy.
Eigen::Matrix3d Scatter(const PointPairs& points, bool robot1) {
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const auto& p : points) c += Position(p, robot1);
  c /= static_cast<double>(points.size());
  Eigen::Matrix3d s = Eigen::Matrix3d::Zero();
  for (const auto& p : points) {
    const Eigen::Vector3d d = Position(p, robot1) - c;
    s.noalias() += d * d.transpose();
  }
  return s;
}

// Singular values of the centred spread (descending), i.e. sqrt(n) times the
// RMS extent along the principal directions. Exact SVD of the n x 3 matrix
// (a QR first, so O(n)): the rank tests below compare s2 or s3 with 1e-9 s1,
// and squared (as eigenvalues of the scatter matrix) that ratio is below
// double precision.
Eigen::Vector3d Spread(const PointPairs& points, bool robot1) {
  Eigen::JacobiSVD<Eigen::MatrixX3d> svd(Centred(points, robot1));
  Eigen::Vector3d s = Eigen::Vector3d::Zero();
  s.head(svd.singularValues().size()) = svd.singularValues();
  return s;
}

// Whether the `axis`-th singular value of the spread (1 = second, 2 = third)
// is at most kRelativeRank times the first. A fast answer from the 3 x 3
// scatter matrix when the layout is far from that (the eigenvalue ratio above
// kClearlyFullRank, where its rounding, at most ~n * 1e-16 of the largest, cannot
// matter); the exact SVD only near the threshold.
bool ThinAlong(const PointPairs& points, bool robot1, int axis) {
  constexpr double kClearlyFullRank = 1e-8;  // (s_axis / s1)^2; the test is at 1e-18
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(Scatter(points, robot1),
                                                           Eigen::EigenvaluesOnly);
  const Eigen::Vector3d& l = eig.eigenvalues();  // ascending
  if (l[2] > 0 && l[2 - axis] > kClearlyFullRank * l[2]) return false;
  const Eigen::Vector3d s = Spread(points, robot1);
  return s[axis] <= tol::kRelativeRank * s[0];
}

bool SamePosition(const PointPair& a, const PointPair& b) {
  return (a.b1_p_mm - b.b1_p_mm).norm() < tol::kCoincident_mm &&
         (a.b2_p_mm - b.b2_p_mm).norm() < tol::kCoincident_mm;
}

// Distinct positions, counted as the pairwise version always did: in input
// order, a point that is not the same position as an earlier leader leads a
// new group and absorbs every later point at its position. Counting stops once
// `need` leaders are found, so at most `need` (2 or 4) scans of the points run:
// O(need * n), and the count is exact whenever it is below `need`, the only
// case in which the caller reports it. `first_pair` gets the first coincident
// pair (the first leader that absorbs a point, and that point) in that case.
int CountDistinctUpTo(const PointPairs& points, int need, std::vector<int>* first_pair) {
  std::vector<bool> absorbed(points.size(), false);
  int distinct = 0;
  for (size_t i = 0; i < points.size(); ++i) {
    if (absorbed[i]) continue;
    if (++distinct >= need) return distinct;
    for (size_t j = i + 1; j < points.size(); ++j) {
      if (!absorbed[j] && SamePosition(points[i], points[j])) {
        absorbed[j] = true;
        if (first_pair->empty()) *first_pair = {static_cast<int>(i), static_cast<int>(j)};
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
  const int distinct = CountDistinctUpTo(points, need, &pair);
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

bool Collinear(const PointPairs& points, bool robot1) { return ThinAlong(points, robot1, 1); }
bool Coplanar(const PointPairs& points, bool robot1) { return ThinAlong(points, robot1, 2); }

// RMS distance from the rotation axis (z of that robot) relative to the total
// spread: zero when every point lies on one line parallel to z.
bool OnVerticalLine(const PointPairs& points, bool robot1) {
  const Eigen::Matrix3d s = Scatter(points, robot1);
  const double horizontal2 = s(0, 0) + s(1, 1);
  return std::sqrt(horizontal2) <= tol::kRelativeRank * std::sqrt(s.trace());
}

}  // namespace

Status ValidateCoordinates(const PointPairs& points) {
  for (size_t i = 0; i < points.size(); ++i) {
    for (int k = 0; k < 6; ++k) {
      const double v = k < 3 ? points[i].b1_p_mm[k] : points[i].b2_p_mm[k - 3];
      // The message only on failure: this loop runs over every coordinate.
      auto where = [&] { return "point " + std::to_string(i + 1) + ", " + kFieldNames[k]; };
      if (!std::isfinite(v)) {
        return InvalidArgument(ErrorKind::kNonFinite,
                               where() + ": coordinate is not a finite number", static_cast<int>(i),
                               kFieldNames[k]);
      }
      if (std::abs(v) > tol::kMaxAbsCoordinate_mm) {
        return InvalidArgument(ErrorKind::kOutOfRange,
                               where() + ": " + Mm(v) + " is beyond the 100 m limit " +
                                   "(coordinates are millimetres)",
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
  return ValidateGeometryForFamily(points, family);
}

Status ValidateGeometryForFamily(const PointPairs& points, const RotationFamily& family) {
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
        if (Collinear(points, robot1)) {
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
  if (Coplanar(points, false)) {
    return FailedPrecondition(
        ErrorKind::kDegenerateGeometry,
        "all points lie in one plane (in robot 2's frame), which leaves the paper's "
        "12-unknown linear fit undetermined; add a point off the plane or use "
        "--method optimal");
  }
  return Status::Ok();
}

}  // namespace handclasp
