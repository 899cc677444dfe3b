// Handclasp points of one fixed floor:wall pose, b1_T_b2 = Rz(30) Ry(90)
// Rz(-50) with t = (1500, -200, 800) mm, plus 0.05 mm noise: any subset of
// three or more solves. Shared by the end-to-end tests that need solvable
// sessions (idempotency_e2e_test, multi_server_e2e_test).
#pragma once

#include <Eigen/Core>
#include <random>

#include "core/rotation.h"
#include "handclasp/v1/handclasp.grpc.pb.h"

namespace handclasp::testing {

// Appends `n` points; the same `salt` gives the same points.
inline void AddPointsTo(v1::AddPointsRequest* request, int n, int salt) {
  const Eigen::Matrix3d b1_R_b2 = Rz(DegToRad(30.0)) * Ry(DegToRad(90.0)) * Rz(DegToRad(-50.0));
  const Eigen::Vector3d b1_t_b2_mm(1500.0, -200.0, 800.0);
  std::mt19937 rng(99 + salt);
  std::uniform_real_distribution<double> pos(-800.0, 800.0);
  std::normal_distribution<double> noise(0.0, 0.05);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d b2_p(pos(rng), pos(rng), pos(rng) + 1000.0);
    const Eigen::Vector3d b1_p =
        b1_R_b2 * b2_p + b1_t_b2_mm + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    v1::Point* p = request->add_points();
    p->mutable_b1_p_mm()->set_x(b1_p.x());
    p->mutable_b1_p_mm()->set_y(b1_p.y());
    p->mutable_b1_p_mm()->set_z(b1_p.z());
    p->mutable_b2_p_mm()->set_x(b2_p.x());
    p->mutable_b2_p_mm()->set_y(b2_p.y());
    p->mutable_b2_p_mm()->set_z(b2_p.z());
  }
}

}  // namespace handclasp::testing
