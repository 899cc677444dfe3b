// A test-only SQLite VFS that simulates a power cut: it wraps the default
// ("unix") VFS, passes every read and write through to the real files (so
// SQLite always sees a consistent file while it runs) and keeps beside each
// file a "durable image", the bytes that would survive losing power.
//
// The model of the disk:
// - A write or truncate is pending until the next xSync of that file (any
//   handle of the same path, as fsync flushes the inode); xSync applies the
//   pending changes of the file to its durable image, in order. The real
//   fsync is skipped: the durable image is what the test restores from, so
//   the real disk's durability does not matter (and the test stays fast).
// - A file that was created and never synced does not survive. The first
//   xSync of a file makes its directory entry durable too (SQLite's unix VFS
//   fsyncs the folder of a new journal at its first sync).
// - xDelete is durable at once (simplification: unlinks are not reordered
//   with later writes; SQLite only deletes a journal or WAL after the
//   database file it protects was synced).
// - The -shm file (the WAL index, xShm*) is memory, not disk: passed
//   through, and deleted by RestoreDurableImages.
// - Files that existed before this VFS first saw them (since Install or the
//   last Reset/RestoreDurableImages) count as durable as they are.
// - Temporary files (no name, or delete-on-close) pass through untracked.
//
// The power cut: ArmCut(n) makes the n-th counted operation from now fail,
// and every counted operation after it, with SQLITE_IOERR_*; nothing reaches
// a durable image any more. Counted operations are xWrite, xTruncate, xSync
// and xDelete of tracked files. After the store is closed,
// RestoreDurableImages(seed) rewrites every tracked file as a disk may hold it
// after the cut: its durable image plus a seeded random subset of the writes
// still pending: per file none of them, all of them, or each one with
// probability 1/2, applied in order; the last one of a file possibly torn at
// a 512-byte sector boundary, its tail keeping the old bytes.
//
// set_drop_syncs(true): xSync returns SQLITE_OK but makes nothing durable
// (a disk or file system that drops the fsync of the commit); the test that
// proves the power-loss test can fail.
#pragma once

#include <cstdint>
#include <string>

namespace handclasp::db::testing {

class PowerLossVfs {
 public:
  // The registered name.
  static constexpr const char* kName = "powerloss";

  // Registers the VFS (once per process) as the default VFS, so every
  // sqlite3_open in the process, the store's included, goes through it.
  static PowerLossVfs& Install();

  // Counted operations (writes, truncates, syncs, deletes) since Install.
  int64_t ops() const;
  // The n-th counted operation from now (n >= 1) and all later ones fail.
  void ArmCut(int64_t n);
  // Whether the power is cut.
  bool cut() const;
  void set_drop_syncs(bool drop);

  struct RestoreStats {
    int files_restored = 0;       // rewritten from their durable image
    int files_lost = 0;           // never synced (or deleted): removed
    int64_t pending_writes = 0;   // unsynced writes and truncates at the cut
    int64_t pending_applied = 0;  // of those, applied to the restored file
    int torn_writes = 0;          // applied only up to a sector boundary
  };
  // Call with every connection closed. Rewrites every tracked file from its
  // durable image plus a random (seeded) subset of its pending writes,
  // removes the files that do not survive and the -shm files, and then
  // forgets everything: the power is back, no cut armed, syncs honoured.
  RestoreStats RestoreDurableImages(uint64_t seed);

  // Forgets every tracked file (the files as they are become durable the
  // next time they are opened), disarms the cut and honours syncs again.
  // Call with every connection closed.
  void Reset();

 private:
  PowerLossVfs() = default;
};

}  // namespace handclasp::db::testing
