// The spool of a cell PC: pushes (point add / point import batches) that
// could not reach handclaspd (UNAVAILABLE, DEADLINE_EXCEEDED) are kept in a
// local folder (--spool DIR or $HANDCLASP_SPOOL) and sent later with their
// original request ids, so that each lands exactly once.
//
//   DIR/<unix-ns>-<seq>-<request_id>.json   one spooled AddPoints batch
//   DIR/rejected/<same>.json (+ .error)     entries the server refused for good
//   DIR/.lock                               flock: one flusher at a time
//
// An entry is written to a temp file, fsync'd, renamed into place and the
// folder fsync'd: a crash or a power cut leaves either nothing or a complete
// entry, and once SpoolAppend returned the entry survives any cut. It is
// removed only after the server acknowledged the batch (AddPoints OK, a
// replay or not); a cut before the removal is durable makes the next flush
// send it again under the same request id, which the server answers as a
// replay. A flush sends the entries in order and decides on each error by
// its machine-readable reason (DecideSpooledEntry): a batch that can never
// be stored moves to rejected/, one that a person must unblock is kept and
// skipped, and an error of the server or the link stops the flush. All file
// operations go through a SpoolFs (spool_fs.h; the real one by default).
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <cstddef>
#include <string>
#include <vector>

#include "client/cli/global_options.h"
#include "client/cli/spool_fs.h"
#include "client/lib/client.h"

namespace handclasp::cli {

// True when a push that failed with `status` should be spooled (a spool is
// configured and the error is UNAVAILABLE or DEADLINE_EXCEEDED).
bool ShouldSpool(const GlobalOptions& global, const Status& status);

// What a flush does with a spooled entry the server answered with an error.
enum class SpoolDecision {
  // The batch itself can never be stored (its session is full, closed or
  // gone, a field is invalid, its request id was used for other points):
  // moved to rejected/ with a .error file; the flush goes on.
  kReject,
  // The server or the link is away or overloaded, or the caller's token is
  // refused: every entry would fail alike. This one and the rest are kept;
  // the flush stops.
  kKeepAndStop,
  // This entry cannot be stored now for a reason of its own that a person
  // can remove without the batch being wrong (no permission for its cell, a
  // server bug it triggers, an ambiguous old-server answer): kept, skipped;
  // the flush goes on with the next entry.
  kKeepAndGoOn,
};
const char* SpoolDecisionName(SpoolDecision decision);  // "reject", "keep-and-stop", ...

// The decision for a failed AddPoints of a spooled entry: on the error's
// reason (core/error_reason.h), else, for an error without a reason (made by
// gRPC itself, or by an older server) or with a reason this client does not
// know, on its code. The table is in client/README.md ("The spool").
// Precondition: !status.ok().
SpoolDecision DecideSpooledEntry(const Status& status);

// Appends `request` durably to the spool `dir` (created if missing). The
// entry's path in `path`; false with `error` on failure. Once it returned
// true the entry survives a power cut.
bool SpoolAppend(SpoolFs& fs, const std::string& dir, const client::v1::AddPointsRequest& request,
                 std::string* path, std::string* error);
inline bool SpoolAppend(const std::string& dir, const client::v1::AddPointsRequest& request,
                        std::string* path, std::string* error) {
  return SpoolAppend(PosixSpoolFs(), dir, request, path, error);
}

struct SpoolFlushReport {
  bool busy = false;                  // another process holds the lock
  size_t sent = 0;                    // batches acknowledged (and removed)
  size_t replayed = 0;                // of those, batches the server had already stored
  size_t points = 0;                  // points in the acknowledged batches
  size_t remaining = 0;               // entries still waiting
  Status stop_status;                 // the error that stopped the flush (kKeepAndStop), if any
  std::vector<std::string> rejected;  // "<file>: <error>" for entries moved to rejected/
  std::vector<std::string> kept;      // "<file>: <error>" for entries kept and skipped
  Status kept_status;                 // the error of the first of those
  std::string local_error;            // a local failure (cannot read the folder, ...)
  size_t removed_temps = 0;           // stale .tmp-* files of interrupted writes removed
};

// The half-written `.tmp-*` files a crash or power cut left in the spool
// folder (WriteDurably renames a temp file into place; until then the entry
// does not exist): removed when older than this, so that a write in progress
// in another process (milliseconds) is never touched. Done at every flush and
// append. Returns how many were removed.
inline constexpr std::chrono::seconds kStaleTempAge{600};
size_t RemoveStaleTemps(SpoolFs& fs, const std::string& dir);
inline size_t RemoveStaleTemps(const std::string& dir) {
  return RemoveStaleTemps(PosixSpoolFs(), dir);
}

// Sends the spooled entries in order through `client`. `lock_wait`: how long
// to wait for the lock (0: give up at once; report.busy). Stops (keeping the
// rest) at the first kKeepAndStop error, at a local file error or when
// `deadline` has passed.
SpoolFlushReport FlushSpool(SpoolFs& fs, const std::string& dir, client::Client& client,
                            std::chrono::milliseconds lock_wait,
                            std::chrono::steady_clock::time_point deadline);
inline SpoolFlushReport FlushSpool(const std::string& dir, client::Client& client,
                                   std::chrono::milliseconds lock_wait,
                                   std::chrono::steady_clock::time_point deadline) {
  return FlushSpool(PosixSpoolFs(), dir, client, lock_wait, deadline);
}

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
