// Helpers shared by the commands that talk to handclaspd (the service
// commands: cell_, session_, point_, calibration_commands.cc, watch_command.cc,
// audit_command.cc, service_commands.cc; and the field workflows: export,
// recalibrate, pose input).
#pragma once

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>

#include "client/cli/commands.h"
#include "client/cli/exit_codes.h"
#include "client/cli/global_options.h"
#include "client/cli/service_json.h"
#include "client/cli/spool.h"
#include "client/cli/text_format.h"
#include "client/lib/client.h"

namespace handclasp::cli {

// $HANDCLASP_ACTOR, else $USER, else "".
inline std::string Actor() {
  for (const char* var : {"HANDCLASP_ACTOR", "USER"}) {
    const char* value = std::getenv(var);
    if (value != nullptr && *value != '\0') return value;
  }
  return {};
}

// The connection of a command that talks to the server; with a spool
// configured, first sends what it holds (FlushSpoolBeforeCall, spool.h).
inline client::ConnectionOptions Connection(const GlobalOptions& global) {
  FlushSpoolBeforeCall(global);
  client::ConnectionOptions options;
  options.target = global.server;
  options.timeout =
      std::chrono::milliseconds(std::max<long long>(1, std::llround(global.timeout_s * 1000.0)));
  options.actor = Actor();
  options.token = global.token;
  options.tls = {global.ca, global.cert, global.key};
  return options;
}

// Two FNV-1a 64-bit hashes with different offsets: 32 hex digits. Used for
// content-derived request ids (point import, recalibrate; not a security
// measure).
inline std::string ContentHash(const std::string& content) {
  uint64_t h1 = 14695981039346656037ull;
  uint64_t h2 = 0x84222325cbf29ce4ull;
  for (unsigned char c : content) {
    h1 = (h1 ^ c) * 1099511628211ull;
    h2 = (h2 ^ c) * 0x100000001b3ull;
    h2 ^= h2 >> 29;
  }
  char text[40];
  std::snprintf(text, sizeof(text), "%016llx%016llx", static_cast<unsigned long long>(h1),
                static_cast<unsigned long long>(h2));
  return text;
}

inline bool StartsWith(const std::string& s, const std::string& prefix) {
  return s.rfind(prefix, 0) == 0;
}

// "c1" or "cells/c1" -> "cells/c1".
inline std::string CellName(const std::string& cell) {
  return StartsWith(cell, "cells/") ? cell : "cells/" + cell;
}

// SID or "cells/c1/sessions/SID" -> "cells/c1/sessions/SID".
inline std::string SessionName(const std::string& cell, const std::string& session) {
  return StartsWith(session, "cells/") ? session : CellName(cell) + "/sessions/" + session;
}

inline std::string CalibrationName(const std::string& cell, const std::string& version) {
  return CellName(cell) + "/calibrations/" + version;
}

// "x, y, z" with `decimals` decimals (Fixed, text_format.h).
inline std::string Xyz(const v1::Vector3& v, int decimals = 3) {
  return Fixed(v.x(), decimals) + ", " + Fixed(v.y(), decimals) + ", " + Fixed(v.z(), decimals);
}

// Prints JSON or the table; kExitOther when stdout cannot be written.
inline int Emit(const GlobalOptions& global, const nlohmann::json& json, const std::string& table) {
  if (global.json()) {
    std::cout << Dump(json) << "\n";
  } else {
    std::cout << table;
  }
  std::cout.flush();
  if (!std::cout) {
    PrintError("cannot write the result to stdout");
    return kExitOther;
  }
  return kExitOk;
}

}  // namespace handclasp::cli
