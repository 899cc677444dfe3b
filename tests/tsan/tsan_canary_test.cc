// A deliberate data race for deploy/tsan.sh: two threads increment a plain
// int without synchronization. TSan must report it (exit 66 with
// TSAN_OPTIONS=exitcode=66) or the TSan build is not doing its job.
//
//   tsan_canary_test           the race in this process
//   tsan_canary_test --child   the race in a child process (this program
//                              again) whose exit status the parent ignores,
//                              as an end-to-end test may ignore the status of
//                              the handclaspd it kills: only the report file
//                              (TSAN_OPTIONS=log_path=...) shows it.
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <thread>

namespace {

int counter = 0;  // the race: no mutex, not atomic

// noinline: the loop stays a load and a store per increment at -O1.
__attribute__((noinline)) void Increment() {
  for (int i = 0; i < 1000; ++i) {
    counter = counter + 1;
  }
}

int Race() {
  std::thread a(Increment);
  std::thread b(Increment);
  a.join();
  b.join();
  std::printf("tsan_canary_test: counter = %d (2000 without the race)\n", counter);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc > 1 && std::strcmp(argv[1], "--child") == 0) {
    const pid_t pid = fork();
    if (pid < 0) return 1;
    if (pid == 0) {
      execl("/proc/self/exe", argv[0], static_cast<char*>(nullptr));
      _exit(127);
    }
    int status = 0;
    waitpid(pid, &status, 0);
    std::printf("tsan_canary_test: child exited with %d; ignored\n",
                WIFEXITED(status) ? WEXITSTATUS(status) : -1);
    return 0;
  }
  return Race();
}
