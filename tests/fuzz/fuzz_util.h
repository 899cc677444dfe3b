// Helpers shared by the fuzz targets.
#pragma once

#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

// A failed invariant is a finding: print what was expected and abort, which
// libFuzzer reports as a crash (saving the input) and which fails the replay
// test of the normal build.
#define FUZZ_CHECK(condition, ...)                                                            \
  do {                                                                                        \
    if (!(condition)) {                                                                       \
      std::fprintf(stderr, "%s:%d: FUZZ_CHECK(%s) failed: ", __FILE__, __LINE__, #condition); \
      std::fprintf(stderr, __VA_ARGS__);                                                      \
      std::fprintf(stderr, "\n");                                                             \
      std::abort();                                                                           \
    }                                                                                         \
  } while (0)

namespace handclasp::fuzz {

// A path for this process's scratch file `name`: in /dev/shm when there is one
// (files there cost no disk I/O, and SQLite's fsync is nearly free), else in
// the temp folder ($HANDCLASP_FUZZ_DIR overrides both). The pid keeps
// parallel runs (ctest -j, two fuzzers at once) apart.
inline std::string ScratchPath(const std::string& name) {
  namespace fs = std::filesystem;
  fs::path dir;
  if (const char* env = std::getenv("HANDCLASP_FUZZ_DIR"); env != nullptr && *env != '\0') {
    dir = env;
  } else if (std::error_code ec;
             fs::is_directory("/dev/shm", ec) && access("/dev/shm", W_OK) == 0) {
    dir = "/dev/shm";
  } else {
    dir = fs::temp_directory_path();
  }
  return (dir / ("handclasp-fuzz-" + std::to_string(getpid()) + "-" + name)).string();
}

}  // namespace handclasp::fuzz
