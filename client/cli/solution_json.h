// The JSON form of a calibration result. The offline `handclasp solve
// --format json` and the server-side solve print the same keys, so scripts
// parse one shape:
//
//   model            canonical model name, e.g. "floor:wall"
//   tilt_deg         relative tilt the model fixes, degrees; null when free
//   estimator        "optimal" | "paper" | ...
//   rotation         b1_R_b2, 3x3 row-major nested arrays
//   translation_mm   b1_t_b2, [x, y, z] mm
//   quaternion_wxyz  [w, x, y, z] of b1_R_b2, w >= 0
//   euler_zyz_deg    [phi, theta, psi] deg, R = Rz(phi) Ry(theta) Rz(psi)
//   rms_residual_mm, max_residual_mm, rss_mm2
//   residuals_mm     |p1_i - R p2_i - t| per input point, input order
//   points_used, free_parameters
//   family           RotationFamily::Describe(), e.g. "Rz(phi)*Ry(90)*Rz(psi)"
//   solver           {method, iterations, converged, report}
//
// Callers add context keys of their own (the offline solve adds `input`).
// Doubles are written with round-trip precision.
#pragma once

#include <nlohmann/json.hpp>

#include "core/estimator.h"

namespace handclasp::cli {

nlohmann::json SolutionToJson(const handclasp::Solution& solution);

}  // namespace handclasp::cli
