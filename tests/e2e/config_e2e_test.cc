// End-to-end tests of handclaspd's config file, SIGHUP reload and systemd
// notify protocol: the real server on loopback with a real SQLite file,
// driven by the client library. The notify socket is the test's own
// AF_UNIX datagram socket, passed as $NOTIFY_SOCKET like systemd does.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "client/lib/client.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "tests/e2e/server_process.h"

namespace handclasp {
namespace {

using client::Client;
using client::ConnectionOptions;
using testing::ServerProcess;

void WriteFile(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::trunc);
  out << text;
}

// The tokens file line's hash, from `handclaspd hash-token` (token on stdin).
std::string HashToken(const std::string& token) {
  const std::string command =
      "printf '%s\\n' '" + token + "' | " + std::string(HANDCLASPD_PATH) + " hash-token";
  std::string out;
  if (FILE* pipe = popen(command.c_str(), "r")) {
    char buf[256];
    while (fgets(buf, sizeof(buf), pipe) != nullptr) out += buf;
    pclose(pipe);
  }
  while (!out.empty() && out.back() == '\n') out.pop_back();
  EXPECT_EQ(out.size(), 64u) << out;
  return out;
}

constexpr const char* kOldToken = "old-admin-token-41c7";
constexpr const char* kNewToken = "new-admin-token-9e02";

class ConfigE2eTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = testing::MakeTempDir();
    ASSERT_FALSE(dir_.empty());
    config_path_ = dir_ + "/handclaspd.toml";
    tokens_path_ = dir_ + "/tokens";
    server_ = std::make_unique<ServerProcess>(dir_, dir_ + "/var/handclasp.db");
    // No --log-level on the command line: the file's counts.
    server_->set_log_level("");
  }

  void TearDown() override {
    if (server_->running()) {
      EXPECT_EQ(server_->Terminate(), 0) << server_->stderr_text();
    }
    server_.reset();
    if (!HasFailure()) testing::RemoveDir(dir_);
  }

  // A config with the log level, and tokens = the tokens file.
  void WriteConfig(const std::string& log_level, const std::string& extra = "") {
    WriteFile(config_path_, "# test config\nlog-level = \"" + log_level + "\"\n\ntokens = \"" +
                                tokens_path_ + "\"\n" + extra);
  }
  void WriteTokens(const std::string& token, const std::string& name) {
    WriteFile(tokens_path_, HashToken(token) + " admin name=" + name + "\n");
  }

  void Start() {
    server_->set_extra_args({"--config", config_path_});
    std::string error;
    ASSERT_TRUE(server_->Start(&error)) << error;
    ASSERT_TRUE(server_->WaitServing()) << server_->stderr_text();
  }

  StatusCode GetCellWith(const std::string& token) {
    ConnectionOptions options;
    options.target = server_->target();
    options.timeout = std::chrono::seconds(5);
    options.retry.max_attempts = 1;
    options.token = token;
    return Client(options).GetCell("cells/c1").status().code();
  }

  // Waits until the server's log has `count` lines containing `text`.
  bool WaitForLog(const std::string& text, int count = 1) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    while (std::chrono::steady_clock::now() < deadline) {
      const std::string log = server_->stderr_text();
      int found = 0;
      for (size_t at = log.find(text); at != std::string::npos; at = log.find(text, at + 1)) {
        ++found;
      }
      if (found >= count) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return false;
  }

  int CountInLog(const std::string& text) {
    const std::string log = server_->stderr_text();
    int found = 0;
    for (size_t at = log.find(text); at != std::string::npos; at = log.find(text, at + 1)) ++found;
    return found;
  }

  std::string dir_, config_path_, tokens_path_;
  std::unique_ptr<ServerProcess> server_;
};

TEST_F(ConfigE2eTest, ConfigFileSetsTheFlags) {
  WriteTokens(kOldToken, "ops");
  WriteConfig("info");
  Start();
  // tokens = ... came from the file: calls need the token.
  EXPECT_EQ(GetCellWith(""), StatusCode::kUnauthenticated);
  EXPECT_EQ(GetCellWith(kOldToken), StatusCode::kNotFound);
  EXPECT_NE(server_->stderr_text().find("config " + config_path_ + ": 2 setting(s)"),
            std::string::npos)
      << server_->stderr_text();
}

