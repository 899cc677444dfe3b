#include "client/cli/pose_proto.h"

#include "core/rotation.h"

namespace handclasp::cli {

void SetVector3(const Eigen::Vector3d& v, v1::Vector3* out) {
  out->set_x(v.x());
  out->set_y(v.y());
  out->set_z(v.z());
}

Eigen::Vector3d FromVector3(const v1::Vector3& v) { return {v.x(), v.y(), v.z()}; }

void SetPose(const Pose& pose, v1::Pose* out) {
  SetVector3(pose.position_mm, out->mutable_position_mm());
  const Eigen::Vector4d q = QuaternionWxyzFromMatrix(pose.rotation);
  out->mutable_orientation_wxyz()->set_w(q[0]);
  out->mutable_orientation_wxyz()->set_x(q[1]);
  out->mutable_orientation_wxyz()->set_y(q[2]);
  out->mutable_orientation_wxyz()->set_z(q[3]);
}

}  // namespace handclasp::cli
