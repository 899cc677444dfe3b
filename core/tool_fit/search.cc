// The global search of the joint profile over the rotation family.
//
// Why a grid: the profile (profile.h) is the exact minimum over everything
// but the family's 1-3 angles, smooth in them, and costs O(1) to evaluate, so
// the whole angle space can be sampled: 360 angles (1 deg) for the 1-DOF
// families, 72 x 72 (5 deg) for the 2-DOF family, a 20^3 cube of rotation
// vectors (18 deg) for SO(3). Every basin of the grid among the best
// tol::kToolBasins is then polished by damped Newton on the profile and the
// lowest minimum kept. A basin narrower than the grid spacing would be missed;
// the tests compare against a search four times denser in every angle on
// small problems (tests/core/tool_fit_test.cc).
#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

#include "core/rotation.h"
#include "core/tolerances.h"
#include "core/tool_fit/joint.h"

namespace handclasp::tool_fit {
namespace {

// Coordinates of the family around a base point: angles for the 1- and 2-DOF
// families (R = family.Rotation(a0 + x)), a left rotation vector for SO(3)
// (R = Exp(x) R0), so that the polish never meets the rotation vector's
// singularity at pi.
struct Chart {
  const RotationFamily& family;
  Eigen::Vector3d a0 = Eigen::Vector3d::Zero();
  Eigen::Matrix3d r0 = Eigen::Matrix3d::Identity();

