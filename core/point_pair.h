#pragma once

#include <Eigen/Core>
#include <vector>

namespace handclasp {

// One handclasp: the same physical tool-tip position read in both bases (mm).
struct PointPair {
  Eigen::Vector3d b1_p_mm = Eigen::Vector3d::Zero();
  Eigen::Vector3d b2_p_mm = Eigen::Vector3d::Zero();
};

using PointPairs = std::vector<PointPair>;

}  // namespace handclasp
