#include "client/cli/spool.h"

#include <dirent.h>
#include <fcntl.h>
#include <google/protobuf/util/json_util.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>
#include <utility>

#include "client/cli/commands.h"
#include "client/cli/service_util.h"
#include "client/cli/spool_entry.h"

namespace handclasp::cli {

namespace {

std::string Errno(const std::string& what) { return what + ": " + std::strerror(errno); }

bool FsyncDir(const std::string& dir) {
  const int fd = open(dir.c_str(), O_RDONLY | O_DIRECTORY);
  if (fd < 0) return false;
  const bool ok = fsync(fd) == 0;
  close(fd);
  return ok;
}

bool MakeDirs(const std::string& dir, std::string* error) {
  std::string path;
  size_t start = 0;
  while (start <= dir.size()) {
    size_t slash = dir.find('/', start);
    if (slash == std::string::npos) slash = dir.size();
    path = dir.substr(0, slash);
    start = slash + 1;
    if (path.empty()) continue;
    if (mkdir(path.c_str(), 0755) != 0 && errno != EEXIST) {
      *error = Errno("cannot create " + path);
      return false;
    }
  }
  struct stat st {};
  if (stat(dir.c_str(), &st) != 0 || !S_ISDIR(st.st_mode)) {
    *error = dir + " is not a folder";
    return false;
  }
  return true;
}

// Writes `content` to dir/name durably: temp file, fsync, rename, fsync dir.
bool WriteDurably(const std::string& dir, const std::string& name, const std::string& content,
                  std::string* error) {
  const std::string tmp = dir + "/.tmp-" + name;
  const int fd = open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) {
    *error = Errno("cannot create " + tmp);
    return false;
  }
  size_t written = 0;
  while (written < content.size()) {
    const ssize_t n = write(fd, content.data() + written, content.size() - written);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      *error = Errno("cannot write " + tmp);
      close(fd);
      unlink(tmp.c_str());
      return false;
    }
    written += static_cast<size_t>(n);
  }
  if (fsync(fd) != 0) {
    *error = Errno("cannot fsync " + tmp);
    close(fd);
    unlink(tmp.c_str());
    return false;
  }
  close(fd);
  const std::string path = dir + "/" + name;
  if (rename(tmp.c_str(), path.c_str()) != 0) {
    *error = Errno("cannot rename " + tmp + " to " + path);
    unlink(tmp.c_str());
    return false;
  }
  if (!FsyncDir(dir)) {
    *error = Errno("cannot fsync " + dir);
    return false;
  }
  return true;
}

std::string SafeId(const std::string& id) {
  std::string out;
  for (char c : id) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '-' || c == '_' || c == '.';
    out += ok ? c : '_';
  }
  return out.substr(0, 128);
}

bool Transient(StatusCode code) {
  switch (code) {
    case StatusCode::kUnavailable:
    case StatusCode::kDeadlineExceeded:
    case StatusCode::kCancelled:
    case StatusCode::kResourceExhausted:
    case StatusCode::kAborted:
    case StatusCode::kInternal:
    case StatusCode::kUnknown:
    case StatusCode::kUnauthenticated:
    case StatusCode::kPermissionDenied:
      return true;  // not the entry's fault: keep it, try again later
    default:
      return false;  // INVALID_ARGUMENT, NOT_FOUND, FAILED_PRECONDITION, ...
  }
}

// Moves dir/name to dir/rejected/name with dir/rejected/name.error.
bool Reject(const std::string& dir, const std::string& name, const std::string& why,
            std::string* error) {
  const std::string rejected = dir + "/rejected";
  if (!MakeDirs(rejected, error)) return false;
  if (!WriteDurably(rejected, name + ".error", why + "\n", error)) return false;
  const std::string from = dir + "/" + name;
  const std::string to = rejected + "/" + name;
  if (rename(from.c_str(), to.c_str()) != 0) {
    *error = Errno("cannot move " + from + " to " + to);
    return false;
  }
  FsyncDir(rejected);
  FsyncDir(dir);
  return true;
}

