// Every numerical threshold of the core, in one place (as Sophus keeps its
// constants), so that a change of policy is one edit and tests can name them.
#pragma once

namespace handclasp::tol {

// Input range: no industrial cell is 100 m across; larger values are unit or
// parsing mistakes (metres read as micrometres and the like).
inline constexpr double kMaxAbsCoordinate_mm = 100'000.0;

// Two positions closer than this are the same handclasp position.
inline constexpr double kCoincident_mm = 1e-3;

// Relative rank threshold for point spreads: a direction whose RMS extent is
// below this fraction of the largest extent carries no information. Chosen
// well above double rounding of exactly degenerate sets (~1e-13) and well below
// any real measurement layout (a 1 mm offset over 1 m is 1e-3).
inline constexpr double kRelativeRank = 1e-9;

// eq. 32 degeneracy: when sqrt(a_x^2 + a_y^2) is below this, the z axes are
// parallel, phi is set to 0 and the whole rotation about z goes into psi.
inline constexpr double kEulerDegenerate = 1e-12;

// A 3x3 matrix is accepted as a rotation when |R^T R - I| and |det R - 1| are
// below this.
inline constexpr double kRotationCheck = 1e-9;

// Tilt values this close to 0 or 180 degrees select the 1-DOF family.
inline constexpr double kTiltAxisAligned_rad = 1e-12;

// 1-D global search over psi for the 2-DOF family: grid size and Newton polish.
inline constexpr int kTiltSearchGrid = 720;
inline constexpr int kNewtonMaxIterations = 50;

// Ceres refinements (2-DOF polish, tilt prior) work on the point residuals up
// to this many points; above, on the three equivalent pairs of the moments
// (family_fit.h: the same minimiser), because Ceres costs O(n) per iteration
// (measured: 1.3 s to build and 4.9 s to solve at 100,000 points, for a change
// below 1e-15 rad).
inline constexpr int kPointResidualsMaxPoints = 1000;

// Diagnostics: positions this close in both frames are reported as duplicates,
// counted, with this many (earlier point, repeat) pairs as examples.
inline constexpr double kDuplicate_mm = 0.5;
inline constexpr int kMaxDuplicateExamples = 10;
// Diagnostics: a condition number above this gets a weakest-direction note.
inline constexpr double kPoorCondition = 10.0;

// Robust estimator: outliers are residuals beyond this quantile of chi(3)
// times the scale; exhaustive minimal subsets up to this many, else random.
inline constexpr double kOutlierQuantile = 0.995;
inline constexpr int kMaxMinimalSubsets = 2000;
inline constexpr int kRobustMaxIterations = 20;
// Robust estimator for large sets: the minimal-subset fits are scored on a
// seeded random subsample of this many points (all points up to this many, so
// small sets are scored exactly as before); the refits use every point.
inline constexpr int kRobustScoreSample = 1000;
// Robust estimator: up to this many outliers get one warning each; more get
// one summary warning (how many, how many chance alone leaves out, the worst
// kOutlierExamples), the full list staying in Solution::outliers.
inline constexpr int kMaxOutlierWarnings = 5;
inline constexpr int kOutlierExamples = 5;
// The level of the upper bound on how many good points chance alone leaves
// out (a binomial quantile), quoted in that summary.
inline constexpr double kChanceOutlierLevel = 0.99;
// Robust estimator: the residual scale is never taken below this (exact or
// nearly exact data would otherwise make rounding noise look like outliers).
inline constexpr double kMinRobustScale_mm = 1e-6;
// auto: robust needs this many points beyond the family's minimum.
inline constexpr int kRobustExtraPoints = 4;

// Tilt prior (SolveOptions::tilt_sigma_deg): below this no installation is
// known (1e-6 deg is 35 nm over 2 m), and the prior would outweigh the points
// by so many orders of magnitude that the fit fails in double precision
// (fuzz_solve_request: 1e-20 deg). A tilt known that well is the hard
// constraint: leave the prior out.
inline constexpr double kMinTiltSigma_deg = 1e-6;
// The widest tilt prior that still says something: a standard deviation of
// 90 deg spans every tilt.
inline constexpr double kMaxTiltSigma_deg = 90.0;
// An a-priori tool-tip error above a metre is a unit mistake, not a robot.
inline constexpr double kMaxSigma_mm = 1000.0;
// Nor one below a nanometre (1e-6 mm; the best laser trackers measure to
// micrometres): the information matrix scales with 1 / sigma^2, and at 3e-126
// mm (fuzz_solve_request) it overflowed, giving NaN and infinite intervals.
inline constexpr double kMinSigma_mm = 1e-6;

// Tool offsets estimated with the base frame (core/tool_fit.h).
// A direction of the offsets whose information (sum over the points of the
// squared change of the centred flange rotations along it, unit 1 per point
// for a 60 deg spread) is below this times n is not observable: exactly
// shared axes give ~1e-16, a spread of 0.01 deg (controller rounding) 3e-8.
inline constexpr double kToolNullSpace = 1e-10;
// An offset component whose standard deviation from the data exceeds this
// times the per-coordinate point error is "weakly determined".
inline constexpr double kWeakToolFactor = 2.0;
// Tool prior standard deviations below a micrometre are a fixed offset.
inline constexpr double kMinToolSigma_mm = 1e-3;
// Global search of the joint profile: grid points per angle (1-DOF, 2-DOF
// families; the free family uses a cube of rotation vectors), the best this
// many grid basins polished, and the polish's iteration cap.
inline constexpr int kToolGrid1 = 360;
inline constexpr int kToolGrid2 = 72;
inline constexpr int kToolGrid3 = 20;
inline constexpr int kToolBasins = 8;
inline constexpr int kToolPolishIterations = 60;
// Robust joint fit: leave-one-out starts up to this many (seeded random
// choices of the point to leave out beyond).
inline constexpr int kToolRobustStarts = 64;

}  // namespace handclasp::tol
