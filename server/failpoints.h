// TEST ONLY: crash failpoints the e2e tests switch on through handclaspd's
// environment (main.cc reads HANDCLASP_FAILPOINT_EXIT_AFTER_ADD_POINTS, and
// only in builds with -DHANDCLASP_TEST_FAILPOINTS=ON, the default of the test
// builds). They make the rare crash that a SIGKILL at a random moment almost
// never hits happen on purpose: the write committed, its answer not sent.
#pragma once

#include <cstdint>

namespace handclasp::server {

// The exit status of a process that a failpoint ended, so that a test can
// tell it from a real crash.
inline constexpr int kFailpointExitCode = 86;

// 0 (the default): off. N > 0: the process ends with std::_Exit right after
// every Nth AddPoints whose points were committed (counted from start),
// before its answer is sent: the client sees the connection drop and
// retries with the same request_id, which must then be answered as a replay.
void SetExitAfterAddPointsEvery(int64_t n);

// Called by AddPoints after the store committed its points and before the
// answer; does nothing unless the failpoint is on.
void AfterAddPointsCommitted();

}  // namespace handclasp::server
