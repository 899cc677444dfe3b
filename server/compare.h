// Comparison of two calibrations b1_T_b2 = (R, t): how far apart they put the
// same point.
#pragma once

#include <grpcpp/grpcpp.h>

#include <Eigen/Core>

#include "db/store.h"
#include "handclasp/v1/handclasp.pb.h"

namespace handclasp::server {

namespace v1 = ::handclasp::v1;

struct MaxDisplacement {
  double max_mm = 0.0;                                // the maximum value
  Eigen::Vector3d b2_p_mm = Eigen::Vector3d::Zero();  // where it is attained
};

// max over |p| <= radius_mm of |(a_R - b_R) p + (a_t - b_t)|: the largest
// difference, in robot 1's frame, between the images of one robot-2 point p
// under the two calibrations, over the ball of that radius about the origin.
//
// Exact. f(p) = |A p + d|^2 is convex, so the maximum over the ball is on the
// sphere |p| = r. With M = A^T A = V diag(lambda) V^T, c = A^T d, the
// maximiser satisfies (mu I - M) p = c with mu >= lambda_max (the global
// optimality condition of the trust-region subproblem), i.e.
//   q_i = c'_i / (mu - lambda_i),  sum_i q_i^2 = r^2,   q = V^T p, c' = V^T c,
// solved for mu by bisection on (lambda_max, lambda_max + |c| / r]. In the
// "hard case" (c orthogonal to the top eigenspace, which is generic here since
// M = 2(1 - cos theta)(I - n n^T) has a double top eigenvalue), mu =
// lambda_max and the missing length is put into the top eigenspace.
// Precondition: radius_mm >= 0 and finite, inputs finite.
MaxDisplacement MaxDisplacementOverBall(const Eigen::Matrix3d& a_R, const Eigen::Vector3d& a_t_mm,
                                        const Eigen::Matrix3d& b_R, const Eigen::Vector3d& b_t_mm,
                                        double radius_mm);

// CompareCalibrations' answer for two stored calibrations: translation and
// rotation change, e_tran / e_rot and the largest displacement over the ball
// of `radius` mm (MaxDisplacementOverBall); FAILED_PRECONDITION when a
// stored rotation is not orthonormal.
grpc::Status CompareStored(const db::Calibration& a, const db::Calibration& b, double radius,
                           v1::CompareCalibrationsResponse* response);

}  // namespace handclasp::server
