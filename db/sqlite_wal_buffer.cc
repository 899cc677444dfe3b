// The WAL write-gathering VFS (sqlite_wal_buffer.h says why and when it is
// safe). Every method but xOpen forwards to the wrapped VFS; only files
// opened as SQLITE_OPEN_WAL get the buffering methods, the others are the
// wrapped VFS's own files in our slot.
#include "db/sqlite_wal_buffer.h"

#include <sqlite3.h>

#include <algorithm>
#include <atomic>
#include <cstdlib>
#include <cstring>
#include <mutex>

namespace handclasp::db::internal {
namespace {

sqlite3_vfs* g_real_vfs = nullptr;  // set once, before the VFS is registered
std::atomic<long long> g_requested_writes{0};
std::atomic<long long> g_system_writes{0};

// A WAL file: our header, then the wrapped VFS's own file object.
struct WalFile {
  sqlite3_file base;    // pMethods = kWalMethods; must be first
  sqlite3_file* real;   // the wrapped file, in the same allocation
  char* buffer;         // kWalBufferBytes, allocated at the first write
  sqlite3_int64 start;  // file offset of buffer[0]
  size_t length;        // bytes held
};

// The wrapped file lives right after our header, aligned as SQLite aligns
// its own allocations (8 bytes).
constexpr size_t kRealOffset = (sizeof(WalFile) + 7) & ~size_t{7};

WalFile* AsWal(sqlite3_file* file) { return reinterpret_cast<WalFile*>(file); }
const sqlite3_io_methods& RealMethods(const WalFile* f) { return *f->real->pMethods; }

// The unix VFS keeps only the low 17 bits of a write's size (seekAndWriteFd:
// nBuf &= 0x1ffff), so one call must stay under 128 KiB.
constexpr size_t kMaxWriteBytes = 124 * 1024;

// Writes what is held, in pieces of kMaxWriteBytes. The buffer is empty
// afterwards whatever the outcome: a failed write fails the transaction it
// belongs to, which SQLite then writes again from its own pages.
int Flush(WalFile* f) {
  const size_t length = f->length;
  f->length = 0;
  for (size_t done = 0; done < length; done += kMaxWriteBytes) {
    const size_t piece = std::min(kMaxWriteBytes, length - done);
    g_system_writes.fetch_add(1, std::memory_order_relaxed);
    const int rc = RealMethods(f).xWrite(f->real, f->buffer + done, static_cast<int>(piece),
                                         f->start + static_cast<sqlite3_int64>(done));
    if (rc != SQLITE_OK) return rc;
  }
  return SQLITE_OK;
}

int WalClose(sqlite3_file* file) {
  WalFile* f = AsWal(file);
  const int flushed = Flush(f);
  const int closed = RealMethods(f).xClose(f->real);
  std::free(f->buffer);
  f->buffer = nullptr;
  return flushed != SQLITE_OK ? flushed : closed;
}

int WalRead(sqlite3_file* file, void* data, int amount, sqlite3_int64 offset) {
  WalFile* f = AsWal(file);
  // The writer reads its own WAL only off the hot path (a checksum rewrite,
  // a page it spilled): write first, then read what the file holds.
  if (const int rc = Flush(f); rc != SQLITE_OK) return rc;
  return RealMethods(f).xRead(f->real, data, amount, offset);
}

int WalWrite(sqlite3_file* file, const void* data, int amount, sqlite3_int64 offset) {
  WalFile* f = AsWal(file);
  g_requested_writes.fetch_add(1, std::memory_order_relaxed);
  const auto size = static_cast<size_t>(amount);
  if (f->length > 0 && offset == f->start + static_cast<sqlite3_int64>(f->length) &&
      f->length + size <= kWalBufferBytes) {
    std::memcpy(f->buffer + f->length, data, size);
    f->length += size;
    return SQLITE_OK;
  }
  // Anywhere else (the next transaction after a WAL restart, a frame
  // rewritten in place): what is held goes first, in the order SQLite wrote.
  if (const int rc = Flush(f); rc != SQLITE_OK) return rc;
  if (size < kMaxWriteBytes) {
    if (f->buffer == nullptr) f->buffer = static_cast<char*>(std::malloc(kWalBufferBytes));
    if (f->buffer != nullptr) {
      std::memcpy(f->buffer, data, size);
      f->start = offset;
      f->length = size;
      return SQLITE_OK;
    }
  }
  g_system_writes.fetch_add(1, std::memory_order_relaxed);
  return RealMethods(f).xWrite(f->real, data, amount, offset);
}

int WalTruncate(sqlite3_file* file, sqlite3_int64 size) {
  WalFile* f = AsWal(file);
  if (const int rc = Flush(f); rc != SQLITE_OK) return rc;
  return RealMethods(f).xTruncate(f->real, size);
}

// The one that matters: every commit's frames reach the file before the
// fsync that makes them durable, and before SQLite publishes them.
int WalSync(sqlite3_file* file, int flags) {
  WalFile* f = AsWal(file);
  if (const int rc = Flush(f); rc != SQLITE_OK) return rc;
  return RealMethods(f).xSync(f->real, flags);
}

int WalFileSize(sqlite3_file* file, sqlite3_int64* size) {
  WalFile* f = AsWal(file);
  if (const int rc = Flush(f); rc != SQLITE_OK) return rc;
  return RealMethods(f).xFileSize(f->real, size);
}

int WalLock(sqlite3_file* file, int level) {
  return RealMethods(AsWal(file)).xLock(AsWal(file)->real, level);
}
int WalUnlock(sqlite3_file* file, int level) {
  return RealMethods(AsWal(file)).xUnlock(AsWal(file)->real, level);
}
int WalCheckReservedLock(sqlite3_file* file, int* out) {
  return RealMethods(AsWal(file)).xCheckReservedLock(AsWal(file)->real, out);
}
int WalFileControl(sqlite3_file* file, int op, void* arg) {
  return RealMethods(AsWal(file)).xFileControl(AsWal(file)->real, op, arg);
}
int WalSectorSize(sqlite3_file* file) {
  return RealMethods(AsWal(file)).xSectorSize(AsWal(file)->real);
}
int WalDeviceCharacteristics(sqlite3_file* file) {
  return RealMethods(AsWal(file)).xDeviceCharacteristics(AsWal(file)->real);
}

// A WAL file has no shared memory and is never memory-mapped (both belong to
// the database file); these answer as a VFS without them would.
int WalShmMap(sqlite3_file*, int, int, int, void volatile**) { return SQLITE_IOERR_SHMMAP; }
int WalShmLock(sqlite3_file*, int, int, int) { return SQLITE_IOERR_SHMLOCK; }
void WalShmBarrier(sqlite3_file*) {}
int WalShmUnmap(sqlite3_file*, int) { return SQLITE_OK; }
int WalFetch(sqlite3_file*, sqlite3_int64, int, void** out) {
  *out = nullptr;  // "no mapping": SQLite reads with xRead instead
  return SQLITE_OK;
}
int WalUnfetch(sqlite3_file*, sqlite3_int64, void*) { return SQLITE_OK; }

const sqlite3_io_methods kWalMethods = {
    3,
    WalClose,
    WalRead,
    WalWrite,
    WalTruncate,
    WalSync,
    WalFileSize,
    WalLock,
    WalUnlock,
    WalCheckReservedLock,
    WalFileControl,
    WalSectorSize,
    WalDeviceCharacteristics,
    WalShmMap,
    WalShmLock,
    WalShmBarrier,
    WalShmUnmap,
    WalFetch,
    WalUnfetch,
};

int Open(sqlite3_vfs* /*vfs*/, const char* name, sqlite3_file* file, int flags, int* out_flags) {
  if ((flags & SQLITE_OPEN_WAL) == 0) {
    // Not a WAL file: the wrapped VFS's file, in our (larger) slot.
    return g_real_vfs->xOpen(g_real_vfs, name, file, flags, out_flags);
  }
  WalFile* f = AsWal(file);
  f->base.pMethods = nullptr;
  f->real = reinterpret_cast<sqlite3_file*>(reinterpret_cast<char*>(file) + kRealOffset);
  f->buffer = nullptr;
  f->start = 0;
  f->length = 0;
  const int rc = g_real_vfs->xOpen(g_real_vfs, name, f->real, flags, out_flags);
  if (rc != SQLITE_OK) {
    // SQLite closes a file whose pMethods is set even when the open failed:
    // close the wrapped one here and leave ours unset.
    if (f->real->pMethods != nullptr) (void)f->real->pMethods->xClose(f->real);
    return rc;
  }
  f->base.pMethods = &kWalMethods;
  return SQLITE_OK;
}

int Delete(sqlite3_vfs*, const char* name, int sync_dir) {
  return g_real_vfs->xDelete(g_real_vfs, name, sync_dir);
}
int Access(sqlite3_vfs*, const char* name, int flags, int* out) {
  return g_real_vfs->xAccess(g_real_vfs, name, flags, out);
}
int FullPathname(sqlite3_vfs*, const char* name, int size, char* out) {
  return g_real_vfs->xFullPathname(g_real_vfs, name, size, out);
}
void* DlOpen(sqlite3_vfs*, const char* name) { return g_real_vfs->xDlOpen(g_real_vfs, name); }
void DlError(sqlite3_vfs*, int size, char* out) { g_real_vfs->xDlError(g_real_vfs, size, out); }
void (*DlSym(sqlite3_vfs*, void* handle, const char* symbol))(void) {
  return g_real_vfs->xDlSym(g_real_vfs, handle, symbol);
}
void DlClose(sqlite3_vfs*, void* handle) { g_real_vfs->xDlClose(g_real_vfs, handle); }
int Randomness(sqlite3_vfs*, int size, char* out) {
  return g_real_vfs->xRandomness(g_real_vfs, size, out);
}
int Sleep(sqlite3_vfs*, int microseconds) { return g_real_vfs->xSleep(g_real_vfs, microseconds); }
int CurrentTime(sqlite3_vfs*, double* out) { return g_real_vfs->xCurrentTime(g_real_vfs, out); }
int GetLastError(sqlite3_vfs*, int size, char* out) {
  return g_real_vfs->xGetLastError(g_real_vfs, size, out);
}
int CurrentTimeInt64(sqlite3_vfs*, sqlite3_int64* out) {
  return g_real_vfs->xCurrentTimeInt64(g_real_vfs, out);
}

sqlite3_vfs g_vfs;  // filled by RegisterWalBufferVfs

}  // namespace

int RegisterWalBufferVfs() {
  static std::once_flag once;
  static int result = SQLITE_OK;
  std::call_once(once, [] {
    if ((result = sqlite3_initialize()) != SQLITE_OK) return;
    g_real_vfs = sqlite3_vfs_find(nullptr);
    // Version 2 of the VFS object: what the forwarders above cover. The
    // wrapped VFS must have xCurrentTimeInt64 (every built-in one does).
    if (g_real_vfs == nullptr || g_real_vfs->iVersion < 2) {
      result = SQLITE_ERROR;
      return;
    }
    g_vfs = sqlite3_vfs{};
    g_vfs.iVersion = 2;
    g_vfs.szOsFile = static_cast<int>(kRealOffset) + g_real_vfs->szOsFile;
    g_vfs.mxPathname = g_real_vfs->mxPathname;
    g_vfs.zName = kWalBufferVfsName;
    g_vfs.xOpen = Open;
    g_vfs.xDelete = Delete;
    g_vfs.xAccess = Access;
    g_vfs.xFullPathname = FullPathname;
    g_vfs.xDlOpen = DlOpen;
    g_vfs.xDlError = DlError;
    g_vfs.xDlSym = DlSym;
    g_vfs.xDlClose = DlClose;
    g_vfs.xRandomness = Randomness;
    g_vfs.xSleep = Sleep;
    g_vfs.xCurrentTime = CurrentTime;
    g_vfs.xGetLastError = GetLastError;
    g_vfs.xCurrentTimeInt64 = CurrentTimeInt64;
    result = sqlite3_vfs_register(&g_vfs, /*makeDflt=*/0);
  });
  return result;
}

WalBufferCounts GetWalBufferCounts() {
  return {g_requested_writes.load(std::memory_order_relaxed),
          g_system_writes.load(std::memory_order_relaxed)};
}

}  // namespace handclasp::db::internal
