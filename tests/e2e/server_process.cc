#include "tests/e2e/server_process.h"

#include <fcntl.h>
#include <grpcpp/grpcpp.h>
#include <linux/capability.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <sstream>
#include <thread>
#include <vector>

#include "grpc/health/v1/health.grpc.pb.h"

#ifndef HANDCLASPD_PATH
#error "HANDCLASPD_PATH must name the handclaspd binary"
#endif

namespace handclasp::testing {
namespace {

// Clears the capabilities a program exec'd next would get: as root (also of
// a user namespace) exec grants the bounding set plus the inheritable set,
// so both are emptied, and the ambient set. Async-signal-safe (between fork
// and exec): prctl and raw capget/capset only.
bool DropAllCapabilitiesForExec() {
  for (int cap = 0; cap <= 63; ++cap) {
    if (prctl(PR_CAPBSET_DROP, cap, 0, 0, 0) != 0 && errno != EINVAL) return false;
  }
  if (prctl(PR_CAP_AMBIENT, PR_CAP_AMBIENT_CLEAR_ALL, 0, 0, 0) != 0) return false;
  __user_cap_header_struct header{};
  header.version = _LINUX_CAPABILITY_VERSION_3;
  __user_cap_data_struct data[_LINUX_CAPABILITY_U32S_3] = {};
  if (syscall(SYS_capget, &header, data) != 0) return false;
  for (auto& d : data) d.inheritable = 0;
  return syscall(SYS_capset, &header, data) == 0;
}

std::string ReadFile(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace

std::string MakeTempDir() {
  std::string tmpl = (std::filesystem::temp_directory_path() / "handclasp-e2e-XXXXXX").string();
  std::vector<char> buf(tmpl.begin(), tmpl.end());
  buf.push_back('\0');
  if (mkdtemp(buf.data()) == nullptr) return {};
  return std::string(buf.data());
}

void RemoveDir(const std::string& dir) {
  std::error_code ec;
  if (!dir.empty()) std::filesystem::remove_all(dir, ec);
}

bool TestEngineIsPostgres() {
  const char* engine = std::getenv("HANDCLASP_TEST_ENGINE");
  return engine != nullptr && std::string(engine) == "postgres";
}

namespace {

// The PostgreSQL databases made for database paths, dropped at exit. psql
// (postgresql-client) does the admin work, so that every e2e program need
// not link libpqxx.
class PgDatabases {
 public:
  ~PgDatabases() {
    for (const auto& [path, name] : names_) {
      (void)path;
      Admin("DROP DATABASE IF EXISTS " + name + " WITH (FORCE)");
    }
  }
  std::string UriFor(const std::string& db_path) {
    std::lock_guard<std::mutex> lock(mutex_);
    const std::string admin = AdminUri();
    auto it = names_.find(db_path);
    if (it == names_.end()) {
      const std::string name =
          "hc_e_" + std::to_string(getpid()) + "_" + std::to_string(names_.size());
      if (!Admin("CREATE DATABASE " + name)) {
        std::fprintf(stderr, "server_process: cannot create the PostgreSQL database %s\n",
                     name.c_str());
      }
      it = names_.emplace(db_path, name).first;
    }
    const size_t slash = admin.rfind('/');
    return admin.substr(0, slash + 1) + it->second;
  }

 private:
  static std::string AdminUri() {
    const char* uri = std::getenv("HANDCLASP_TEST_PG_URI");
    return uri == nullptr ? std::string() : std::string(uri);
  }
  // Names and URIs are [a-z0-9_:/@.] only: safe in a shell word.
  static bool Admin(const std::string& sql) {
    const std::string command =
        "psql '" + AdminUri() + "' -qAt -v ON_ERROR_STOP=1 -c '" + sql + "' >/dev/null";
    return std::system(command.c_str()) == 0;
  }

  std::mutex mutex_;
  std::map<std::string, std::string> names_;
};

}  // namespace

std::string PostgresDatabaseFor(const std::string& key) {
  const char* admin = std::getenv("HANDCLASP_TEST_PG_URI");
  if (admin == nullptr || *admin == '\0') return {};
  static PgDatabases databases;
  return databases.UriFor(key);
}

std::string TestDatabaseFor(const std::string& db_path) {
  if (!TestEngineIsPostgres()) return db_path;
  return PostgresDatabaseFor(db_path);
}

ServerProcess::ServerProcess(std::string dir, std::string db_path)
    : dir_(std::move(dir)), db_path_(std::move(db_path)) {}

ServerProcess::~ServerProcess() {
  if (running()) Kill9();
}

bool ServerProcess::Start(std::string* error, const std::string& listen,
                          std::chrono::milliseconds timeout) {
  // Unique log names across all instances, created before the fork so that
  // the parent never reads an older server's "listening on" line.
  static std::atomic<int> counter{0};
  const std::string stem = dir_ + "/server" + std::to_string(++counter);
  out_path_ = stem + ".out";
  err_path_ = stem + ".err";
  for (const std::string& path : {out_path_, err_path_}) {
    const int fd = open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0) close(fd);
  }
  port_ = 0;
  // The argument vector is built before fork (no allocation in the child).
  std::vector<std::string> args = {HANDCLASPD_PATH, "--listen", listen, "--db",
                                   TestDatabaseFor(db_path_)};
  if (!log_level_.empty()) args.insert(args.end(), {"--log-level", log_level_});
  args.insert(args.end(), extra_args_.begin(), extra_args_.end());
  std::vector<char*> argv;
  argv.reserve(args.size() + 1);
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  std::vector<std::string> env_strings = extra_env_;
  for (char** e = environ; *e != nullptr; ++e) env_strings.emplace_back(*e);
  std::vector<char*> envp;
  envp.reserve(env_strings.size() + 1);
  for (std::string& e : env_strings) envp.push_back(e.data());
  envp.push_back(nullptr);
  const pid_t pid = fork();
  if (pid < 0) {
    *error = "fork failed";
    return false;
  }
  if (pid == 0) {
    const int out = open(out_path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int err = open(err_path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (out < 0 || err < 0) _exit(127);
    dup2(out, STDOUT_FILENO);
    dup2(err, STDERR_FILENO);
    if (without_capabilities_ && !DropAllCapabilitiesForExec()) _exit(126);
    // Die with the test process, even when it crashes.
    prctl(PR_SET_PDEATHSIG, SIGKILL);
    // Unblock everything the test runner may have blocked.
    sigset_t none;
    sigemptyset(&none);
    sigprocmask(SIG_SETMASK, &none, nullptr);
    execve(HANDCLASPD_PATH, argv.data(), envp.data());
    _exit(127);
  }
  pid_ = pid;
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  const std::string marker = "listening on ";
  while (std::chrono::steady_clock::now() < deadline) {
    const std::string out = ReadFile(out_path_);
    const size_t at = out.find(marker);
    const size_t eol = at == std::string::npos ? at : out.find('\n', at);
    if (eol != std::string::npos) {
      const std::string address = out.substr(at + marker.size(), eol - at - marker.size());
      port_ = std::atoi(address.substr(address.rfind(':') + 1).c_str());
      if (port_ > 0) last_port_ = port_;
      return port_ > 0;
    }
    int status = 0;
    if (waitpid(pid_, &status, WNOHANG) == pid_) {
      pid_ = -1;
      *error = "handclaspd exited before listening (status " +
               std::to_string(WIFEXITED(status) ? WEXITSTATUS(status) : -1) +
               "): " + ReadFile(err_path_);
      return false;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  *error = "handclaspd did not print 'listening on' in time: " + ReadFile(err_path_);
  Kill9();
  return false;
}

bool ServerProcess::Restart(std::string* error, std::chrono::milliseconds timeout) {
  if (last_port_ == 0) {
    *error = "Restart before a successful Start";
    return false;
  }
  const std::string listen = "127.0.0.1:" + std::to_string(last_port_);
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (true) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
        deadline - std::chrono::steady_clock::now());
    if (Start(error, listen, std::max(left, std::chrono::milliseconds(1000)))) return true;
    // Only a port still held by the killed server is worth another try.
    if (error->find("already in use") == std::string::npos ||
        std::chrono::steady_clock::now() >= deadline) {
      return false;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
}

bool ServerProcess::WaitServing(std::chrono::milliseconds timeout) {
  auto channel = grpc::CreateChannel(
      target(), credentials_ != nullptr ? credentials_ : grpc::InsecureChannelCredentials());
  auto stub = grpc::health::v1::Health::NewStub(channel);
  const auto deadline = std::chrono::system_clock::now() + timeout;
  while (std::chrono::system_clock::now() < deadline) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(1));
    grpc::health::v1::HealthCheckRequest request;
    grpc::health::v1::HealthCheckResponse response;
    if (stub->Check(&context, request, &response).ok() &&
        response.status() == grpc::health::v1::HealthCheckResponse::SERVING) {
      return true;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return false;
}

int ServerProcess::WaitExit(std::chrono::milliseconds timeout) {
  if (!running()) return -1;
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < deadline) {
    int status = 0;
    const pid_t r = waitpid(pid_, &status, WNOHANG);
    if (r == pid_) {
      pid_ = -1;
      return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return -1;
}

int ServerProcess::Terminate(std::chrono::milliseconds timeout) {
  if (!running()) return -1;
  kill(pid_, SIGTERM);
  const int code = WaitExit(timeout);
  if (running()) Kill9();
  return code;
}

bool ServerProcess::Alive() {
  if (!running()) return false;
  int status = 0;
  if (waitpid(pid_, &status, WNOHANG) == pid_) pid_ = -1;
  return running();
}

void ServerProcess::Kill9() {
  if (!running()) return;
  kill(pid_, SIGKILL);
  int status = 0;
  waitpid(pid_, &status, 0);
  pid_ = -1;
}

std::string ServerProcess::stderr_text() const { return ReadFile(err_path_); }
std::string ServerProcess::stdout_text() const { return ReadFile(out_path_); }

}  // namespace handclasp::testing
