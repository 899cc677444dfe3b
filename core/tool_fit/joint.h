// Private to core/tool_fit: the joint fit's search (search.cc) and its
// uncertainty, observability and warnings (report.cc).
#pragma once

#include <Eigen/Core>
#include <array>
#include <optional>
#include <string>
#include <vector>

#include "core/estimator.h"
#include "core/model.h"
#include "core/stop_poller.h"
#include "core/tool_fit.h"
#include "core/tool_fit/profile.h"

namespace handclasp::tool_fit {

struct JointFit {
  Eigen::Matrix3d b1_R_b2 = Eigen::Matrix3d::Identity();
  ProfilePoint at;    // t and the offset corrections d at that rotation
  Unknowns unknowns;  // what was estimated, with the prior weights the fit used
  int evaluations = 0;
};

// Residual vector of handclasp i: q1 + R1 d1 - R (q2 + R2 d2) - t.
Eigen::Vector3d JointResidual(const JointData& data, int i, const JointFit& fit);
std::vector<double> JointResidualNorms(const JointData& data, const JointFit& fit);

// The global minimum of the profile over the family: every grid basin among
// the best tol::kToolBasins polished by damped Newton on the profile, the
// lowest kept. `extra_start`, when given, is polished too. Polls `stop`.
StatusOr<JointFit> GlobalJointFit(const JointData& data, const std::vector<char>& use,
                                  const Unknowns& unknowns, const RotationFamily& family,
                                  const Eigen::Matrix3d* extra_start, StopPoller& stop);
// The nearest local minimum from `start` (damped Newton on the profile).
JointFit PolishJointFit(const Profile& profile, const RotationFamily& family,
                        const Eigen::Matrix3d& start);

// Fills solution.uncertainty (base frame, marginal over the offsets, with the
// priors weighed as fit.unknowns says the fit weighed them),
// solution.tools and tool warnings, and the redundancy of the joint model.
// `use` marks the points of the fit, `rss_mm2` their residual sum of squares
// (prior terms excluded).
void ReportJoint(const JointData& data, const std::vector<char>& use,
                 const std::array<ToolOption, 2>& tools, const RotationFamily& family,
                 const JointFit& fit, double rss_mm2, std::optional<double> sigma_mm,
                 Solution& solution);

// Plain-words helpers of the reports: a number ("%.2f" unless told), a unit
// axis as "(x, y, z)" with its larger component positive, and the flange axis
// to turn the wrist about so that `axis` moves most (the one most nearly
// perpendicular to it, x first on a tie).
std::string Num(double v, const char* format = "%.2f");
std::string AxisText(const Eigen::Vector3d& axis);
const char* WristAxisFor(const Eigen::Vector3d& axis);

}  // namespace handclasp::tool_fit
