// A SQLite VFS that gathers the writes of a transaction to its WAL file into
// one write system call at the transaction's sync.
//
// Why: SQLite appends a WAL frame as two pwrite calls (the 24-byte frame
// header, then the page), so a group commit of a dozen AddPoints that dirties
// ~50 pages makes ~100 system calls while it holds the write lock. On a
// virtual machine, where a system call costs microseconds, that was most of
// the commit (1.4 ms of a 1.8 ms group at 32 writers; the fsync 0.1 ms).
//
// What it changes, and why durability does not: the WAL file's writes that
// follow each other (each starting where the last ended) are copied into a
// buffer and written with one pwrite (one per 124 KiB) when SQLite syncs the WAL, reads it,
// asks its size, truncates or closes it, writes elsewhere in it, or when the
// buffer is full (kWalBufferBytes). Nothing SQLite has been told is durable
// can be in the buffer: a commit's frames are written before the fsync that
// makes them durable, exactly as without the buffer. Nothing another
// connection can read is in it either, provided every commit syncs the WAL
// before publishing the new frames in the wal-index (-shm) file, which SQLite
// does with synchronous=FULL or EXTRA: so the writer connection opens with
// this VFS only where synchronous=FULL is set and read back (every
// Connection). The other files (database, -shm) are the default VFS's own,
// untouched. It wraps the default VFS of the moment it is first registered
// (at the first writer's open): a test VFS installed as the default before
// that (tests/db/power_loss_vfs.h) stays under it.
#pragma once

#include <cstddef>

namespace handclasp::db::internal {

// Name of the VFS, for sqlite3_open_v2. Registered by RegisterWalBufferVfs.
inline constexpr const char* kWalBufferVfsName = "handclasp-wal-buffer";

// Largest run of writes held before it is written anyway.
inline constexpr size_t kWalBufferBytes = size_t{1} << 20;

// Registers the VFS (not as the default) once per process, wrapping the
// default VFS at that moment; later calls do nothing. SQLITE_OK or SQLite's
// error code.
int RegisterWalBufferVfs();

// Write system calls the VFS has made on WAL files since the process
// started, and the writes SQLite asked for: their ratio is what it saved.
struct WalBufferCounts {
  long long requested_writes = 0;
  long long system_writes = 0;
};
WalBufferCounts GetWalBufferCounts();

}  // namespace handclasp::db::internal
