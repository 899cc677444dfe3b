#include "server/failpoints.h"

#include <unistd.h>

#include <atomic>
#include <cstdlib>

namespace handclasp::server {
namespace {

std::atomic<int64_t> exit_every{0};
std::atomic<int64_t> committed{0};

}  // namespace

void SetExitAfterAddPointsEvery(int64_t n) { exit_every = n; }

void AfterAddPointsCommitted() {
  const int64_t every = exit_every.load(std::memory_order_relaxed);
  if (every <= 0) return;
  if (++committed % every != 0) return;
  // As abrupt as a crash: no destructors, no log flush, no answer. One
  // write(2) so that the test's server log shows why the process ended.
  static constexpr char kWhy[] =
      "TEST-ONLY failpoint HANDCLASP_FAILPOINT_EXIT_AFTER_ADD_POINTS: exiting after a commit, "
      "before the answer\n";
  [[maybe_unused]] const ssize_t written = write(STDERR_FILENO, kWhy, sizeof kWhy - 1);
  std::_Exit(kFailpointExitCode);
}

}  // namespace handclasp::server
