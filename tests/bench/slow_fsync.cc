// slow_fsync: a test-only preload library for the write benchmarks. Every
// fsync and fdatasync of the process takes HANDCLASP_SLOW_FSYNC_US longer
// (default 2000 us), as on a disk whose cache flush costs milliseconds:
// this development machine's fdatasync takes 0.12 ms, so its write path is
// CPU-bound and a benchmark cannot show what group commit does where the
// flush dominates. Never linked into anything; used as
//
//   export LD_PRELOAD=build/tests/e2e/libslow_fsync.so HANDCLASP_SLOW_FSYNC_US=2000
//   build/tests/e2e/write_scaling_bench
//
// (the children, handclaspd, inherit it; a PostgreSQL test cluster started
// with the same environment, `deploy/pg-cluster.sh start DIR`, too).
#include <dlfcn.h>
#include <unistd.h>

#include <cstdlib>

namespace {

using SyncFunction = int (*)(int);

useconds_t DelayUs() {
  const char* text = std::getenv("HANDCLASP_SLOW_FSYNC_US");
  return text == nullptr ? 2000 : static_cast<useconds_t>(std::strtoul(text, nullptr, 10));
}

SyncFunction Next(const char* name) {
  // dlsym's void* to a function pointer: POSIX guarantees the conversion.
  return reinterpret_cast<SyncFunction>(dlsym(RTLD_NEXT, name));  // NOLINT
}

}  // namespace

extern "C" int fsync(int fd) {
  static const SyncFunction real = Next("fsync");
  usleep(DelayUs());
  return real(fd);
}

extern "C" int fdatasync(int fd) {
  static const SyncFunction real = Next("fdatasync");
  usleep(DelayUs());
  return real(fd);
}
