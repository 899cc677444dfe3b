// Helpers of the plant e2e tests (metrics, logs, backups): a plain-socket
// HTTP GET for the Prometheus endpoint, a parser of its text format, handclasp
// points, and running a handclaspd subcommand to completion.
#pragma once

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <Eigen/Core>
#include <chrono>
#include <cstdlib>
#include <fstream>
#include <map>
#include <optional>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "client/lib/client.h"
#include "core/rotation.h"

namespace handclasp::testing {

// GET http://127.0.0.1:port/path over a plain TCP socket (HTTP/1.0, the
// server closes); the body, or "" on any failure.
inline std::string HttpGet(int port, const std::string& path) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return "";
  timeval tv{5, 0};
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
    close(fd);
    return "";
  }
  const std::string request = "GET " + path + " HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n";
  if (send(fd, request.data(), request.size(), 0) != static_cast<ssize_t>(request.size())) {
    close(fd);
    return "";
  }
  std::string response;
  char buf[4096];
  ssize_t n = 0;
  while ((n = recv(fd, buf, sizeof(buf), 0)) > 0) response.append(buf, static_cast<size_t>(n));
  close(fd);
  const size_t body = response.find("\r\n\r\n");
  if (response.rfind("HTTP/1.", 0) != 0 || body == std::string::npos) return "";
  if (response.find(" 200 ") == std::string::npos) return "";
  return response.substr(body + 4);
}

// One sample of the Prometheus text format: name{labels} value.
struct Sample {
  std::string name;
  std::map<std::string, std::string> labels;
  double value = 0.0;
};

// Parses every sample line (comments skipped). Label values are unescaped.
inline std::vector<Sample> ParseSamples(const std::string& text) {
  std::vector<Sample> samples;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    Sample s;
    size_t i = 0;
    while (i < line.size() && line[i] != '{' && line[i] != ' ') ++i;
    s.name = line.substr(0, i);
    if (i < line.size() && line[i] == '{') {
      ++i;
      while (i < line.size() && line[i] != '}') {
        const size_t eq = line.find('=', i);
        const std::string key = line.substr(i, eq - i);
        size_t j = eq + 2;  // after ="
        std::string value;
        while (j < line.size() && line[j] != '"') {
          if (line[j] == '\\' && j + 1 < line.size()) {
            ++j;
            value += line[j] == 'n' ? '\n' : line[j];
          } else {
            value += line[j];
          }
          ++j;
        }
        s.labels[key] = value;
        i = j + 1;
        if (i < line.size() && line[i] == ',') ++i;
      }
      ++i;  // '}'
    }
    s.value = std::strtod(line.c_str() + i, nullptr);
    samples.push_back(std::move(s));
  }
  return samples;
}

// The value of the one sample named `name` whose labels include `labels`;
// nullopt when there is none (or more than one).
inline std::optional<double> Value(const std::vector<Sample>& samples, const std::string& name,
                                   const std::map<std::string, std::string>& labels = {}) {
  std::optional<double> found;
  for (const Sample& s : samples) {
    if (s.name != name) continue;
    bool match = true;
    for (const auto& [k, v] : labels) {
      const auto it = s.labels.find(k);
      if (it == s.labels.end() || it->second != v) match = false;
    }
    if (!match) continue;
    if (found) return std::nullopt;
    found = s.value;
  }
  return found;
}

// Ground truth b1_T_b2 for floor:wall: Rz(30) Ry(90) Rz(-50), t in mm.
inline Eigen::Matrix3d PlantTrueRotation() {
  return Rz(DegToRad(30.0)) * Ry(DegToRad(90.0)) * Rz(DegToRad(-50.0));
}

// An AddPoints request of n noisy handclasp points (layout shifted by salt).
inline client::v1::AddPointsRequest PlantPoints(const std::string& session, int n, int salt,
                                                const std::string& request_id = {}) {
  std::mt19937 rng(777 + salt);
  std::uniform_real_distribution<double> pos(-800.0, 800.0);
  std::normal_distribution<double> noise(0.0, 0.05);
  const Eigen::Vector3d t_mm(1500.0, -200.0, 800.0);
  client::v1::AddPointsRequest request;
  request.set_parent(session);
  request.set_request_id(request_id);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d b2_p(pos(rng), pos(rng), pos(rng) + 1000.0);
    const Eigen::Vector3d b1_p =
        PlantTrueRotation() * b2_p + t_mm + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    client::v1::Point* p = request.add_points();
    p->mutable_b1_p_mm()->set_x(b1_p.x());
    p->mutable_b1_p_mm()->set_y(b1_p.y());
    p->mutable_b1_p_mm()->set_z(b1_p.z());
    p->mutable_b2_p_mm()->set_x(b2_p.x());
    p->mutable_b2_p_mm()->set_y(b2_p.y());
    p->mutable_b2_p_mm()->set_z(b2_p.z());
  }
  return request;
}

struct CommandResult {
  int exit_code = -1;
  std::string out;
  std::string err;
};

inline std::string SlurpFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Runs `binary args...` to completion (at most `timeout`; then SIGKILL and
// exit_code -1), stdout and stderr through files of `dir`.
inline CommandResult RunCommand(const std::string& dir, const std::string& binary,
                                const std::vector<std::string>& args,
                                std::chrono::seconds timeout = std::chrono::seconds(60)) {
  static int counter = 0;
  const std::string stem = dir + "/cmd" + std::to_string(++counter);
  const std::string out_path = stem + ".out", err_path = stem + ".err";
  std::vector<std::string> all = {binary};
  all.insert(all.end(), args.begin(), args.end());
  std::vector<char*> argv;
  argv.reserve(all.size() + 1);
  for (std::string& a : all) argv.push_back(a.data());
  argv.push_back(nullptr);
  const pid_t pid = fork();
  if (pid == 0) {
    const int out = open(out_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int err = open(err_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (out < 0 || err < 0) _exit(127);
    dup2(out, STDOUT_FILENO);
    dup2(err, STDERR_FILENO);
    execv(binary.c_str(), argv.data());
    _exit(127);
  }
  CommandResult result;
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  int status = 0;
  while (true) {
    const pid_t done = waitpid(pid, &status, WNOHANG);
    if (done == pid) {
      result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
      break;
    }
    if (std::chrono::steady_clock::now() > deadline) {
      kill(pid, SIGKILL);
      waitpid(pid, &status, 0);
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  result.out = SlurpFile(out_path);
  result.err = SlurpFile(err_path);
  return result;
}

}  // namespace handclasp::testing
