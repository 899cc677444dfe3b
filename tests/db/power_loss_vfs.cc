#include "tests/db/power_loss_vfs.h"

#include <sqlite3.h>

#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <mutex>
#include <random>
#include <set>
#include <string>
#include <vector>

namespace handclasp::db::testing {
namespace {

constexpr int64_t kSectorBytes = 512;

// A write (bytes at offset) or a truncate (to offset) not yet synced.
struct PendingChange {
  bool truncate = false;
  int64_t offset = 0;
  std::string bytes;
};

void Apply(const PendingChange& change, std::string* image) {
  if (change.truncate) {
    image->resize(static_cast<size_t>(change.offset));
    return;
  }
  const auto end = static_cast<size_t>(change.offset) + change.bytes.size();
  if (image->size() < end) image->resize(end, '\0');
  std::memcpy(image->data() + change.offset, change.bytes.data(), change.bytes.size());
}

// What the disk holds of one path.
struct TrackedFile {
  bool durable_exists = false;  // the directory entry survives a cut
  std::string durable;          // the bytes that survive a cut
  std::vector<PendingChange> pending;
  bool main_db = false;  // has a -shm file beside it
};

// The shared state of the VFS. One mutex: the store's connections run on
// several threads, and fsync semantics are per path, not per handle.
struct State {
  std::mutex mu;
  sqlite3_vfs* real = nullptr;
  std::map<std::string, TrackedFile> files;  // ordered: restores are reproducible
  int64_t ops = 0;
  int64_t cut_at = 0;  // 0: no cut armed
  bool cut = false;
  bool drop_syncs = false;