TEST_F(ConfigE2eTest, BadConfigStopsTheStartNamingFileLineAndKey) {
  WriteTokens(kOldToken, "ops");
  const struct {
    std::string extra;
    std::string message;
  } cases[] = {
      {"max-thread = 64\n", config_path_ + ":5: unknown key 'max-thread'"},
      {"max-threads = 1\n", config_path_ + ":5: key 'max-threads': bad value '1'"},
      {"listen = 127.0.0.1:0\n", config_path_ + ":5: key 'listen': a value is a quoted string"},
  };
  for (const auto& c : cases) {
    WriteConfig("info", c.extra);
    server_->set_extra_args({"--config", config_path_});
    std::string error;
    EXPECT_FALSE(server_->Start(&error));
    EXPECT_NE(error.find("status 2"), std::string::npos) << error;
    EXPECT_NE(error.find(c.message), std::string::npos) << error;
  }
}

TEST_F(ConfigE2eTest, SighupSwapsTokensAndLogLevelAndKeepsThemOnABadFile) {
  WriteTokens(kOldToken, "old-ops");
  WriteConfig("info");
  Start();
  ASSERT_EQ(GetCellWith(kOldToken), StatusCode::kNotFound);
  ASSERT_EQ(GetCellWith(kNewToken), StatusCode::kUnauthenticated);
  // At info, every call is logged (a refused one with cell=-: its request
  // was not decoded).
  ASSERT_TRUE(WaitForLog("GetCell cell=", 2)) << server_->stderr_text();

  WriteTokens(kNewToken, "new-ops");
  WriteConfig("warn");
  ASSERT_EQ(kill(server_->pid(), SIGHUP), 0);
  ASSERT_TRUE(WaitForLog("SIGHUP: tokens")) << server_->stderr_text();
  EXPECT_EQ(GetCellWith(kNewToken), StatusCode::kNotFound);
  EXPECT_EQ(GetCellWith(kOldToken), StatusCode::kUnauthenticated);
  const std::string log = server_->stderr_text();
  EXPECT_NE(log.find("SIGHUP: log-level info -> warn"), std::string::npos) << log;
  EXPECT_NE(log.find("added new-ops; removed old-ops"), std::string::npos) << log;
  // At warn the OK and UNAUTHENTICATED calls above are no longer logged.
  EXPECT_EQ(CountInLog("GetCell cell="), 2) << log;

  // A bad file: an error naming its line, and nothing changes.
  WriteTokens(kOldToken, "old-ops");
  WriteConfig("info", "max-thread = 64\n");
  ASSERT_EQ(kill(server_->pid(), SIGHUP), 0);
  ASSERT_TRUE(WaitForLog(config_path_ + ":5: unknown key 'max-thread'")) << server_->stderr_text();
  EXPECT_EQ(GetCellWith(kNewToken), StatusCode::kNotFound);
  EXPECT_EQ(GetCellWith(kOldToken), StatusCode::kUnauthenticated);
  EXPECT_NE(server_->stderr_text().find("nothing changed (log-level warn, tokens"),
            std::string::npos);
  EXPECT_EQ(CountInLog("GetCell cell="), 2) << server_->stderr_text();

  // A bad tokens file with a good config: the same.
  WriteFile(tokens_path_, "not-a-hash admin\n");
  WriteConfig("info");
  ASSERT_EQ(kill(server_->pid(), SIGHUP), 0);
  ASSERT_TRUE(WaitForLog("SIGHUP: bad tokens file")) << server_->stderr_text();
  EXPECT_EQ(GetCellWith(kNewToken), StatusCode::kNotFound);
  EXPECT_EQ(CountInLog("GetCell cell="), 2) << server_->stderr_text();
}

// The test's end of $NOTIFY_SOCKET.
class NotifySocket {
 public:
  explicit NotifySocket(const std::string& path) : path_(path) {
    fd_ = socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    sockaddr_un address{};
    address.sun_family = AF_UNIX;
    std::snprintf(address.sun_path, sizeof(address.sun_path), "%s", path.c_str());
    ok_ = fd_ >= 0 && path.size() < sizeof(address.sun_path) &&
          bind(fd_, reinterpret_cast<sockaddr*>(&address), sizeof(address)) == 0;
  }
  ~NotifySocket() {
    if (fd_ >= 0) close(fd_);
    unlink(path_.c_str());
  }
  bool ok() const { return ok_; }

