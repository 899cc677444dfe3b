// Shared helpers for the core tests: an Eigen matcher in the style of manif's
// EXPECT_EIGEN_NEAR (absolute near zero, relative elsewhere, prints both
// matrices and their difference) and seeded random rotations and points.
#pragma once

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <random>
#include <sstream>

#include "core/point_pair.h"

namespace handclasp::testing {

template <typename A, typename B>
::testing::AssertionResult EigenNear(const char* a_expr, const char* b_expr, const char*,
                                     const Eigen::MatrixBase<A>& a, const Eigen::MatrixBase<B>& b,
                                     double tol) {
  if (a.rows() != b.rows() || a.cols() != b.cols()) {
    return ::testing::AssertionFailure() << a_expr << " and " << b_expr << " differ in shape";
  }
  const double scale = std::max(1.0, std::max(a.cwiseAbs().maxCoeff(), b.cwiseAbs().maxCoeff()));
  const double diff = (a - b).cwiseAbs().maxCoeff();
  if (diff <= tol * scale) return ::testing::AssertionSuccess();
  std::ostringstream os;
  os.precision(17);
  os << a_expr << " vs " << b_expr << ": max |diff| " << diff << " > " << tol << " * " << scale
     << "\n"
     << a_expr << " =\n"
     << a << "\n"
     << b_expr << " =\n"
     << b << "\ndiff =\n"
     << (a - b);
  return ::testing::AssertionFailure() << os.str();
}

#define EXPECT_EIGEN_NEAR(a, b, tol) EXPECT_PRED_FORMAT3(::handclasp::testing::EigenNear, a, b, tol)
#define ASSERT_EIGEN_NEAR(a, b, tol) ASSERT_PRED_FORMAT3(::handclasp::testing::EigenNear, a, b, tol)

inline Eigen::Matrix3d RandomRotation(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::Quaterniond q(n(rng), n(rng), n(rng), n(rng));
  q.normalize();
  return q.toRotationMatrix();
}

inline double Uniform(std::mt19937_64& rng, double lo, double hi) {
  return std::uniform_real_distribution<double>(lo, hi)(rng);
}

// n points in a 1.2 m x 1.2 m x 0.8 m box in robot 1's frame, mapped exactly
// into robot 2's frame by p2 = R^T (p1 - t).
inline PointPairs ExactPoints(std::mt19937_64& rng, int n, const Eigen::Matrix3d& b1_R_b2,
                              const Eigen::Vector3d& b1_t_b2_mm) {
  PointPairs points(n);
  for (auto& p : points) {
    p.b1_p_mm =
        Eigen::Vector3d(Uniform(rng, 200, 1400), Uniform(rng, -600, 600), Uniform(rng, 200, 1000));
    p.b2_p_mm = b1_R_b2.transpose() * (p.b1_p_mm - b1_t_b2_mm);
  }
  return points;
}

}  // namespace handclasp::testing