  // Counts one operation; false when it must fail (the power is cut).
  bool Tick() {
    if (cut) return false;
    ++ops;
    if (cut_at > 0 && ops >= cut_at) {
      cut = true;
      return false;
    }
    return true;
  }
};

State& TheState() {
  static State* state = new State();  // never destroyed: SQLite may outlive statics
  return *state;
}

// An open file: our header, then the real VFS's file object.
struct ShimFile {
  sqlite3_file base;
  const char* path;  // SQLite keeps the name valid until xClose; null: untracked
  sqlite3_file* real;
};

ShimFile* Shim(sqlite3_file* file) { return reinterpret_cast<ShimFile*>(file); }
sqlite3_file* Real(sqlite3_file* file) { return Shim(file)->real; }

int ShimClose(sqlite3_file* file) { return Real(file)->pMethods->xClose(Real(file)); }

int ShimRead(sqlite3_file* file, void* out, int amount, sqlite3_int64 offset) {
  return Real(file)->pMethods->xRead(Real(file), out, amount, offset);
}

int ShimWrite(sqlite3_file* file, const void* data, int amount, sqlite3_int64 offset) {
  ShimFile* shim = Shim(file);
  if (shim->path == nullptr) return shim->real->pMethods->xWrite(shim->real, data, amount, offset);
  State& state = TheState();
  std::lock_guard<std::mutex> lock(state.mu);
  if (!state.Tick()) return SQLITE_IOERR_WRITE;
  const int rc = shim->real->pMethods->xWrite(shim->real, data, amount, offset);
  if (rc == SQLITE_OK) {
    state.files[shim->path].pending.push_back(
        {false, offset, std::string(static_cast<const char*>(data), static_cast<size_t>(amount))});
  }
  return rc;
}

int ShimTruncate(sqlite3_file* file, sqlite3_int64 size) {
  ShimFile* shim = Shim(file);
  if (shim->path == nullptr) return shim->real->pMethods->xTruncate(shim->real, size);
  State& state = TheState();
  std::lock_guard<std::mutex> lock(state.mu);
  if (!state.Tick()) return SQLITE_IOERR_TRUNCATE;
  const int rc = shim->real->pMethods->xTruncate(shim->real, size);
  if (rc == SQLITE_OK) state.files[shim->path].pending.push_back({true, size, {}});
  return rc;
}

int ShimSync(sqlite3_file* file, int flags) {
  ShimFile* shim = Shim(file);
  if (shim->path == nullptr) return shim->real->pMethods->xSync(shim->real, flags);
  State& state = TheState();
  std::lock_guard<std::mutex> lock(state.mu);
  if (!state.Tick()) return SQLITE_IOERR_FSYNC;
  if (state.drop_syncs) return SQLITE_OK;  // acknowledged, but nothing is durable
  TrackedFile& tracked = state.files[shim->path];
  for (const PendingChange& change : tracked.pending) Apply(change, &tracked.durable);
  tracked.pending.clear();
  tracked.durable_exists = true;
  return SQLITE_OK;
}

int ShimFileSize(sqlite3_file* file, sqlite3_int64* size) {
  return Real(file)->pMethods->xFileSize(Real(file), size);
}
int ShimLock(sqlite3_file* file, int lock) { return Real(file)->pMethods->xLock(Real(file), lock); }
int ShimUnlock(sqlite3_file* file, int lock) {
  return Real(file)->pMethods->xUnlock(Real(file), lock);
}
int ShimCheckReservedLock(sqlite3_file* file, int* out) {
  return Real(file)->pMethods->xCheckReservedLock(Real(file), out);
}

int ShimFileControl(sqlite3_file* file, int op, void* arg) {
  return Real(file)->pMethods->xFileControl(Real(file), op, arg);
}

int ShimSectorSize(sqlite3_file* file) { return Real(file)->pMethods->xSectorSize(Real(file)); }

int ShimDeviceCharacteristics(sqlite3_file* file) {
  // Only power-safe overwrite (the unix default) is kept: batch-atomic
  // writes or a sequential device would let SQLite skip the journal or a
  // sync this model relies on.
  return Real(file)->pMethods->xDeviceCharacteristics(Real(file)) &
         SQLITE_IOCAP_POWERSAFE_OVERWRITE;
}

int ShimShmMap(sqlite3_file* file, int region, int size, int extend, void volatile** out) {
  return Real(file)->pMethods->xShmMap(Real(file), region, size, extend, out);
}
int ShimShmLock(sqlite3_file* file, int offset, int n, int flags) {
  return Real(file)->pMethods->xShmLock(Real(file), offset, n, flags);
}
void ShimShmBarrier(sqlite3_file* file) { Real(file)->pMethods->xShmBarrier(Real(file)); }
int ShimShmUnmap(sqlite3_file* file, int delete_flag) {
  return Real(file)->pMethods->xShmUnmap(Real(file), delete_flag);
}
// Memory-mapped reads see the real file, like xRead; SQLite never writes
// through the map (no SQLITE_MMAP_READWRITE in the system library).
int ShimFetch(sqlite3_file* file, sqlite3_int64 offset, int amount, void** out) {
  return Real(file)->pMethods->xFetch(Real(file), offset, amount, out);
}
int ShimUnfetch(sqlite3_file* file, sqlite3_int64 offset, void* page) {
  return Real(file)->pMethods->xUnfetch(Real(file), offset, page);
}

const sqlite3_io_methods kShimMethods = {
    3,  // iVersion: xShm* and xFetch/xUnfetch
    ShimClose,
    ShimRead,
    ShimWrite,
    ShimTruncate,
    ShimSync,
    ShimFileSize,
    ShimLock,
    ShimUnlock,
    ShimCheckReservedLock,
    ShimFileControl,
    ShimSectorSize,
    ShimDeviceCharacteristics,
    ShimShmMap,
    ShimShmLock,
    ShimShmBarrier,
    ShimShmUnmap,
    ShimFetch,
    ShimUnfetch,
};

// The current bytes of an open real file (for a file that existed before
// this VFS saw it: it counts as durable as it is).
std::string ReadAll(sqlite3_file* real) {
  sqlite3_int64 size = 0;
  if (real->pMethods->xFileSize(real, &size) != SQLITE_OK || size <= 0) return {};
  std::string bytes(static_cast<size_t>(size), '\0');
  if (real->pMethods->xRead(real, bytes.data(), static_cast<int>(size), 0) != SQLITE_OK) {
    std::fprintf(stderr, "powerloss vfs: cannot read a file it starts to track\n");
  }
  return bytes;
}

int VfsOpen(sqlite3_vfs* /*vfs*/, const char* name, sqlite3_file* file, int flags, int* out_flags) {
  State& state = TheState();
  ShimFile* shim = Shim(file);
  shim->base.pMethods = nullptr;
  shim->path = nullptr;
  shim->real = reinterpret_cast<sqlite3_file*>(reinterpret_cast<char*>(file) + sizeof(ShimFile));
  const bool tracked = name != nullptr && (flags & SQLITE_OPEN_DELETEONCLOSE) == 0;
  std::unique_lock<std::mutex> lock(state.mu, std::defer_lock);
  bool existed = false;
  if (tracked) {
    lock.lock();
    int exists = 0;
    existed = state.real->xAccess(state.real, name, SQLITE_ACCESS_EXISTS, &exists) == SQLITE_OK &&
              exists != 0;
  }
  const int rc = state.real->xOpen(state.real, name, shim->real, flags, out_flags);
  // SQLite calls xClose only when pMethods is set; the real VFS sets its own
  // only when it opened the file.
  if (shim->real->pMethods == nullptr) return rc;
  shim->base.pMethods = &kShimMethods;
  if (rc != SQLITE_OK || !tracked) return rc;
  shim->path = name;
  auto [it, inserted] = state.files.try_emplace(name);
  if (inserted && existed) {
    it->second.durable_exists = true;
    it->second.durable = ReadAll(shim->real);
  }
  if ((flags & SQLITE_OPEN_MAIN_DB) != 0) it->second.main_db = true;
  return rc;
}

int VfsDelete(sqlite3_vfs* /*vfs*/, const char* name, int sync_dir) {
  State& state = TheState();
  std::lock_guard<std::mutex> lock(state.mu);
  if (!state.Tick()) return SQLITE_IOERR_DELETE;
  const int rc = state.real->xDelete(state.real, name, sync_dir);
  if (rc == SQLITE_OK) {
    auto it = state.files.find(name);
    if (it != state.files.end()) {
      const bool main_db = it->second.main_db;
      it->second = TrackedFile();
      it->second.main_db = main_db;
    }
  }
  return rc;
}

sqlite3_vfs* Real(sqlite3_vfs* /*vfs*/) { return TheState().real; }

int VfsAccess(sqlite3_vfs* vfs, const char* name, int flags, int* out) {
  return Real(vfs)->xAccess(Real(vfs), name, flags, out);
}
int VfsFullPathname(sqlite3_vfs* vfs, const char* name, int size, char* out) {
  return Real(vfs)->xFullPathname(Real(vfs), name, size, out);
}
void* VfsDlOpen(sqlite3_vfs* vfs, const char* name) { return Real(vfs)->xDlOpen(Real(vfs), name); }
void VfsDlError(sqlite3_vfs* vfs, int size, char* out) {
  Real(vfs)->xDlError(Real(vfs), size, out);
}
void (*VfsDlSym(sqlite3_vfs* vfs, void* handle, const char* symbol))(void) {
  return Real(vfs)->xDlSym(Real(vfs), handle, symbol);
}
void VfsDlClose(sqlite3_vfs* vfs, void* handle) { Real(vfs)->xDlClose(Real(vfs), handle); }
int VfsRandomness(sqlite3_vfs* vfs, int size, char* out) {
  return Real(vfs)->xRandomness(Real(vfs), size, out);
}
int VfsSleep(sqlite3_vfs* vfs, int microseconds) {
  return Real(vfs)->xSleep(Real(vfs), microseconds);
}
int VfsCurrentTime(sqlite3_vfs* vfs, double* out) {
  return Real(vfs)->xCurrentTime(Real(vfs), out);
}
int VfsGetLastError(sqlite3_vfs* vfs, int size, char* out) {
  return Real(vfs)->xGetLastError(Real(vfs), size, out);
}
int VfsCurrentTimeInt64(sqlite3_vfs* vfs, sqlite3_int64* out) {
  return Real(vfs)->xCurrentTimeInt64(Real(vfs), out);
}
int VfsSetSystemCall(sqlite3_vfs* vfs, const char* name, sqlite3_syscall_ptr call) {
  return Real(vfs)->xSetSystemCall(Real(vfs), name, call);
}
sqlite3_syscall_ptr VfsGetSystemCall(sqlite3_vfs* vfs, const char* name) {
  return Real(vfs)->xGetSystemCall(Real(vfs), name);
}
const char* VfsNextSystemCall(sqlite3_vfs* vfs, const char* name) {
  return Real(vfs)->xNextSystemCall(Real(vfs), name);
}

void WriteFile(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!out) std::fprintf(stderr, "powerloss vfs: cannot restore %s\n", path.c_str());
}

}  // namespace

