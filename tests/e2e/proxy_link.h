// What the test proxies (lost_answer_proxy.h, fault_proxy.h) share: a
// listening socket on 127.0.0.1 with a port the kernel picks, one proxied
// connection (both sockets, cut at most once) and the loopback plumbing.
#pragma once

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <cstddef>
#include <cstdint>

namespace handclasp::testing {

// One proxied connection; the destructor closes both sockets.
struct ProxyLink {
  int client_fd = -1;
  int server_fd = -1;
  std::atomic<bool> cut{false};
  // Set by FaultProxy::CutAt(..., kAnswerLost): the server's next data ends
  // the link instead of being forwarded.
  std::atomic<bool> lose_answer{false};
  ProxyLink() = default;
  ProxyLink(const ProxyLink&) = delete;
  ProxyLink& operator=(const ProxyLink&) = delete;
  ~ProxyLink() {
    if (client_fd >= 0) close(client_fd);
    if (server_fd >= 0) close(server_fd);
  }
  // Ends both directions (the fds stay open until the link is destroyed).
  void Cut() {
    if (!cut.exchange(true)) {
      shutdown(client_fd, SHUT_RDWR);
      shutdown(server_fd, SHUT_RDWR);
    }
  }
};

inline bool WriteAll(int fd, const char* data, size_t size) {
  while (size > 0) {
    const ssize_t n = send(fd, data, size, MSG_NOSIGNAL);
    if (n <= 0) return false;
    data += n;
    size -= static_cast<size_t>(n);
  }
  return true;
}

// A listening socket on 127.0.0.1:0; -1 on failure. `*port` gets the port.
inline int ListenOnLoopback(int backlog, int* port) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = 0;
  if (fd < 0 || bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0 ||
      listen(fd, backlog) != 0) {
    if (fd >= 0) close(fd);
    return -1;
  }
  socklen_t len = sizeof(addr);
  getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len);
  *port = ntohs(addr.sin_port);
  return fd;
}

// A socket connected to 127.0.0.1:port; -1 on failure.
inline int ConnectToLoopback(int port) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = htons(static_cast<uint16_t>(port));
  if (fd < 0 || connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
    if (fd >= 0) close(fd);
    return -1;
  }
  return fd;
}

}  // namespace handclasp::testing
