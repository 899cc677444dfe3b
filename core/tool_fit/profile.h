// The profile of the joint problem over the rotation (core/tool_fit.h).
//
// With the offsets written as nominal + d_k, the residual of handclasp i is
//   r_i = q1_i + R1_i d1 - R (q2_i + R2_i d2) - t,
// q_k the nominal tip points. For a fixed rotation R it is linear in (t, d1,
// d2): the best t is the mean of the rest, and after centring (u, v the
// centred tips, P, Q the centred flange rotations)
//   cost(R) = min_d sum |u_i - R v_i + P_i d1 - R Q_i d2|^2 + sum_k lambda_k |d_k|^2
//           = |a|^2 - g^T N^+ g,
// where |a|^2, g and N depend on R only linearly through nine moment tensors
// summed once over the points (vec(P^T R Q) = (Q^T (x) P^T) vec R and the
// like). So one evaluation costs O(1) at any number of points, which is what
// makes a dense global search over the family's angles affordable. N^+ is the
// pseudo-inverse: directions of d the data cannot see (all flange
// orientations sharing an axis) get d = 0, i.e. the nominal value.
#pragma once

#include <Eigen/Core>
#include <array>
#include <vector>

#include "core/tool_fit.h"

namespace handclasp::tool_fit {

// The handclasps in the form the profile and the reports use.
struct JointData {
  std::vector<Eigen::Vector3d> q1_mm, q2_mm;  // nominal tips
  std::vector<Eigen::Matrix3d> r1, r2;        // flange orientations
  int size() const { return static_cast<int>(q1_mm.size()); }
};
JointData MakeJointData(const FlangePoseList& poses, const Eigen::Vector3d& nominal1_mm,
                        const Eigen::Vector3d& nominal2_mm);

// Which offsets are unknowns, and the prior weights lambda_k = s^2 / sigma_k^2
// (unit-s information of the prior; 0 = free).
struct Unknowns {
  std::array<bool, 2> estimate = {false, false};
  std::array<double, 2> prior_weight = {0.0, 0.0};
  int count() const { return 3 * (static_cast<int>(estimate[0]) + static_cast<int>(estimate[1])); }
};

struct ProfilePoint {
  double cost_mm2 = 0;  // residual sum of squares plus the prior terms
  Eigen::Vector3d b1_t_b2_mm = Eigen::Vector3d::Zero();
  std::array<Eigen::Vector3d, 2> d_mm = {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
};

class Profile {
 public:
  // The moments over the handclasps marked in `use` (all when empty). O(n).
  Profile(const JointData& data, const std::vector<char>& use, const Unknowns& unknowns);

  // O(1): the exact minimum over t and d for this rotation.
  ProfilePoint Evaluate(const Eigen::Matrix3d& b1_R_b2) const;
  int points() const { return n_; }
  const Unknowns& unknowns() const { return unknowns_; }

 private:
  using Row9 = Eigen::Matrix<double, 1, 9>;
  Unknowns unknowns_;
  int n_ = 0;
  Eigen::Vector3d q1_bar_ = Eigen::Vector3d::Zero(), q2_bar_ = Eigen::Vector3d::Zero();
  Eigen::Matrix3d r1_bar_ = Eigen::Matrix3d::Zero(), r2_bar_ = Eigen::Matrix3d::Zero();
  double uu_ = 0, vv_ = 0;  // sum |u|^2, sum |v|^2
  Row9 uv_ = Row9::Zero();  // vec(sum u v^T)^T: sum a^2 = uu + vv - 2 uv r
  Eigen::Matrix3d pp_ = Eigen::Matrix3d::Zero(), qq_ = Eigen::Matrix3d::Zero();
  Eigen::Matrix<double, 9, 9> pq_ = Eigen::Matrix<double, 9, 9>::Zero();  // vec(sum P^T R Q)
  Eigen::Vector3d pu_ = Eigen::Vector3d::Zero(), qv_ = Eigen::Vector3d::Zero();
  Eigen::Matrix<double, 3, 9> prv_ = Eigen::Matrix<double, 3, 9>::Zero();  // sum P^T R v
  Eigen::Matrix<double, 3, 9> qru_ = Eigen::Matrix<double, 3, 9>::Zero();  // sum Q^T R^T u
};

// Solves N x = g by the pseudo-inverse: eigenvalues below
// tol::kToolNullSpace * n count as zero. Also returns the null space.
Eigen::VectorXd PseudoSolve(const Eigen::MatrixXd& n_matrix, const Eigen::VectorXd& g, int points,
                            Eigen::MatrixXd* null_space = nullptr);

}  // namespace handclasp::tool_fit
