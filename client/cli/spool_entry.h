// Reading the spool's entries (spool.h), for the flush and `spool list`.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "client/lib/client.h"

namespace handclasp::cli {

struct SpoolEntry {
  std::string file;  // its path
  std::string created;
  int64_t created_unix_ms = 0;
  client::v1::AddPointsRequest request;
};

// The entries' file names in `dir`, oldest first (sending order).
std::vector<std::string> SpoolEntryNames(const std::string& dir);

// Parses one entry file; false with `error` when it is not a valid entry.
bool ReadSpoolEntry(const std::string& path, SpoolEntry* entry, std::string* error);

}  // namespace handclasp::cli
