// Conversions between the store's records (db/store.h) and the v1 API
// messages. Pure functions; no validation beyond what a conversion needs.
#pragma once

#include <google/protobuf/timestamp.pb.h>

#include <array>
#include <cstdint>
#include <optional>
#include <string>

#include "db/store.h"
#include "handclasp/v1/handclasp.pb.h"

namespace handclasp::server {

namespace v1 = ::handclasp::v1;

void ToTimestamp(int64_t time_us, google::protobuf::Timestamp* out);
// Empty string on success, else why the timestamp is invalid.
std::string FromTimestamp(const google::protobuf::Timestamp& ts, int64_t* time_us);

std::array<double, 3> FromVector3(const v1::Vector3& v);
void ToVector3(const std::array<double, 3>& a, v1::Vector3* out);

v1::CalibrationState ToProtoState(db::CalibrationState state);
std::optional<db::CalibrationState> FromProtoState(v1::CalibrationState state);

v1::Cell ToProto(const db::Cell& cell);
v1::Session ToProto(const db::Session& session);
v1::Point ToProto(const db::Point& point);
v1::Calibration ToProto(const db::Calibration& calibration);
v1::ActivationEvent ToProto(const db::ActivationEvent& event);
v1::AuditEvent ToProto(const db::AuditEvent& event);

// Protobuf JSON of a message (proto field names), "" when it is all default.
std::string MessageToJsonOrEmpty(const google::protobuf::Message& message);
// Parses `json` into `message` (unknown fields ignored); false on failure.
bool JsonToMessage(const std::string& json, google::protobuf::Message* message);

// Residuals as stored in db::Calibration::residuals_json:
// [{"point": NAME, "residual_mm": [x, y, z], "norm_mm": n}, ...].
std::string ResidualsToJson(const google::protobuf::RepeatedPtrField<v1::PointResidual>& residuals);

}  // namespace handclasp::server
