#include "proto/error_info.h"

#include "google/rpc/error_details.pb.h"
#include "google/rpc/status.pb.h"

namespace handclasp::rpc {

std::string EncodeErrorDetails(int code, const std::string& message, const ErrorInfo& info) {
  google::rpc::ErrorInfo error_info;
  error_info.set_reason(info.reason);
  error_info.set_domain(info.domain);
  for (const auto& [key, value] : info.metadata) (*error_info.mutable_metadata())[key] = value;
  google::rpc::Status status;
  status.set_code(code);
  status.set_message(message);
  status.add_details()->PackFrom(error_info);
  return status.SerializeAsString();
}

std::optional<ErrorInfo> DecodeErrorDetails(const std::string& details) {
  if (details.empty()) return std::nullopt;
  google::rpc::Status status;
  if (!status.ParseFromString(details)) return std::nullopt;
  for (const auto& any : status.details()) {
    google::rpc::ErrorInfo error_info;
    if (!any.Is<google::rpc::ErrorInfo>() || !any.UnpackTo(&error_info)) continue;
    ErrorInfo info;
    info.reason = error_info.reason();
    info.domain = error_info.domain();
    info.metadata.insert(error_info.metadata().begin(), error_info.metadata().end());
    return info;
  }
  return std::nullopt;
}

}  // namespace handclasp::rpc