  int dims() const { return family.free_angles(); }
  Eigen::Matrix3d At(const Eigen::Vector3d& x) const {
    if (family.kind == FamilyKind::kFree) return MatrixFromRotationVector(x) * r0;
    const Eigen::Vector3d a = a0 + x;
    return family.Rotation(a.data());
  }
  void MoveTo(const Eigen::Vector3d& x) {
    r0 = At(x);
    a0 += x;
  }
};

double CostAt(const Profile& profile, const Chart& chart, const Eigen::Vector3d& x, int& evals) {
  ++evals;
  return profile.Evaluate(chart.At(x)).cost_mm2;
}

struct GridPoint {
  Eigen::Vector3d angles = Eigen::Vector3d::Zero();
  double cost = 0;
};

// The grid of the family's angles, evaluated.
std::vector<GridPoint> EvaluateGrid(const Profile& profile, const RotationFamily& family,
                                    int& evals, StopPoller& stop) {
  std::vector<GridPoint> grid;
  const auto add = [&](const Eigen::Vector3d& a) {
    const Eigen::Matrix3d r =
        family.kind == FamilyKind::kFree ? MatrixFromRotationVector(a) : family.Rotation(a.data());
    ++evals;
    grid.push_back({a, profile.Evaluate(r).cost_mm2});
  };
  switch (family.kind) {
    case FamilyKind::kAboutZ:
      for (int i = 0; i < tol::kToolGrid1; ++i) {
        add(Eigen::Vector3d(2 * kPi * i / tol::kToolGrid1 - kPi, 0, 0));
      }
      break;
    case FamilyKind::kKnownTilt:
      for (int i = 0; i < tol::kToolGrid2; ++i) {
        for (int j = 0; j < tol::kToolGrid2; ++j) {
          add(Eigen::Vector3d(2 * kPi * i / tol::kToolGrid2 - kPi,
                              2 * kPi * j / tol::kToolGrid2 - kPi, 0));
        }
        if (!stop.Tick(16 * tol::kToolGrid2).ok()) return grid;
      }
      break;
    case FamilyKind::kFree: {
      const int g = tol::kToolGrid3;
      for (int i = 0; i < g; ++i) {
        for (int j = 0; j < g; ++j) {
          for (int k = 0; k < g; ++k) {
            const Eigen::Vector3d w =
                kPi *
                (Eigen::Vector3d(i + 0.5, j + 0.5, k + 0.5) * (2.0 / g) - Eigen::Vector3d::Ones());
            if (w.norm() <= kPi) add(w);
          }
        }
        if (!stop.Tick(16 * g * g).ok()) return grid;
      }
      break;
    }
  }
  return grid;
}

// Starting points: the grid's local minima (neighbours on the periodic grid
// for 1 and 2 angles; for SO(3) the best points at least two spacings apart),
// best first, at most tol::kToolBasins.
std::vector<Eigen::Matrix3d> Basins(const std::vector<GridPoint>& grid,
                                    const RotationFamily& family) {
  std::vector<int> minima;
  const int size = static_cast<int>(grid.size());
  if (family.kind == FamilyKind::kAboutZ) {
    for (int i = 0; i < size; ++i) {
      const double c = grid[i].cost;
      if (c <= grid[(i + size - 1) % size].cost && c <= grid[(i + 1) % size].cost) {
        minima.push_back(i);
      }
    }
  } else if (family.kind == FamilyKind::kKnownTilt) {
    const int g = tol::kToolGrid2;
    for (int i = 0; i < g; ++i) {
      for (int j = 0; j < g; ++j) {
        const double c = grid[i * g + j].cost;
        bool local = true;
        for (int di = -1; di <= 1 && local; ++di) {
          for (int dj = -1; dj <= 1 && local; ++dj) {
            if (di == 0 && dj == 0) continue;
            local = c <= grid[((i + di + g) % g) * g + (j + dj + g) % g].cost;
          }
        }
        if (local) minima.push_back(i * g + j);
      }
    }
  } else {
    minima.resize(size);
    for (int i = 0; i < size; ++i) minima[i] = i;
  }
  std::sort(minima.begin(), minima.end(),
            [&](int a, int b) { return grid[a].cost < grid[b].cost; });
  std::vector<Eigen::Matrix3d> starts;
  const double min_separation_rad = 2 * (2 * kPi / tol::kToolGrid3);
  for (int i : minima) {
    if (static_cast<int>(starts.size()) >= tol::kToolBasins) break;
    const Eigen::Matrix3d r = family.kind == FamilyKind::kFree
                                  ? MatrixFromRotationVector(grid[i].angles)
                                  : family.Rotation(grid[i].angles.data());
    if (family.kind == FamilyKind::kFree &&
        std::any_of(starts.begin(), starts.end(), [&](const Eigen::Matrix3d& s) {
          return GeodesicAngle(s, r) < min_separation_rad;
        })) {
      continue;
    }
    starts.push_back(r);
  }
  return starts;
}

}  // namespace

Eigen::Vector3d JointResidual(const JointData& data, int i, const JointFit& fit) {
  return data.q1_mm[i] + data.r1[i] * fit.at.d_mm[0] -
         fit.b1_R_b2 * (data.q2_mm[i] + data.r2[i] * fit.at.d_mm[1]) - fit.at.b1_t_b2_mm;
}

std::vector<double> JointResidualNorms(const JointData& data, const JointFit& fit) {
  std::vector<double> r(data.size());
  for (int i = 0; i < data.size(); ++i) r[i] = JointResidual(data, i, fit).norm();
  return r;
}

JointFit PolishJointFit(const Profile& profile, const RotationFamily& family,
                        const Eigen::Matrix3d& start) {
  Chart chart{family};
  chart.r0 = start;
  chart.a0 = family.Angles(start);
  const int m = chart.dims();
  JointFit fit;
  // Central differences: the gradient with a small step (its rounding error,
  // ~1e-16 |cost terms| / h, stays below 1e-10 rad in the answer), the
  // Hessian with a larger one (its rounding error divides by h^2).
  constexpr double kGradientStep_rad = 1e-5, kHessianStep_rad = 1e-4;
  double f0 = CostAt(profile, chart, Eigen::Vector3d::Zero(), fit.evaluations);
  double damping = 1e-6;
  for (int it = 0; it < tol::kToolPolishIterations; ++it) {
    Eigen::VectorXd g(m);
    Eigen::MatrixXd h(m, m);
    for (int a = 0; a < m; ++a) {
      Eigen::Vector3d e = Eigen::Vector3d::Zero();
      e[a] = kGradientStep_rad;
      g[a] = (CostAt(profile, chart, e, fit.evaluations) -
              CostAt(profile, chart, -e, fit.evaluations)) /
             (2 * kGradientStep_rad);
      e[a] = kHessianStep_rad;
      h(a, a) = (CostAt(profile, chart, e, fit.evaluations) - 2 * f0 +
                 CostAt(profile, chart, -e, fit.evaluations)) /
                (kHessianStep_rad * kHessianStep_rad);
      for (int b = 0; b < a; ++b) {
        Eigen::Vector3d ea = Eigen::Vector3d::Zero(), eb = Eigen::Vector3d::Zero();
        ea[a] = kHessianStep_rad;
        eb[b] = kHessianStep_rad;
        h(a, b) = h(b, a) = (CostAt(profile, chart, ea + eb, fit.evaluations) -
                             CostAt(profile, chart, ea - eb, fit.evaluations) -
                             CostAt(profile, chart, eb - ea, fit.evaluations) +
                             CostAt(profile, chart, -ea - eb, fit.evaluations)) /
                            (4 * kHessianStep_rad * kHessianStep_rad);
      }
    }
    const double scale = std::max(h.diagonal().cwiseAbs().maxCoeff(), 1e-300);
    bool moved = false;
    double step_norm = 0;
    while (damping < 1e12) {
      Eigen::MatrixXd damped = h + damping * scale * Eigen::MatrixXd::Identity(m, m);
      const Eigen::LLT<Eigen::MatrixXd> llt(damped);
      if (llt.info() == Eigen::Success) {
        Eigen::Vector3d x = Eigen::Vector3d::Zero();
        x.head(m) = llt.solve(-g);
        const double f = CostAt(profile, chart, x, fit.evaluations);
        if (f < f0) {
          chart.MoveTo(x);
          f0 = f;
          step_norm = x.norm();
          moved = true;
          damping = std::max(1e-9, damping / 10);
          break;
        }
      }
      damping *= 10;
    }
    if (!moved || step_norm < 1e-12) break;
  }
  fit.b1_R_b2 = chart.At(Eigen::Vector3d::Zero());
  if (family.kind != FamilyKind::kFree) fit.b1_R_b2 = family.Rotation(chart.a0.data());
  fit.at = profile.Evaluate(fit.b1_R_b2);
  fit.unknowns = profile.unknowns();
  return fit;
}

StatusOr<JointFit> GlobalJointFit(const JointData& data, const std::vector<char>& use,
                                  const Unknowns& unknowns, const RotationFamily& family,
                                  const Eigen::Matrix3d* extra_start, StopPoller& stop) {
  const Profile profile(data, use, unknowns);
  if (Status s = stop.Tick(data.size()); !s.ok()) return s;
  int evals = 0;
  const std::vector<GridPoint> grid = EvaluateGrid(profile, family, evals, stop);
  if (stop.stopped()) return stop.status();
  std::vector<Eigen::Matrix3d> starts = Basins(grid, family);
  if (extra_start != nullptr) starts.push_back(*extra_start);
  JointFit best;
  bool have = false;
  for (const auto& start : starts) {
    if (Status s = stop.Poll(); !s.ok()) return s;
    JointFit fit = PolishJointFit(profile, family, start);
    evals += fit.evaluations;
    if (!have || fit.at.cost_mm2 < best.at.cost_mm2) {
      best = fit;
      have = true;
    }
  }
  best.evaluations = evals;
  return best;
}

}  // namespace handclasp::tool_fit
