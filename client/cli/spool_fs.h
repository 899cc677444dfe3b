// The file-system operations of the spool (spool.h), behind an interface so
// that a test can put a simulated disk under the spool: one that forgets, at
// a power cut, whatever was not yet durable (tests/cli/sim_spool_fs.h). The
// spool's promises (an entry survives once its append returned; a batch is
// never sent twice as two batches) rest on the order of these calls and on
// which of them are fsyncs, which is exactly what such a test checks.
//
// Durability, as POSIX gives it and as the spool relies on it: a file's
// content is durable after FsyncFile of that file; a name in a folder (a
// creation, a rename, a removal) is durable after FsyncDir of that folder.
// Nothing else is assumed: not that a rename is durable by itself, not that
// an fsync of a file makes its name durable.
#pragma once

#include <chrono>
#include <memory>
#include <string>
#include <vector>

#include "core/status.h"

namespace handclasp::cli {

struct SpoolFileInfo {
  std::string name;  // within its folder (List) or the path given (Stat)
  bool is_regular = false;
  bool is_dir = false;
  std::chrono::system_clock::time_point mtime;
};

// Held while a flush runs; released by destruction.
class SpoolLock {
 public:
  virtual ~SpoolLock() = default;
};

// Every call returns OK or an error whose message names the path and the
// cause ("cannot write DIR/x: No space left on device"). A missing file or
// folder is NOT_FOUND, so that callers can tell "gone" from "broken".
class SpoolFs {
 public:
  virtual ~SpoolFs() = default;
  // Creates `path` (or truncates it) with `content`; durable after FsyncFile.
  virtual Status WriteFile(const std::string& path, const std::string& content) = 0;
  // Makes the content of `path` durable (not its name: FsyncDir does that).
  virtual Status FsyncFile(const std::string& path) = 0;
  // Renames `from` to `to`, replacing `to`; durable after FsyncDir of both
  // folders.
  virtual Status Rename(const std::string& from, const std::string& to) = 0;
  // Removes the file `path`; durable after FsyncDir of its folder.
  virtual Status Unlink(const std::string& path) = 0;
  // Makes the creations, renames and removals in `dir` durable.
  virtual Status FsyncDir(const std::string& dir) = 0;
  // Creates the folder `dir` (its parent must exist). `created` false when
  // it existed already; an existing non-folder is an error.
  virtual Status MakeDir(const std::string& dir, bool* created) = 0;
  // The entries of `dir`, without "." and "..", in no particular order.
  virtual Status List(const std::string& dir, std::vector<SpoolFileInfo>* entries) = 0;
  virtual Status ReadFile(const std::string& path, std::string* content) = 0;
  virtual Status Stat(const std::string& path, SpoolFileInfo* info) = 0;
  // Takes the exclusive lock of the spool `dir` (DIR/.lock), waiting up to
  // `wait` for another holder. OK with a null `lock` when it stayed busy.
  virtual Status Lock(const std::string& dir, std::chrono::milliseconds wait,
                      std::unique_ptr<SpoolLock>* lock) = 0;
};

// The real file system (open/write/fsync/rename/unlink/flock); the spool's
// default. One instance for the process; stateless, so thread-safe.
SpoolFs& PosixSpoolFs();

}  // namespace handclasp::cli
