// The machine-readable reason of an error on the wire: gRPC's rich error
// model, a google.rpc.Status with one google.rpc.ErrorInfo carried in the
// call's error details (the `grpc-status-details-bin` trailer, AIP-193).
// The server encodes, the client library decodes; both through these two
// functions, so the two ends cannot drift apart.
#pragma once

#include <map>
#include <optional>
#include <string>

namespace handclasp::rpc {

struct ErrorInfo {
  std::string reason;  // UPPER_SNAKE_CASE, e.g. "SESSION_FULL"
  std::string domain;  // who defines the reason, e.g. "handclasp.v1"
  std::map<std::string, std::string> metadata;
};

// The bytes for grpc::Status(code, message, details).
std::string EncodeErrorDetails(int code, const std::string& message, const ErrorInfo& info);

// The ErrorInfo inside error details; nullopt when there is none (an older
// server, an error made by gRPC itself) or the bytes do not parse.
std::optional<ErrorInfo> DecodeErrorDetails(const std::string& details);

}  // namespace handclasp::rpc
