#include "server/request_identity.h"

#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/io/zero_copy_stream_impl_lite.h>

#include <array>
#include <cstdio>

#include "core/resource_names.h"
#include "server/sha256.h"
#include "server/validate.h"

namespace handclasp::server {
namespace {

std::string Numbers(const std::array<double, 3>& values) {
  std::string out;
  char text[32];
  for (size_t i = 0; i < values.size(); ++i) {
    std::snprintf(text, sizeof(text), "%.17g", values[i]);
    if (i > 0) out += ',';
    out += text;
  }
  return out;
}

// Deterministic protobuf bytes: the same message gives the same bytes in
// this build (map order fixed; unknown fields are dropped by the caller).
std::string DeterministicBytes(const google::protobuf::Message& message) {
  std::string bytes;
  {
    google::protobuf::io::StringOutputStream stream(&bytes);
    google::protobuf::io::CodedOutputStream coded(&stream);
    coded.SetSerializationDeterministic(true);
    message.SerializeToCodedStream(&coded);
  }
  return bytes;
}

}  // namespace

RequestContent& RequestContent::Add(std::string field, std::string canonical_value) {
  fields_.emplace_back(std::move(field), std::move(canonical_value));
  return *this;
}

db::RequestKey RequestContent::Key() const {
  db::RequestKey key;
  if (request_id_.empty()) return key;
  key.request_id = request_id_;
  std::string content;
  for (const auto& [field, value] : fields_) {
    content += field + "\n" + std::to_string(value.size()) + "\n" + value + "\n";
    key.field_digests.emplace_back(field, Sha256Hex(value).substr(0, 16));
  }
  key.content_sha256 = Sha256Hex(content);
  return key;
}

v1::SolveOptions NormalizedSolveOptions(const v1::SolveOptions& options) {
  v1::SolveOptions normalized = options;
  normalized.DiscardUnknownFields();
  if (normalized.estimator() == v1::ESTIMATOR_UNSPECIFIED) {
    normalized.set_estimator(kDefaultEstimator);
  }
  return normalized;
}

db::RequestKey CreateSessionKey(const v1::CreateSessionRequest& request, const std::string& cell_id,
                                const db::Session& checked) {
  return RequestContent(request.request_id())
      .Add("parent", CellName(cell_id))
      .Add("session.robot1_mount", checked.mount1)
      .Add("session.robot2_mount", checked.mount2)
      .Add("session.robot1_tool_offset_mm", Numbers(checked.tool_offset1_mm))
      .Add("session.robot2_tool_offset_mm", Numbers(checked.tool_offset2_mm))
      .Add("session.description", checked.description)
      .Key();
}

db::RequestKey CloseSessionKey(const v1::CloseSessionRequest& request, const std::string& cell_id,
                               int64_t session_id) {
  return RequestContent(request.request_id()).Add("name", SessionName(cell_id, session_id)).Key();
}

db::RequestKey ExcludePointKey(const v1::ExcludePointRequest& request, const std::string& cell_id,
                               int64_t session_id, int64_t point_id) {
  return RequestContent(request.request_id())
      .Add("name", PointName(cell_id, session_id, point_id))
      .Add("reason", request.reason())
      .Key();
}

db::RequestKey SolveSessionKey(const v1::SolveSessionRequest& request, const std::string& cell_id,
                               int64_t session_id) {
  if (request.validate_only()) return db::RequestKey();
  return RequestContent(request.request_id())
      .Add("name", SessionName(cell_id, session_id))
      .Add("options", DeterministicBytes(NormalizedSolveOptions(request.options())))
      .Add("label", request.label())
      .Key();
}

db::RequestKey ActivateCalibrationKey(const v1::ActivateCalibrationRequest& request,
                                      const std::string& cell_id, int64_t version) {
  return RequestContent(request.request_id())
      .Add("name", CalibrationName(cell_id, version))
      .Add("reason", request.reason())
      .Key();
}

db::RequestKey RejectCalibrationKey(const v1::RejectCalibrationRequest& request,
                                    const std::string& cell_id, int64_t version) {
  return RequestContent(request.request_id())
      .Add("name", CalibrationName(cell_id, version))
      .Add("reason", request.reason())
      .Key();
}

}  // namespace handclasp::server
