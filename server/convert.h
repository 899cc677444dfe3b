// Conversions between the store's records (db/store.h) and the v1 API
// messages, and from the calibration core's solution (core/estimator.h) to
// the messages a calibration record keeps. Pure functions; no validation
// beyond what a conversion needs.
#pragma once

#include <google/protobuf/timestamp.pb.h>

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "core/estimator.h"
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

// AddPoints' answer: the request's points under the ids the store gave them
// (added.point_ids, one per point), with their source, request id and actor.
v1::AddPointsResponse AddPointsResponseOf(const v1::AddPointsRequest& request,
                                          const std::string& cell_id, int64_t session_id,
                                          const db::AddPointsResult& added,
                                          const std::string& source, const std::string& actor);

// The core's solution as the messages of a calibration record (SolveSession;
// server/solve.h). `point_names` are parallel to the solved points: outliers
// are reported by name.
v1::Uncertainty ToProto(const Uncertainty& uncertainty);
v1::Diagnostics DiagnosticsToProto(const Solution& solution,
                                   const std::vector<std::string>& point_names);
v1::SolverSummary ToProto(const SolverSummary& summary);
v1::ToolOffsetEstimate ToProto(const ToolEstimate& tool);
// db::Calibration::tool_offsets_json: a JSON array of ToolOffsetEstimate
// messages (protobuf JSON); "" when no offset was estimated.
std::string ToolOffsetsToJson(const std::vector<ToolEstimate>& tools);

}  // namespace handclasp::server
