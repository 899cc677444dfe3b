// The log of handclaspd (stderr), in one of two formats (`--log-format`):
//   text  (default) spdlog's "[time] [handclaspd] [level] message" lines; a
//         call is "GetCell cell=c1 code=OK duration_ms=0.42 peer=... token=..."
//   json  one JSON object per line, for journald and log stacks: every line
//         has "time" (RFC 3339, UTC, microseconds) and "level" ("info",
//         "warning", "error", ...); a call line (LogCall) has "method",
//         "cell", "code", "duration_ms" (a number), "actor", "peer" and, when
//         not OK, "msg"; any other line has "msg". Strings are escaped as JSON
//         wants (quotes, backslashes, control characters; bytes that are not
//         UTF-8 become U+FFFD), so a line never breaks whatever a client sent.
// Tokens are never logged in either format (only the token's name).
#pragma once

#include <spdlog/common.h>

#include <string>
#include <string_view>

#include "core/status.h"

namespace handclasp::server {

enum class LogFormat { kText, kJson };

// "text" | "json"; kInvalidArgument otherwise.
StatusOr<LogFormat> ParseLogFormat(std::string_view name);

// Creates the logger "handclaspd" on stderr in `format` as spdlog's default
// logger (with the call logger beside it), at `level`, flushed from info up.
void SetUpLogging(LogFormat format, spdlog::level::level_enum level);

// One call, as RunHandler (handler.cc) logs it.
struct CallRecord {
  std::string_view method;  // "GetCell"
  std::string_view cell;    // "" when the request named none
  std::string_view code;    // "OK", "NOT_FOUND", ...
  double duration_ms = 0.0;
  // Who: the token's name with tokens, else the unauthenticated
  // x-handclasp-actor; "" when unknown.
  std::string_view actor;
  // The token's name only (the text format's "token="); "" without tokens.
  std::string_view token_name;
  std::string_view peer;
  std::string_view message;  // the status message; "" when OK
};
void LogCall(spdlog::level::level_enum level, const CallRecord& call);

// The JSON object of a call line without "time" and "level" (LogCall's json
// form; for tests).
std::string CallJson(const CallRecord& call);

}  // namespace handclasp::server
