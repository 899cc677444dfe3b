// A `handclasp` CLI child for the end-to-end tests: stdout and stderr go to
// files of a test folder (no terminal), so tests read them after, or while, it
// runs. The including target defines HANDCLASP_CLI_PATH.
#pragma once

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#ifndef HANDCLASP_CLI_PATH
#error "HANDCLASP_CLI_PATH must name the handclasp binary"
#endif

namespace handclasp::testing {

inline std::string ReadAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

struct RunResult {
  int exit_code = -1;  // -1 after a timeout or a signal
  std::string out;
  std::string err;
};

class CliProcess {
 public:
  CliProcess(const std::string& dir, const std::vector<std::string>& args) {
    static int counter = 0;
    const std::string stem = dir + "/cli" + std::to_string(++counter);
    out_path_ = stem + ".out";
    err_path_ = stem + ".err";
    pid_ = fork();
    if (pid_ == 0) {
      const int out = open(out_path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      const int err = open(err_path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      if (out < 0 || err < 0) _exit(127);
      dup2(out, STDOUT_FILENO);
      dup2(err, STDERR_FILENO);
      sigset_t none;
      sigemptyset(&none);
      sigprocmask(SIG_SETMASK, &none, nullptr);
      std::vector<char*> argv;
      argv.push_back(const_cast<char*>(HANDCLASP_CLI_PATH));
      for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
      argv.push_back(nullptr);
      execv(HANDCLASP_CLI_PATH, argv.data());
      _exit(127);
    }
  }
  ~CliProcess() { Kill9(); }
  CliProcess(const CliProcess&) = delete;
  CliProcess& operator=(const CliProcess&) = delete;

  // Waits for the exit (SIGKILL after `timeout`) and returns what it printed.
  RunResult Wait(std::chrono::milliseconds timeout = std::chrono::seconds(90)) {
    RunResult result;
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    int status = 0;
    while (pid_ > 0) {
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
        pid_ = -1;
        break;
      }
      if (std::chrono::steady_clock::now() > deadline) {
        Kill9();
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    result.out = ReadAll(out_path_);
    result.err = ReadAll(err_path_);
    return result;
  }

  // Waits until stderr contains `text`.
  bool WaitStderr(const std::string& text, std::chrono::milliseconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < deadline) {
      if (ReadAll(err_path_).find(text) != std::string::npos) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return false;
  }

  void Signal(int sig) const {
    if (pid_ > 0) kill(pid_, sig);
  }

  // SIGKILL and reap; true when it was still running.
  bool Kill9() {
    if (pid_ <= 0) return false;
    kill(pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
    pid_ = -1;
    return true;
  }

 private:
  pid_t pid_ = -1;
  std::string out_path_;
  std::string err_path_;
};

}  // namespace handclasp::testing
