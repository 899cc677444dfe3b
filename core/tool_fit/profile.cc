#include "core/tool_fit/profile.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "core/tolerances.h"

namespace handclasp::tool_fit {

JointData MakeJointData(const FlangePoseList& poses, const Eigen::Vector3d& nominal1_mm,
                        const Eigen::Vector3d& nominal2_mm) {
  JointData data;
  data.q1_mm.reserve(poses.size());
  data.q2_mm.reserve(poses.size());
  data.r1.reserve(poses.size());
  data.r2.reserve(poses.size());
  for (const auto& p : poses) {
    data.q1_mm.push_back(TipPoint(p.b1_flange, nominal1_mm));
    data.q2_mm.push_back(TipPoint(p.b2_flange, nominal2_mm));
    data.r1.push_back(p.b1_flange.rotation);
    data.r2.push_back(p.b2_flange.rotation);
  }
  return data;
}

Profile::Profile(const JointData& data, const std::vector<char>& use, const Unknowns& unknowns)
    : unknowns_(unknowns) {
  const int count = data.size();
  const auto used = [&](int i) { return use.empty() || use[i] != 0; };
  for (int i = 0; i < count; ++i) {
    if (!used(i)) continue;
    ++n_;
    q1_bar_ += data.q1_mm[i];
    q2_bar_ += data.q2_mm[i];
    r1_bar_ += data.r1[i];
    r2_bar_ += data.r2[i];
  }
  if (n_ == 0) return;
  q1_bar_ /= n_;
  q2_bar_ /= n_;
  r1_bar_ /= n_;
  r2_bar_ /= n_;
  Eigen::Matrix3d uv = Eigen::Matrix3d::Zero();
  for (int i = 0; i < count; ++i) {
    if (!used(i)) continue;
    const Eigen::Vector3d u = data.q1_mm[i] - q1_bar_;
    const Eigen::Vector3d v = data.q2_mm[i] - q2_bar_;
    const Eigen::Matrix3d p = data.r1[i] - r1_bar_;
    const Eigen::Matrix3d q = data.r2[i] - r2_bar_;
    uu_ += u.squaredNorm();
    vv_ += v.squaredNorm();
    uv.noalias() += u * v.transpose();
    pp_.noalias() += p.transpose() * p;
    qq_.noalias() += q.transpose() * q;
    pu_.noalias() += p.transpose() * u;
    qv_.noalias() += q.transpose() * v;
    // Column 3j + c of a 9-column tensor multiplies R(c, j) (vec is
    // column-major).
    for (int j = 0; j < 3; ++j) {
      for (int c = 0; c < 3; ++c) {
        const int col = 3 * j + c;
        for (int a = 0; a < 3; ++a) {
          // vec(P^T R Q): entry (a, b) is sum_cj P(c, a) R(c, j) Q(j, b).
          for (int b = 0; b < 3; ++b) pq_(3 * b + a, col) += p(c, a) * q(j, b);
          prv_(a, col) += p(c, a) * v[j];  // (P^T R v)_a
          qru_(a, col) += q(j, a) * u[c];  // (Q^T R^T u)_a = sum Q(j, a) R(c, j) u_c
        }
      }
    }
  }
  uv_ = Eigen::Map<const Row9>(uv.data());
}

Eigen::VectorXd PseudoSolve(const Eigen::MatrixXd& n_matrix, const Eigen::VectorXd& g, int points,
                            Eigen::MatrixXd* null_space) {
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(n_matrix);
  const double floor = tol::kToolNullSpace * points;
  Eigen::VectorXd x = Eigen::VectorXd::Zero(g.size());
  std::vector<int> null;
  for (int k = 0; k < g.size(); ++k) {
    const double lambda = eig.eigenvalues()[k];
    if (lambda > floor) {
      x += eig.eigenvectors().col(k) * (eig.eigenvectors().col(k).dot(g) / lambda);
    } else {
      null.push_back(k);
    }
  }
  if (null_space != nullptr) {
    null_space->resize(g.size(), static_cast<Eigen::Index>(null.size()));
    for (size_t k = 0; k < null.size(); ++k) null_space->col(k) = eig.eigenvectors().col(null[k]);
  }
  return x;
}

namespace {

using Small = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 6, 6>;
using SmallVector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 6, 1>;

// N^+ g for the profile's small N without heap allocation. Cholesky first:
// when it succeeds and 1 / trace(N^-1) (a lower bound of the smallest
// eigenvalue) clears the null-space floor, every eigenvalue is kept and the
// pseudo-inverse is the inverse. Otherwise the eigen-decomposition decides.
SmallVector SolveSmall(const Small& n_matrix, const SmallVector& g, int points) {
  const Eigen::LLT<Small> llt(n_matrix);
  if (llt.info() == Eigen::Success) {
    const Small inverse = llt.solve(Small::Identity(n_matrix.rows(), n_matrix.cols()));
    const double trace = inverse.trace();
    if (trace > 0 && 1.0 / trace > tol::kToolNullSpace * points) return inverse * g;
  }
  const Eigen::SelfAdjointEigenSolver<Small> eig(n_matrix);
  const double floor = tol::kToolNullSpace * points;
  SmallVector x = SmallVector::Zero(g.size());
  for (int k = 0; k < g.size(); ++k) {
    const double lambda = eig.eigenvalues()[k];
    if (lambda > floor)
      x += eig.eigenvectors().col(k) * (eig.eigenvectors().col(k).dot(g) / lambda);
  }
  return x;
}

}  // namespace

ProfilePoint Profile::Evaluate(const Eigen::Matrix3d& b1_R_b2) const {
  const Eigen::Map<const Eigen::Matrix<double, 9, 1>> r(b1_R_b2.data());
  ProfilePoint out;
  const double aa = uu_ + vv_ - 2.0 * uv_.dot(r.transpose());
  const int m = unknowns_.count();
  if (m == 0) {
    out.cost_mm2 = aa;
  } else {
    // Unknowns in order: d1 (if estimated), then d2.
    Small n_matrix = Small::Zero(m, m);
    SmallVector g = SmallVector::Zero(m);
    const int o1 = 0, o2 = unknowns_.estimate[0] ? 3 : 0;
    if (unknowns_.estimate[0]) {
      n_matrix.block<3, 3>(o1, o1) = pp_ + unknowns_.prior_weight[0] * Eigen::Matrix3d::Identity();
      g.segment<3>(o1) = pu_ - prv_ * r;
    }
    if (unknowns_.estimate[1]) {
      n_matrix.block<3, 3>(o2, o2) = qq_ + unknowns_.prior_weight[1] * Eigen::Matrix3d::Identity();
      g.segment<3>(o2) = qv_ - qru_ * r;
    }
    if (unknowns_.estimate[0] && unknowns_.estimate[1]) {
      const Eigen::Matrix<double, 9, 1> k = pq_ * r;
      const Eigen::Map<const Eigen::Matrix3d> k_matrix(k.data());
      n_matrix.block<3, 3>(o1, o2) = -k_matrix;
      n_matrix.block<3, 3>(o2, o1) = -k_matrix.transpose();
    }
    // cost = |a|^2 + 2 g.d + d^T N d, minimised by d = -N^+ g.
    const SmallVector d = -SolveSmall(n_matrix, g, n_);
    out.cost_mm2 = aa + g.dot(d);
    if (unknowns_.estimate[0]) out.d_mm[0] = d.segment<3>(o1);
    if (unknowns_.estimate[1]) out.d_mm[1] = d.segment<3>(o2);
  }
  out.b1_t_b2_mm = q1_bar_ + r1_bar_ * out.d_mm[0] - b1_R_b2 * (q2_bar_ + r2_bar_ * out.d_mm[1]);
  return out;
}

}  // namespace handclasp::tool_fit