class DirLock {
 public:
  DirLock(const std::string& dir, std::chrono::milliseconds wait) {
    fd_ = open((dir + "/.lock").c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (fd_ < 0) return;
    const auto deadline = std::chrono::steady_clock::now() + wait;
    while (true) {
      if (flock(fd_, LOCK_EX | LOCK_NB) == 0) {
        locked_ = true;
        return;
      }
      if (std::chrono::steady_clock::now() >= deadline) return;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  }
  ~DirLock() {
    if (fd_ >= 0) close(fd_);  // releases the lock
  }
  DirLock(const DirLock&) = delete;
  DirLock& operator=(const DirLock&) = delete;
  bool opened() const { return fd_ >= 0; }
  bool locked() const { return locked_; }

 private:
  int fd_ = -1;
  bool locked_ = false;
};

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

std::atomic<bool> auto_flush_done{false};

}  // namespace

std::vector<std::string> SpoolEntryNames(const std::string& dir) {
  std::vector<std::string> names;
  DIR* d = opendir(dir.c_str());
  if (d == nullptr) return names;
  while (const dirent* e = readdir(d)) {
    const std::string name = e->d_name;
    if (name.empty() || name[0] == '.') continue;
    if (name.size() < 6 || name.compare(name.size() - 5, 5, ".json") != 0) continue;
    names.push_back(name);
  }
  closedir(d);
  std::sort(names.begin(), names.end());
  return names;
}

bool ReadSpoolEntry(const std::string& path, SpoolEntry* entry, std::string* error) {
  const std::string text = ReadFile(path);
  nlohmann::json j = nlohmann::json::parse(text, nullptr, false);
  if (j.is_discarded() || !j.is_object() || !j.contains("request")) {
    *error = path + ": not a spool entry (unreadable JSON)";
    return false;
  }
  entry->file = path;
  entry->created = j.value("created", "");
  entry->created_unix_ms = j.value("created_unix_ms", static_cast<int64_t>(0));
  google::protobuf::util::JsonParseOptions options;
  options.ignore_unknown_fields = true;
  const auto status =
      google::protobuf::util::JsonStringToMessage(j["request"].dump(), &entry->request, options);
  if (!status.ok()) {
    *error = path + ": bad request in the spool entry: " + std::string(status.message());
    return false;
  }
  return true;
}

bool ShouldSpool(const GlobalOptions& global, const Status& status) {
  return !global.spool.empty() && (status.code() == StatusCode::kUnavailable ||
                                   status.code() == StatusCode::kDeadlineExceeded);
}

bool SpoolAppend(const std::string& dir, const client::v1::AddPointsRequest& request,
                 std::string* path, std::string* error) {
  if (!MakeDirs(dir, error)) return false;
  RemoveStaleTemps(dir);
  static int sequence = 0;
  const auto now = std::chrono::system_clock::now();
  const long long ns =
      std::chrono::duration_cast<std::chrono::nanoseconds>(now.time_since_epoch()).count();
  const long long ms = ns / 1000000;
  char stem[64];
  std::snprintf(stem, sizeof(stem), "%020lld-%04d-", ns, ++sequence % 10000);
  const std::string name = stem + SafeId(request.request_id()) + ".json";

  std::string request_json;
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  if (!google::protobuf::util::MessageToJsonString(request, &request_json, options).ok()) {
    *error = "cannot encode the request";
    return false;
  }
  const std::time_t seconds = static_cast<std::time_t>(ms / 1000);
  std::tm utc{};
  gmtime_r(&seconds, &utc);
  char created[32];
  std::strftime(created, sizeof(created), "%Y-%m-%dT%H:%M:%SZ", &utc);
  nlohmann::json j = {{"format", "handclasp-spool-1"},
                      {"session", request.parent()},
                      {"request_id", request.request_id()},
                      {"points", request.points_size()},
                      {"created", created},
                      {"created_unix_ms", ms},
                      {"request", nlohmann::json::parse(request_json)}};
  if (!WriteDurably(dir, name, j.dump(1) + "\n", error)) return false;
  *path = dir + "/" + name;
  return true;
}

size_t RemoveStaleTemps(const std::string& dir) {
  DIR* d = opendir(dir.c_str());
  if (d == nullptr) return 0;
  const std::time_t now = std::time(nullptr);
  size_t removed = 0;
  while (const dirent* e = readdir(d)) {
    const std::string name = e->d_name;
    if (name.rfind(".tmp-", 0) != 0) continue;
    const std::string path = dir + "/" + name;
    struct stat st {};
    if (lstat(path.c_str(), &st) != 0 || !S_ISREG(st.st_mode)) continue;
    if (now - st.st_mtime < kStaleTempAge.count()) continue;  // maybe being written
    if (unlink(path.c_str()) == 0) ++removed;
  }
  closedir(d);
  if (removed > 0) FsyncDir(dir);
  return removed;
}

SpoolFlushReport FlushSpool(const std::string& dir, client::Client& client,
                            std::chrono::milliseconds lock_wait,
                            std::chrono::steady_clock::time_point deadline) {
  SpoolFlushReport report;
  struct stat st {};
  if (stat(dir.c_str(), &st) != 0) return report;  // nothing spooled yet
  DirLock lock(dir, lock_wait);
  if (!lock.opened()) {
    report.local_error = Errno("cannot open the lock file in " + dir);
    return report;
  }
  if (!lock.locked()) {
    report.busy = true;
    report.remaining = SpoolEntryNames(dir).size();
    return report;
  }
  report.removed_temps = RemoveStaleTemps(dir);
  const std::vector<std::string> names = SpoolEntryNames(dir);
  size_t i = 0;
  for (; i < names.size(); ++i) {
    if (std::chrono::steady_clock::now() >= deadline) break;
    const std::string& name = names[i];
    const std::string path = dir + "/" + name;
    SpoolEntry entry;
    std::string error;
    if (!ReadSpoolEntry(path, &entry, &error)) {
      if (access(path.c_str(), F_OK) != 0) continue;  // gone meanwhile
      std::string move_error;
      if (!Reject(dir, name, error, &move_error)) {
        report.local_error = move_error;
        break;
      }
      report.rejected.push_back(name + ": " + error);
      continue;
    }
    auto added = client.AddPoints(entry.request);
    if (added.ok()) {
      if (unlink(path.c_str()) != 0 && errno != ENOENT) {
        report.local_error = Errno("cannot remove " + path);
        break;
      }
      FsyncDir(dir);
      ++report.sent;
      if (added->replayed()) ++report.replayed;
      report.points += static_cast<size_t>(entry.request.points_size());
      continue;
    }
    if (Transient(added.status().code())) {
      report.stop_status = added.status();
      break;
    }
    const std::string why = entry.request.parent() + " request id " + entry.request.request_id() +
                            ": " + added.status().message() + " (gRPC code " +
                            std::to_string(static_cast<int>(added.status().code())) + ")";
    std::string move_error;
    if (!Reject(dir, name, why, &move_error)) {
      report.local_error = move_error;
      break;
    }
    report.rejected.push_back(name + ": " + why);
  }
  report.remaining = SpoolEntryNames(dir).size();
  return report;
}

void SkipAutoFlush() { auto_flush_done = true; }

void FlushSpoolBeforeCall(const GlobalOptions& global) {
  if (global.spool.empty() || auto_flush_done.exchange(true)) return;
  if (SpoolEntryNames(global.spool).empty()) return;
  client::ConnectionOptions options;
  options.target = global.server;
  const long long ms = std::llround(std::min(global.timeout_s, 3.0) * 1000.0);
  options.timeout = std::chrono::milliseconds(std::max<long long>(1, ms));
  options.actor = Actor();
  options.retry.max_attempts = 1;  // quietly: one try, the command runs anyway
  client::Client client(options);
  const SpoolFlushReport report =
      FlushSpool(global.spool, client, std::chrono::milliseconds(0),
                 std::chrono::steady_clock::now() + std::chrono::seconds(5));
  if (report.sent > 0) {
    std::cerr << "handclasp: sent " << report.sent << " spooled batch(es) (" << report.points
              << " points) from " << global.spool << "; " << report.remaining << " waiting"
              << std::endl;
  }
  for (const auto& r : report.rejected) {
    std::cerr << "handclasp: warning: spooled entry rejected by the server, moved to "
              << global.spool << "/rejected/: " << r << std::endl;
  }
}

// ---------------------------------------------------------------------------
// ProgressBar

ProgressBar::ProgressBar(size_t total, std::string unit, bool enabled)
    : total_(total), unit_(std::move(unit)), enabled_(enabled) {}

ProgressBar::~ProgressBar() { Finish(); }

bool ProgressBar::ShouldShow(size_t total) { return total > 1 && isatty(STDERR_FILENO) == 1; }

void ProgressBar::Update(size_t done) {
  if (!enabled_ || total_ == 0) return;
  constexpr size_t kWidth = 30;
  const size_t filled = std::min(kWidth, done * kWidth / total_);
  std::string bar(filled, '=');
  if (filled < kWidth) bar += '>';
  bar.resize(kWidth, ' ');
  std::cerr << "\r[" << bar << "] " << done << "/" << total_ << " " << unit_ << std::flush;
  drawn_ = true;
}

void ProgressBar::Finish() {
  if (!drawn_) return;
  std::cerr << "\r\033[K" << std::flush;
  drawn_ = false;
}

}  // namespace handclasp::cli
