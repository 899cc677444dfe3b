// Reading the spool's entries (spool.h), for the flush and `spool list`.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "client/cli/spool_fs.h"
#include "client/lib/client.h"

namespace handclasp::cli {

struct SpoolEntry {
  std::string file;  // its path
  std::string created;
  int64_t created_unix_ms = 0;
  client::v1::AddPointsRequest request;
};

// The entries' file names in `dir`, oldest first (sending order). An error
// when the folder cannot be read; a missing folder is NOT_FOUND.
Status ListSpoolEntries(SpoolFs& fs, const std::string& dir, std::vector<std::string>* names);
// The same, empty on any error (for `spool list` and counts).
std::vector<std::string> SpoolEntryNames(const std::string& dir);

// Reads and parses one entry file. INVALID_ARGUMENT when the file is there
// but is not a valid entry (it will never be one); another code when it
// could not be read (NOT_FOUND: it is gone), which says nothing about it.
Status ReadSpoolEntry(SpoolFs& fs, const std::string& path, SpoolEntry* entry);
// The same on the real file system; false with `error` on either failure.
bool ReadSpoolEntry(const std::string& path, SpoolEntry* entry, std::string* error);

}  // namespace handclasp::cli