PowerLossVfs& PowerLossVfs::Install() {
  static PowerLossVfs* installed = [] {
    State& state = TheState();
    state.real = sqlite3_vfs_find(nullptr);
    if (state.real == nullptr || state.real->iVersion < 3) {
      std::fprintf(stderr, "powerloss vfs: no default VFS of version 3\n");
      std::abort();
    }
    static sqlite3_vfs vfs = {
        3,
        static_cast<int>(sizeof(ShimFile)) + state.real->szOsFile,
        state.real->mxPathname,
        nullptr,
        kName,
        nullptr,
        VfsOpen,
        VfsDelete,
        VfsAccess,
        VfsFullPathname,
        VfsDlOpen,
        VfsDlError,
        VfsDlSym,
        VfsDlClose,
        VfsRandomness,
        VfsSleep,
        VfsCurrentTime,
        VfsGetLastError,
        VfsCurrentTimeInt64,
        VfsSetSystemCall,
        VfsGetSystemCall,
        VfsNextSystemCall,
    };
    if (sqlite3_vfs_register(&vfs, /*makeDflt=*/1) != SQLITE_OK) {
      std::fprintf(stderr, "powerloss vfs: sqlite3_vfs_register failed\n");
      std::abort();
    }
    return new PowerLossVfs();
  }();
  return *installed;
}

