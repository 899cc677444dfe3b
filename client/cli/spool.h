// The spool of a cell PC: pushes (point add / point import batches) that
// could not reach handclaspd (UNAVAILABLE, DEADLINE_EXCEEDED) are kept in a
// local folder (--spool DIR or $HANDCLASP_SPOOL) and sent later with their
// original request ids, so that each lands exactly once.
//
//   DIR/<unix-ns>-<seq>-<request_id>.json   one spooled AddPoints batch
//   DIR/rejected/<same>.json (+ .error)     entries the server refused
//   DIR/.lock                               flock: one flusher at a time
//
// An entry is written to a temp file, fsync'd, renamed into place and the
// folder fsync'd: a crash leaves either nothing or a complete entry. It is
// removed only after the server acknowledged the batch (AddPoints OK, a
// replay or not). A flush sends the entries in order and stops at the first
// transient error, keeping the rest; an entry refused for good
// (INVALID_ARGUMENT, NOT_FOUND, FAILED_PRECONDITION, ...) is moved to
// rejected/ so it cannot block the queue.
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <cstddef>
#include <string>
#include <vector>

#include "client/cli/global_options.h"
#include "client/lib/client.h"

namespace handclasp::cli {

// True when a push that failed with `status` should be spooled (a spool is
// configured and the error is UNAVAILABLE or DEADLINE_EXCEEDED).
bool ShouldSpool(const GlobalOptions& global, const Status& status);

// Appends `request` durably to the spool `dir` (created if missing). The
// entry's path in `path`; false with `error` on failure.
bool SpoolAppend(const std::string& dir, const client::v1::AddPointsRequest& request,
                 std::string* path, std::string* error);

struct SpoolFlushReport {
  bool busy = false;                  // another process holds the lock
  size_t sent = 0;                    // batches acknowledged (and removed)
  size_t replayed = 0;                // of those, batches the server had already stored
  size_t points = 0;                  // points in the acknowledged batches
  size_t remaining = 0;               // entries still waiting
  Status stop_status;                 // the transient error that stopped the flush, if any
  std::vector<std::string> rejected;  // "<file>: <error>" for entries moved to rejected/
  std::string local_error;            // a local failure (cannot read the folder, ...)
  size_t removed_temps = 0;           // stale .tmp-* files of interrupted writes removed
};

// The half-written `.tmp-*` files a crash or power cut left in the spool
// folder (WriteDurably renames a temp file into place; until then the entry
// does not exist): removed when older than this, so that a write in progress
// in another process (milliseconds) is never touched. Done at every flush and
// append. Returns how many were removed.
inline constexpr std::chrono::seconds kStaleTempAge{600};
size_t RemoveStaleTemps(const std::string& dir);

// Sends the spooled entries in order through `client`. `lock_wait`: how long
// to wait for the lock (0: give up at once; report.busy). Stops (keeping the
// rest) at the first transient error or when `deadline` has passed.
SpoolFlushReport FlushSpool(const std::string& dir, client::Client& client,
                            std::chrono::milliseconds lock_wait,
                            std::chrono::steady_clock::time_point deadline);

// Called before a command talks to the server (service_util.h Connection):
// with a spool configured, flushes it once per process, quietly and within a
// few seconds. A no-op after SkipAutoFlush().
void FlushSpoolBeforeCall(const GlobalOptions& global);
void SkipAutoFlush();

// A progress bar on stderr, drawn only when stderr is a terminal:
//   [=========>          ] 3/10 batches
class ProgressBar {
 public:
  ProgressBar(size_t total, std::string unit, bool enabled);
  ~ProgressBar();
  ProgressBar(const ProgressBar&) = delete;
  ProgressBar& operator=(const ProgressBar&) = delete;
  void Update(size_t done);
  void Finish();  // clears the bar's line

  // isatty(2) and total > 1.
  static bool ShouldShow(size_t total);

 private:
  size_t total_;
  std::string unit_;
  bool enabled_;
  bool drawn_ = false;
};

}  // namespace handclasp::cli

namespace handclasp::cli {

// `spool list` and `spool flush` (spool_commands.cc).
void AddSpoolCommands(CLI::App& app, GlobalOptions& global, int& exit_code);

}  // namespace handclasp::cli
