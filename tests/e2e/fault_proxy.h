// A loopback TCP proxy that injects network faults between handclaspd and
// its PostgreSQL server (tests only): it forwards both directions and, on
// command,
//   set_delay_ms(N)   holds every chunk N ms before forwarding it (a slow link)
//   DropAll()         cuts every open connection (a lost network path; new
//                     connections are taken again at once)
//   set_stalled(true) stops forwarding in both directions but keeps the
//                     sockets open, new ones included: the peer waits for an
//                     answer that never comes (a connection that stops
//                     answering, e.g. mid-COMMIT); the kernel still ACKs, so
//                     TCP keepalives do not notice
//   refuse(true)      closes new connections at once (the database is gone)
//   CutAt(needle, Cut::kBeforeIt)
//                     the next chunk from the client that contains `needle`
//                     (e.g. the name of a prepared statement) is not
//                     forwarded and its connection is cut: the request never
//                     reached the database
//   CutAt(needle, Cut::kAnswerLost)
//                     that chunk is forwarded, and the connection is cut when
//                     the database's answer arrives, which is dropped: the
//                     request ran (a statement that commits itself did
//                     commit) and its sender cannot know
//                     Both fire once. A needle split across two reads is not
//                     seen; the messages the tests look for are short and sent
//                     in one write.
// Listens on 127.0.0.1 (a port the kernel picks); its threads stop in the
// destructor.
#pragma once

#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstring>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "tests/e2e/proxy_link.h"

namespace handclasp::testing {

class FaultProxy {
 public:
  explicit FaultProxy(int server_port) : server_port_(server_port) {
    listen_fd_ = ListenOnLoopback(64, &port_);
    if (listen_fd_ < 0) return;
    accept_thread_ = std::thread([this] { AcceptLoop(); });
  }
  ~FaultProxy() {
    stop_ = true;
    DropAll();
    if (accept_thread_.joinable()) accept_thread_.join();
    std::vector<std::thread> pumps;
    {
      std::lock_guard<std::mutex> lock(mu_);
      pumps.swap(pumps_);
    }
    for (auto& t : pumps) t.join();
    if (listen_fd_ >= 0) close(listen_fd_);
  }
  FaultProxy(const FaultProxy&) = delete;
  FaultProxy& operator=(const FaultProxy&) = delete;

  bool ok() const { return port_ > 0; }
  int port() const { return port_; }

  void set_delay_ms(int delay_ms) { delay_ms_ = delay_ms; }
  void set_stalled(bool stalled) { stalled_ = stalled; }
  void refuse(bool refuse) { refuse_ = refuse; }
  void DropAll() {
    std::lock_guard<std::mutex> lock(mu_);
    for (const auto& weak : links_) {
      if (auto link = weak.lock()) link->Cut();
    }
  }
  int64_t connections() const { return accepted_.load(); }

  enum class Cut { kBeforeIt, kAnswerLost };
  void CutAt(const std::string& needle, Cut how) {
    std::lock_guard<std::mutex> lock(mu_);
    cut_needle_ = needle;
    cut_how_ = how;
  }
  // True once the armed CutAt has fired.
  bool cut_fired() const { return cut_fired_.load(); }

 private:
  void AcceptLoop() {
    while (!stop_) {
      pollfd p{listen_fd_, POLLIN, 0};
      if (poll(&p, 1, 50) <= 0) continue;
      const int client_fd = accept(listen_fd_, nullptr, nullptr);
      if (client_fd < 0) continue;
      if (refuse_) {
        close(client_fd);
        continue;
      }
      auto link = std::make_shared<ProxyLink>();
      link->client_fd = client_fd;
      link->server_fd = ConnectToLoopback(server_port_);
      if (link->server_fd < 0) continue;  // the link closes the client's socket
      ++accepted_;
      std::lock_guard<std::mutex> lock(mu_);
      links_.push_back(link);
      pumps_.emplace_back([this, link] { Pump(link, link->client_fd, link->server_fd); });
      pumps_.emplace_back([this, link] { Pump(link, link->server_fd, link->client_fd); });
    }
  }

  // One direction. While stalled nothing is read, so the sender's data waits
  // in the socket buffers and no answer ever arrives.
  void Pump(const std::shared_ptr<ProxyLink>& link, int from, int to) {
    char buffer[16384];
    while (!stop_ && !link->cut) {
      if (stalled_) {
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
        continue;
      }
      pollfd p{from, POLLIN, 0};
      const int ready = poll(&p, 1, 50);
      if (ready == 0) continue;
      if (ready < 0) break;
      if (stalled_) continue;
      const ssize_t n = recv(from, buffer, sizeof(buffer), 0);
      if (n <= 0) break;
      if (const int delay = delay_ms_.load(); delay > 0) {
        std::this_thread::sleep_for(std::chrono::milliseconds(delay));
      }
      if (from == link->server_fd && link->lose_answer) break;  // the answer is dropped
      if (from == link->client_fd && ArmedCutMatches(buffer, static_cast<size_t>(n), link)) break;
      if (!WriteAll(to, buffer, static_cast<size_t>(n))) break;
    }
    link->Cut();
  }

  // True when the chunk must not be forwarded (Cut::kBeforeIt); for
  // Cut::kAnswerLost it marks the link so that its answer is dropped.
  bool ArmedCutMatches(const char* data, size_t size, const std::shared_ptr<ProxyLink>& link) {
    std::lock_guard<std::mutex> lock(mu_);
    if (cut_needle_.empty() ||
        memmem(data, size, cut_needle_.data(), cut_needle_.size()) == nullptr) {
      return false;
    }
    cut_needle_.clear();
    cut_fired_ = true;
    if (cut_how_ == Cut::kBeforeIt) return true;
    link->lose_answer = true;
    return false;
  }

  const int server_port_;
  int listen_fd_ = -1;
  int port_ = 0;
  std::atomic<bool> stop_{false};
  std::atomic<int> delay_ms_{0};
  std::atomic<bool> stalled_{false};
  std::atomic<bool> refuse_{false};
  std::atomic<int64_t> accepted_{0};
  std::thread accept_thread_;
  std::mutex mu_;
  std::vector<std::weak_ptr<ProxyLink>> links_;  // guarded by mu_
  std::vector<std::thread> pumps_;               // guarded by mu_
  std::string cut_needle_;                       // guarded by mu_; empty: none armed
  Cut cut_how_ = Cut::kBeforeIt;                 // guarded by mu_
  std::atomic<bool> cut_fired_{false};
};

}  // namespace handclasp::testing
