// Controller poses in the API's messages (the client-side half of the pose
// input of pose_input.h; needs the generated proto code, so it is built only
// with the client library).
#pragma once

#include <Eigen/Core>

#include "core/conventions.h"
#include "handclasp/v1/handclasp.pb.h"

namespace handclasp::cli {

void SetVector3(const Eigen::Vector3d& v, v1::Vector3* out);
Eigen::Vector3d FromVector3(const v1::Vector3& v);
// position + quaternion (w >= 0).
void SetPose(const Pose& pose, v1::Pose* out);

}  // namespace handclasp::cli
