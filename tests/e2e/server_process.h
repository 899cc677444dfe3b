// Runs the real handclaspd binary as a child process for end-to-end tests:
// loopback only, a port chosen by the server (--listen 127.0.0.1:0, read back
// from its "listening on HOST:PORT" line), stdout/stderr in files of the test
// folder. The destructor kills (SIGKILL) and reaps a child still running.
#pragma once

#include <sys/types.h>

#include <chrono>
#include <memory>
#include <string>
#include <vector>

namespace grpc {
class ChannelCredentials;
}

namespace handclasp::testing {

class ServerProcess {
 public:
  // `dir`: folder for the logs; `db_path`: the database file.
  ServerProcess(std::string dir, std::string db_path);
  ~ServerProcess();
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;

  // Extra handclaspd flags for the next Start (e.g. --tls-cert F --tokens F).
  void set_extra_args(std::vector<std::string> args) { extra_args_ = std::move(args); }
  // The --log-level of the next Start (default "info"); "" passes none, so
  // that a --config file's log-level counts.
  void set_log_level(std::string level) { log_level_ = std::move(level); }
  // Extra environment variables ("NAME=VALUE") of the next Start's child, on
  // top of the test's own environment (e.g. a test-only failpoint).
  void set_extra_env(std::vector<std::string> env) { extra_env_ = std::move(env); }
  // Credentials WaitServing uses (default: plaintext).
  void set_credentials(std::shared_ptr<grpc::ChannelCredentials> credentials) {
    credentials_ = std::move(credentials);
  }
  std::string stdout_text() const;
  // Runs the next Start's child without any capability (bounding,
  // inheritable and ambient sets cleared before exec), so that file modes
  // stop it even when it runs as root or as root of a user namespace: no
  // CAP_DAC_OVERRIDE. Needs CAP_SETPCAP, which root and the root of a user
  // namespace have; the child exits 126 otherwise.
  void set_without_capabilities(bool on) { without_capabilities_ = on; }

  // Starts the server (listen = "127.0.0.1:0" by default) and waits up to
  // `timeout` for its "listening on" line. False with `error` on failure.
  bool Start(std::string* error, const std::string& listen = "127.0.0.1:0",
             std::chrono::milliseconds timeout = std::chrono::seconds(20));
  // Starts again on the port of the previous Start (clients reconnect to the
  // same target), retrying while the port is still held, for up to `timeout`.
  bool Restart(std::string* error, std::chrono::milliseconds timeout = std::chrono::seconds(20));
  // Waits up to `timeout` for the standard health service to say SERVING.
  bool WaitServing(std::chrono::milliseconds timeout = std::chrono::seconds(10));
  // SIGTERM, then waits; the exit status (WEXITSTATUS), or -1 on a timeout
  // or a death by signal (then the child is SIGKILLed).
  int Terminate(std::chrono::milliseconds timeout = std::chrono::seconds(15));
  // SIGKILL and reap.
  void Kill9();
  // Waits for the child to exit by itself; its exit status or -1.
  int WaitExit(std::chrono::milliseconds timeout);

  bool running() const { return pid_ > 0; }
  // The child's process id, -1 when none is running (e.g. for /proc/<pid>/status).
  pid_t pid() const { return pid_; }
  // Whether the child is still running, checked now: a child that died (a
  // crash, for instance) is reaped and running() turns false.
  bool Alive();
  int port() const { return port_; }
  std::string target() const { return "127.0.0.1:" + std::to_string(port_); }
  std::string stderr_text() const;

 private:
  std::string dir_;
  std::string db_path_;
  pid_t pid_ = -1;
  int port_ = 0;
  int last_port_ = 0;  // of the last successful Start, for Restart
  bool without_capabilities_ = false;
  std::string out_path_;
  std::string err_path_;
  std::vector<std::string> extra_args_;
  std::string log_level_ = "info";
  std::vector<std::string> extra_env_;
  std::shared_ptr<grpc::ChannelCredentials> credentials_;
};

// The store engine the end-to-end tests run on: HANDCLASP_TEST_ENGINE=postgres
// (CTest sets it for the "pg." copies of the workflow, crash and hostile
// suites) turns every database file a test names into a PostgreSQL database
// of the throw-away test cluster (HANDCLASP_TEST_PG_URI, deploy/pg-cluster.sh):
// one database per path, created at its first use, so that a restart on the
// same "file" finds the same data, and dropped when the test program ends.
bool TestEngineIsPostgres();
// What ServerProcess passes as --db for `db_path`: the path itself, or with
// TestEngineIsPostgres() that path's PostgreSQL URI.
std::string TestDatabaseFor(const std::string& db_path);
// The URI of a PostgreSQL database of the test cluster for `key`, whatever
// the engine setting (created at the first call for that key); "" without a
// cluster (HANDCLASP_TEST_PG_URI unset). For programs that run both engines.
std::string PostgresDatabaseFor(const std::string& key);

// A fresh, empty folder under the system temp dir (removed by the caller).
std::string MakeTempDir();
void RemoveDir(const std::string& dir);

}  // namespace handclasp::testing
