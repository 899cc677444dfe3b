// The estimate of one robot's tool offset, part of a Solution when the
// offsets were estimated with the base frame (core/tool_fit.h).
#pragma once

#include <Eigen/Core>
#include <optional>
#include <vector>

namespace handclasp {

// How well the flange orientations determine the offset along one direction.
enum class Observability { kGood, kWeak, kNotObservable };

struct ToolDirection {
  Eigen::Vector3d axis_flange = Eigen::Vector3d::UnitX();  // unit, flange frame
  double sigma_mm = 0;  // standard deviation of the offset along it (0: not observable)
  // RMS angle by which the flange orientations move this axis, deg: what the
  // offset's component along it is determined from.
  double spread_deg = 0;
  Observability observability = Observability::kGood;
};

struct ToolEstimate {
  int robot = 1;                                         // 1 or 2
  Eigen::Vector3d nominal_mm = Eigen::Vector3d::Zero();  // flange frame
  Eigen::Vector3d offset_mm = Eigen::Vector3d::Zero();   // flange frame
  // 95% half-widths along the flange x, y, z axes; components that are not
  // observable are kept at nominal and have half-width 0 (see directions).
  Eigen::Vector3d ci95_mm = Eigen::Vector3d::Zero();
  std::optional<double> prior_sigma_mm;  // the prior used, if any
  // Largest angle between a flange orientation and their mean, deg.
  double orientation_spread_deg = 0;
  // The principal directions of the offset's uncertainty, weakest first.
  std::vector<ToolDirection> directions;
  // Offset components kept at the nominal value because the data cannot
  // determine them (orthonormal, flange frame).
  std::vector<Eigen::Vector3d> unobservable_axes;
};

}  // namespace handclasp
