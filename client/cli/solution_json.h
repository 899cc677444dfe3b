// The JSON form of a calibration result. The offline `handclasp solve
// --format json` and the server-side solve print the same keys, so scripts
// parse one shape:
//
//   model            canonical model name, e.g. "floor:wall"
//   tilt_deg         relative tilt the model fixes, degrees; null when free
//   estimator        the estimator that ran: "optimal" | "robust" | "paper"
//                    (never "auto": auto resolves to robust or optimal)
//   method_requested what was asked for: "auto" | "optimal" | "robust" | "paper"
//   rotation         b1_R_b2, 3x3 row-major nested arrays
//   translation_mm   b1_t_b2, [x, y, z] mm
//   quaternion_wxyz  [w, x, y, z] of b1_R_b2, w >= 0
//   euler_zyz_deg    [phi, theta, psi] deg, R = Rz(phi) Ry(theta) Rz(psi)
//   rms_residual_mm, max_residual_mm, rss_mm2
//   residuals_mm     |p1_i - R p2_i - t| per input point, input order
//   points_used, free_parameters
//   family           RotationFamily::Describe(), e.g. "Rz(phi)*Ry(90)*Rz(psi)"
//   solver           {method, iterations, converged, report}
//   outliers         input indices (0-based, input order) the fit left out
//   robust           null, or {scale_mm, threshold_mm, iterations,
//                    outliers: [{index, residual_mm, ratio_to_scale}] (every
//                    outlier), outlier_count, expected_by_chance (how many
//                    good points chance alone leaves out at that threshold,
//                    0.005 n), chance_upper_bound (at most that many in
//                    chance_level = 0.99 of clean sets), worst_outliers
//                    (indices, largest residual first, at most 5)}
//   translation_ci95_mm  [x, y, z] 95% half-widths, mm; null when unavailable
//   rotation_ci95_deg    95% bound on the rotation error, deg; null when
//                        unavailable
//   uncertainty      {available, source ("residuals" | "a-priori sigma"),
//                    residual_sigma_mm, dof (null when infinite)}
//   warnings         [plain-words strings]
//   diagnostics      {redundancy, condition_number, weakest_direction (string
//                    or null), duplicate_count (points that repeat an earlier
//                    position within 0.5 mm), duplicate_positions (positions
//                    repeated), duplicate_points [[first, repeat], ...]
//                    (0-based; the first 10 repeats only),
//                    installation_check (null or {declared_tilt_deg,
//                    estimated_tilt_deg, ci95_deg, consistent})}
//   tilt_prior_sigma_deg  sigma of the soft tilt prior when one replaced the
//                         hard constraint, deg; null otherwise
//   tools            [] unless tool offsets were estimated with the base frame
//                    (core/tool_fit.h); then one entry per estimated offset:
//                    {robot (1|2), nominal_mm, offset_mm, correction_mm
//                    (offset - nominal), ci95_mm (95% half-widths along the
//                    flange x, y, z; 0 where not observable), prior_sigma_mm
//                    (null: free), orientation_spread_deg, directions
//                    [{axis_flange, sigma_mm, spread_deg, observability
//                    ("good" | "weak" | "not observable")}] weakest first,
//                    unobservable_axes [[x, y, z], ...] (kept at nominal)}.
//                    With tools, residuals are those of the joint model and
//                    free_parameters counts the observable offset components.
//
// Callers add context keys of their own (the offline solve adds `input`,
// `outlier_lines` and `line` in each robust.outliers entry). Doubles are
// written with round-trip precision; a non-finite double is written as null,
// so the output is always valid JSON.
#pragma once

#include <nlohmann/json.hpp>

#include "core/estimator.h"

namespace handclasp::cli {

// What the caller asked for, which the Solution does not record.
struct SolveRequestInfo {
  handclasp::EstimatorKind method_requested = handclasp::EstimatorKind::kAuto;
  handclasp::SolveOptions options;
};

nlohmann::json SolutionToJson(const handclasp::Solution& solution, const SolveRequestInfo& request);

// A double, or null when it is NaN or infinite.
nlohmann::json FiniteOrNull(double value);

// [x, y, z] with non-finite entries as null.
nlohmann::json Vector3Json(const Eigen::Vector3d& v);

}  // namespace handclasp::cli
