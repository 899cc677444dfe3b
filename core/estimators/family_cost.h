// Ceres cost functors over a rotation family (private to core/).
#pragma once

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <Eigen/Core>

#include "core/estimator.h"
#include "core/model.h"
#include "core/stop_poller.h"

namespace handclasp::internal {

// R(angles) of the family, for any Ceres scalar T (double or Jet).
template <typename T>
Eigen::Matrix<T, 3, 3> FamilyRotation(const RotationFamily& family, const T* angles) {
  using M3 = Eigen::Matrix<T, 3, 3>;
  auto rz = [](const T& a) {
    M3 r;
    r << cos(a), -sin(a), T(0), sin(a), cos(a), T(0), T(0), T(0), T(1);
    return r;
  };
  switch (family.kind) {
    case FamilyKind::kAboutZ:
      return rz(angles[0]) * family.AboutZOffset().cast<T>();
    case FamilyKind::kKnownTilt: {
      const double c = std::cos(family.tilt_rad), s = std::sin(family.tilt_rad);
      M3 ry;
      ry << T(c), T(0), T(s), T(0), T(1), T(0), T(-s), T(0), T(c);
      return rz(angles[0]) * ry * rz(angles[1]);
    }
    case FamilyKind::kFree: {
      T r[9];
      ceres::AngleAxisToRotationMatrix(angles, ceres::ColumnMajorAdapter3x3(r));
      M3 m;
      m << r[0], r[3], r[6], r[1], r[4], r[7], r[2], r[5], r[8];
      return m;
    }
  }
  return M3::Identity();
}

// Residual of one handclasp, mm:  r = b1_p - R(angles) * b2_p - b1_t_b2.
template <int kAngles>
struct PointResidual {
  PointResidual(const RotationFamily& family, const Eigen::Vector3d& b1_p_mm,
                const Eigen::Vector3d& b2_p_mm)
      : family_(family), b1_p_mm_(b1_p_mm), b2_p_mm_(b2_p_mm) {}

  template <typename T>
  bool operator()(const T* angles, const T* b1_t_b2_mm, T* residual) const {
    const Eigen::Matrix<T, 3, 3> b1_R_b2 = FamilyRotation(family_, angles);
    const Eigen::Matrix<T, 3, 1> r = b1_p_mm_.cast<T>() - b1_R_b2 * b2_p_mm_.cast<T>() -
                                     Eigen::Map<const Eigen::Matrix<T, 3, 1>>(b1_t_b2_mm);
    residual[0] = r[0];
    residual[1] = r[1];
    residual[2] = r[2];
    return true;
  }

  static ceres::CostFunction* Create(const RotationFamily& family, const Eigen::Vector3d& b1_p_mm,
                                     const Eigen::Vector3d& b2_p_mm) {
    return new ceres::AutoDiffCostFunction<PointResidual, 3, kAngles, 3>(
        new PointResidual(family, b1_p_mm, b2_p_mm));
  }

 private:
  RotationFamily family_;
  Eigen::Vector3d b1_p_mm_, b2_p_mm_;
};

// Frobenius residual of eq. 18: the 9 entries of R(angles) - M.
template <int kAngles>
struct FrobeniusResidual {
  FrobeniusResidual(const RotationFamily& family, const Eigen::Matrix3d& m)
      : family_(family), m_(m) {}

  template <typename T>
  bool operator()(const T* angles, T* residual) const {
    const Eigen::Matrix<T, 3, 3> r = FamilyRotation(family_, angles);
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) residual[3 * i + j] = r(i, j) - T(m_(i, j));
    return true;
  }

  static ceres::CostFunction* Create(const RotationFamily& family, const Eigen::Matrix3d& m) {
    return new ceres::AutoDiffCostFunction<FrobeniusResidual, 9, kAngles>(
        new FrobeniusResidual(family, m));
  }

 private:
  RotationFamily family_;
  Eigen::Matrix3d m_;
};

// Soft installation prior (--tilt-sigma-deg), on a free rotation vector w:
// with z2 = R(w) e_z, robot 2's z axis in robot 1's frame,
//   tilt 0 or 180:  r = (z2_x, z2_y) / sigma   (the tilt is not smooth there)
//   other tilts:    r = (atan2(|z2_xy|, z2_z) - tau) / sigma, 0
struct TiltPriorResidual {
  TiltPriorResidual(const RotationFamily& family, double sigma_rad)
      : family_(family), sigma_rad_(sigma_rad) {}

  template <typename T>
  bool operator()(const T* w, T* residual) const {
    const T ez[3] = {T(0), T(0), T(1)};
    T z2[3];
    ceres::AngleAxisRotatePoint(w, ez, z2);
    if (family_.kind == FamilyKind::kAboutZ) {
      residual[0] = z2[0] / sigma_rad_;
      residual[1] = z2[1] / sigma_rad_;
    } else {
      residual[0] =
          (atan2(sqrt(z2[0] * z2[0] + z2[1] * z2[1]), z2[2]) - family_.tilt_rad) / sigma_rad_;
      residual[1] = T(0);
    }
    return true;
  }

  static ceres::CostFunction* Create(const RotationFamily& family, double sigma_rad) {
    return new ceres::AutoDiffCostFunction<TiltPriorResidual, 2, 3>(
        new TiltPriorResidual(family, sigma_rad));
  }

 private:
  RotationFamily family_;
  double sigma_rad_;
};

// Options for polishing an already-global solution, silent. The gradient
// tolerance is absolute: 1e-8 mm^2/rad against a Hessian of ~1e7 mm^2 for
// metre-sized layouts is an angle step of 1e-15 rad. It lets Ceres stop at
// iteration 0 when the start is already the optimum, instead of taking steps
// that cannot decrease the cost and ending in FAILURE.
inline ceres::Solver::Options PolishOptions() {
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::DENSE_QR;
  options.minimizer_type = ceres::TRUST_REGION;
  options.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
  options.max_num_iterations = 100;
  options.function_tolerance = 1e-15;
  options.gradient_tolerance = 1e-8;
  options.parameter_tolerance = 1e-15;
  options.logging_type = ceres::SILENT;
  options.minimizer_progress_to_stdout = false;
  options.num_threads = 1;
  return options;
}

// Polls the caller's stop check after every Ceres iteration and aborts the
// solve when it says so; the caller then returns stop.status().
class StopCallback final : public ceres::IterationCallback {
 public:
  explicit StopCallback(StopPoller& stop) : stop_(stop) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary&) override {
    return stop_.Poll().ok() ? ceres::SOLVER_CONTINUE : ceres::SOLVER_ABORT;
  }

 private:
  StopPoller& stop_;
};

inline void RecordSummary(const ceres::Solver::Summary& s, SolverSummary& out) {
  out.iterations = static_cast<int>(s.iterations.size());
  out.initial_cost = s.initial_cost;
  out.final_cost = s.final_cost;
  out.converged = s.termination_type == ceres::CONVERGENCE;
  out.report = s.BriefReport();
}

}  // namespace handclasp::internal