  // The next datagram, or "" after `timeout`.
  std::string Next(std::chrono::milliseconds timeout) {
    pollfd p{fd_, POLLIN, 0};
    if (poll(&p, 1, static_cast<int>(timeout.count())) != 1) return {};
    char buf[4096];
    const ssize_t n = recv(fd_, buf, sizeof(buf), 0);
    return n > 0 ? std::string(buf, static_cast<size_t>(n)) : std::string();
  }
  // Reads datagrams until one starts with `prefix` (true) or `timeout`.
  bool WaitFor(const std::string& prefix, std::chrono::milliseconds timeout,
               std::vector<std::string>* seen) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < deadline) {
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
          deadline - std::chrono::steady_clock::now());
      const std::string message = Next(left);
      if (message.empty()) continue;
      seen->push_back(message);
      if (message.rfind(prefix, 0) == 0) return true;
    }
    return false;
  }

 private:
  std::string path_;
  int fd_ = -1;
  bool ok_ = false;
};

// A loopback port free now (bound and released).
int FreePort() {
  const int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t size = sizeof(address);
  int port = 0;
  if (bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)) == 0 &&
      getsockname(fd, reinterpret_cast<sockaddr*>(&address), &size) == 0) {
    port = ntohs(address.sin_port);
  }
  close(fd);
  return port;
}

bool HealthServing(const std::string& target) {
  auto stub = grpc::health::v1::Health::NewStub(
      grpc::CreateChannel(target, grpc::InsecureChannelCredentials()));
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(2));
  grpc::health::v1::HealthCheckRequest request;
  grpc::health::v1::HealthCheckResponse response;
  return stub->Check(&context, request, &response).ok() &&
         response.status() == grpc::health::v1::HealthCheckResponse::SERVING;
}

TEST_F(ConfigE2eTest, NotifiesReadyWhenServingPingsTheWatchdogAndSaysStopping) {
  NotifySocket notify(dir_ + "/notify");
  ASSERT_TRUE(notify.ok());
  // What systemd sets for Type=notify with WatchdogSec=0.4s. The child
  // inherits them; they are taken away again right after the start.
  setenv("NOTIFY_SOCKET", (dir_ + "/notify").c_str(), 1);
  setenv("WATCHDOG_USEC", "400000", 1);
  WriteTokens(kOldToken, "ops");
  WriteConfig("info");
  server_->set_extra_args({"--config", config_path_});
  // READY must come only once the server serves: a thread waits for it
  // from before the start and asks health at once. (Start() itself returns
  // only after "listening on", too late to see an early READY.) So the
  // address is fixed beforehand.
  const std::string target = "127.0.0.1:" + std::to_string(FreePort());
  bool ready = false, serving_at_ready = false;
  std::string ready_message;
  std::thread reader([&] {
    std::vector<std::string> seen;
    ready = notify.WaitFor("READY=1", std::chrono::seconds(20), &seen);
    if (ready) {
      serving_at_ready = HealthServing(target);
      ready_message = seen.back();
    }
  });
  std::string error;
  const bool started = server_->Start(&error, target);
  unsetenv("NOTIFY_SOCKET");
  unsetenv("WATCHDOG_USEC");
  reader.join();
  ASSERT_TRUE(started) << error;
  ASSERT_TRUE(ready) << server_->stderr_text();
  EXPECT_TRUE(serving_at_ready);
  EXPECT_NE(ready_message.find("STATUS=serving on " + target), std::string::npos) << ready_message;
  std::vector<std::string> seen;

  // Watchdog pings every 200 ms (half of WATCHDOG_USEC): over 1.2 s, about 6.
  int pings = 0;
  const auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(1200);
  while (std::chrono::steady_clock::now() < until) {
    const std::string message = notify.Next(std::chrono::milliseconds(100));
    if (message == "WATCHDOG=1") ++pings;
  }
  EXPECT_GE(pings, 4);
  EXPECT_LE(pings, 8);

  seen.clear();
  ASSERT_EQ(kill(server_->pid(), SIGHUP), 0);
  ASSERT_TRUE(notify.WaitFor("RELOADING=1", std::chrono::seconds(5), &seen));
  ASSERT_TRUE(notify.WaitFor("READY=1", std::chrono::seconds(5), &seen));

  seen.clear();
  kill(server_->pid(), SIGTERM);
  EXPECT_TRUE(notify.WaitFor("STOPPING=1", std::chrono::seconds(5), &seen));
  EXPECT_EQ(server_->WaitExit(std::chrono::seconds(15)), 0) << server_->stderr_text();
}

}  // namespace
}  // namespace handclasp