int64_t PowerLossVfs::ops() const {
  State& state = TheState();
  std::lock_guard<std::mutex> lock(state.mu);
  return state.ops;
}

void PowerLossVfs::ArmCut(int64_t n) {
  State& state = TheState();
  std::lock_guard<std::mutex> lock(state.mu);
  state.cut_at = state.ops + (n < 1 ? 1 : n);
}

bool PowerLossVfs::cut() const {
  State& state = TheState();
  std::lock_guard<std::mutex> lock(state.mu);
  return state.cut;
}

void PowerLossVfs::set_drop_syncs(bool drop) {
  State& state = TheState();
  std::lock_guard<std::mutex> lock(state.mu);
  state.drop_syncs = drop;
}

PowerLossVfs::RestoreStats PowerLossVfs::RestoreDurableImages(uint64_t seed) {
  State& state = TheState();
  std::lock_guard<std::mutex> lock(state.mu);
  std::mt19937_64 rng(seed);
  RestoreStats stats;
  std::set<std::string> shm_files;
  for (auto& [path, file] : state.files) {
    if (file.main_db) shm_files.insert(path + "-shm");
    stats.pending_writes += static_cast<int64_t>(file.pending.size());
    if (!file.durable_exists) {
      // Created (or re-created after a delete) and never synced.
      std::remove(path.c_str());
      ++stats.files_lost;
      continue;
    }
    std::string image = file.durable;
    // Per file, the disk cache wrote back none of the pending writes, all of
    // them, or each one with probability 1/2.
    const uint64_t keep = rng() % 4;
    for (size_t i = 0; i < file.pending.size(); ++i) {
      PendingChange change = file.pending[i];
      if (keep == 0 || (keep >= 2 && rng() % 2 == 0)) continue;  // never reached the platter
      const int64_t end = change.offset + static_cast<int64_t>(change.bytes.size());
      // Sector boundaries strictly inside the write.
      const int64_t first_boundary = (change.offset / kSectorBytes + 1) * kSectorBytes;
      const int64_t boundaries =
          end > first_boundary ? (end - 1 - first_boundary) / kSectorBytes + 1 : 0;
      if (i + 1 == file.pending.size() && !change.truncate && boundaries > 0 && rng() % 2 == 0) {
        // Torn: the sectors before a boundary landed, the rest kept the old
        // bytes.
        const int64_t cut_at =
            first_boundary +
            kSectorBytes * static_cast<int64_t>(rng() % static_cast<uint64_t>(boundaries));
        change.bytes.resize(static_cast<size_t>(cut_at - change.offset));
        ++stats.torn_writes;
      }
      Apply(change, &image);
      ++stats.pending_applied;
    }
    WriteFile(path, image);
    ++stats.files_restored;
  }
  for (const std::string& shm : shm_files) std::remove(shm.c_str());
  state.files.clear();
  state.cut_at = 0;
  state.cut = false;
  state.drop_syncs = false;
  return stats;
}

void PowerLossVfs::Reset() {
  State& state = TheState();
  std::lock_guard<std::mutex> lock(state.mu);
  state.files.clear();
  state.cut_at = 0;
  state.cut = false;
  state.drop_syncs = false;
}

}  // namespace handclasp::db::testing
