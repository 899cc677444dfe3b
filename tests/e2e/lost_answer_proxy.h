// A loopback TCP proxy between a gRPC client and handclaspd that can lose
// answers: it forwards both directions byte for byte and reads the server's
// HTTP/2 frames; the first HEADERS frame of a new stream is the start of a
// call's answer (the sync server sends its initial metadata with the
// response, after the handler returned, so the call has run and committed).
// For the answers it is told to lose it forwards nothing of that frame and
// cuts the connection instead: the server did the work, the client sees
// UNAVAILABLE -- the "answer lost after the commit" case a retry must
// survive. Test-only; listens on 127.0.0.1 (port chosen by the kernel) and
// stops its threads in the destructor.
#pragma once

#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "tests/e2e/proxy_link.h"

namespace handclasp::testing {

class LostAnswerProxy {
 public:
  explicit LostAnswerProxy(int server_port) : server_port_(server_port) {
    listen_fd_ = ListenOnLoopback(16, &port_);
    if (listen_fd_ < 0) return;
    accept_thread_ = std::thread([this] { AcceptLoop(); });
  }
  ~LostAnswerProxy() {
    stop_ = true;
    if (accept_thread_.joinable()) accept_thread_.join();
    std::vector<std::thread> pumps;
    {
      std::lock_guard<std::mutex> lock(mu_);
      pumps.swap(pumps_);
    }
    for (auto& t : pumps) t.join();
    if (listen_fd_ >= 0) close(listen_fd_);
  }
  LostAnswerProxy(const LostAnswerProxy&) = delete;
  LostAnswerProxy& operator=(const LostAnswerProxy&) = delete;

  bool ok() const { return port_ > 0; }
  std::string target() const { return "127.0.0.1:" + std::to_string(port_); }

  // Loses `count` answers starting with the `first`-th one from now (1 = the
  // next answer); count < 0: every answer from then on.
  void LoseAnswers(int first, int count) {
    const int64_t base = answers_.load();
    lose_from_ = base + first;
    lose_to_ = count < 0 ? INT64_MAX : base + first + count;
  }
  void LoseNextAnswer() { LoseAnswers(1, 1); }
  int64_t answers_lost() const { return lost_.load(); }

 private:
  // Reads what is there within 50 ms; 0 on nothing yet, -1 on the end.
  ssize_t ReadSome(int fd, char* buffer, size_t size) const {
    pollfd p{fd, POLLIN, 0};
    const int ready = poll(&p, 1, 50);
    if (ready == 0) return 0;
    if (ready < 0) return -1;
    const ssize_t n = recv(fd, buffer, size, 0);
    return n <= 0 ? -1 : n;
  }

  void AcceptLoop() {
    while (!stop_) {
      pollfd p{listen_fd_, POLLIN, 0};
      if (poll(&p, 1, 50) <= 0) continue;
      const int client_fd = accept(listen_fd_, nullptr, nullptr);
      if (client_fd < 0) continue;
      auto link = std::make_shared<ProxyLink>();
      link->client_fd = client_fd;
      link->server_fd = ConnectToLoopback(server_port_);
      if (link->server_fd < 0) continue;  // the link closes the client's socket
      std::lock_guard<std::mutex> lock(mu_);
      pumps_.emplace_back([this, link] { ClientToServer(link); });
      pumps_.emplace_back([this, link] { ServerToClient(link); });
    }
  }

  void ClientToServer(const std::shared_ptr<ProxyLink>& link) {
    char buffer[16384];
    while (!stop_ && !link->cut) {
      const ssize_t n = ReadSome(link->client_fd, buffer, sizeof(buffer));
      if (n < 0 || (n > 0 && !WriteAll(link->server_fd, buffer, static_cast<size_t>(n)))) break;
    }
    link->Cut();
  }

  // Forwards whole HTTP/2 frames (9-byte header: 24-bit length, type,
  // flags, 31-bit stream id), so that a lost answer loses all of its frame.
  void ServerToClient(const std::shared_ptr<ProxyLink>& link) {
    std::string pending;
    std::set<uint32_t> answered;
    char buffer[16384];
    while (!stop_ && !link->cut) {
      const ssize_t n = ReadSome(link->server_fd, buffer, sizeof(buffer));
      if (n < 0) break;
      pending.append(buffer, static_cast<size_t>(n));
      size_t used = 0;
      bool cut = false;
      while (pending.size() - used >= 9) {
        const auto* h = reinterpret_cast<const unsigned char*>(pending.data() + used);
        const size_t length = (size_t{h[0]} << 16) | (size_t{h[1]} << 8) | h[2];
        if (pending.size() - used < 9 + length) break;
        const uint32_t stream =
            ((uint32_t{h[5]} & 0x7f) << 24) | (uint32_t{h[6]} << 16) | (uint32_t{h[7]} << 8) | h[8];
        if (h[3] == 0x1 /* HEADERS */ && stream != 0 && answered.insert(stream).second) {
          const int64_t answer = ++answers_;
          if (answer >= lose_from_.load() && answer < lose_to_.load()) {
            ++lost_;
            cut = true;
            break;
          }
        }
        used += 9 + length;
      }
      if (used > 0 && !WriteAll(link->client_fd, pending.data(), used)) break;
      pending.erase(0, used);
      if (cut) break;
    }
    link->Cut();
  }

  const int server_port_;
  int listen_fd_ = -1;
  int port_ = 0;
  std::atomic<bool> stop_{false};
  std::atomic<int64_t> answers_{0};
  std::atomic<int64_t> lost_{0};
  std::atomic<int64_t> lose_from_{INT64_MAX};
  std::atomic<int64_t> lose_to_{INT64_MAX};
  std::thread accept_thread_;
  std::mutex mu_;
  std::vector<std::thread> pumps_;  // guarded by mu_
};

}  // namespace handclasp::testing
