#include "client/cli/spool.h"

#include <google/protobuf/util/json_util.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <iostream>
#include <nlohmann/json.hpp>
#include <utility>

#include "client/cli/commands.h"
#include "client/cli/service_util.h"
#include "client/cli/spool_entry.h"
#include "core/error_reason.h"

namespace handclasp::cli {

namespace {

std::string ParentOf(const std::string& path) {
  const size_t slash = path.find_last_of('/');
  if (slash == std::string::npos) return ".";
  if (slash == 0) return "/";
  return path.substr(0, slash);
}

// Creates `dir` and its missing parents. The parent of each folder created
// is fsync'd: otherwise a power cut could take the new folder, and every
// entry durably written into it, away.
Status MakeDirs(SpoolFs& fs, const std::string& dir) {
  size_t start = 0;
  while (start <= dir.size()) {
    size_t slash = dir.find('/', start);
    if (slash == std::string::npos) slash = dir.size();
    const std::string path = dir.substr(0, slash);
    start = slash + 1;
    if (path.empty()) continue;
    bool created = false;
    if (Status made = fs.MakeDir(path, &created); !made.ok()) return made;
    if (created) {
      if (Status synced = fs.FsyncDir(ParentOf(path)); !synced.ok()) return synced;
    }
  }
  return OkStatus();
}

// Writes `content` to dir/name durably: temp file, fsync, rename, fsync of
// the folder. A cut before the rename leaves only the temp file (removed
// later by RemoveStaleTemps); after the fsync of the folder the entry is
// there with all its content.
Status WriteDurably(SpoolFs& fs, const std::string& dir, const std::string& name,
                    const std::string& content) {
  const std::string tmp = dir + "/.tmp-" + name;
  const std::string path = dir + "/" + name;
  Status status = fs.WriteFile(tmp, content);
  if (status.ok()) status = fs.FsyncFile(tmp);
  if (status.ok()) status = fs.Rename(tmp, path);
  if (!status.ok()) {
    (void)fs.Unlink(tmp);  // best effort; a leftover is removed as stale later
    return status;
  }
  return fs.FsyncDir(dir);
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

// The fallback when an error names no reason this client knows.
SpoolDecision DecideByCode(StatusCode code) {
  switch (code) {
    case StatusCode::kInvalidArgument:
    case StatusCode::kOutOfRange:
    case StatusCode::kNotFound:
    case StatusCode::kAlreadyExists:
    case StatusCode::kFailedPrecondition:
      return SpoolDecision::kReject;  // the request or its session: the same call always fails
    case StatusCode::kUnavailable:
    case StatusCode::kDeadlineExceeded:
    case StatusCode::kCancelled:
    case StatusCode::kAborted:
    case StatusCode::kUnauthenticated:
    case StatusCode::kUnimplemented:
    case StatusCode::kDataLoss:
    case StatusCode::kOk:                  // not an error (a broken precondition): keep everything
      return SpoolDecision::kKeepAndStop;  // the link or the server: every entry alike
    case StatusCode::kResourceExhausted:   // session full (for good) or disk full (for now)
    case StatusCode::kPermissionDenied:
    case StatusCode::kInternal:
    case StatusCode::kUnknown:
      return SpoolDecision::kKeepAndGoOn;
  }
  return SpoolDecision::kKeepAndGoOn;  // a code of a newer peer: never lose, never jam
}

// Moves dir/name to dir/rejected/name, with dir/rejected/name.error saying
// why. The entry is copied durably first and removed after, never renamed
// across folders: a cut in between leaves it in both folders (the next flush
// rejects it again, replacing the copy), never in neither.
Status Reject(SpoolFs& fs, const std::string& dir, const std::string& name,
              const std::string& content, const std::string& why) {
  const std::string rejected = dir + "/rejected";
  Status status = MakeDirs(fs, rejected);
  if (status.ok()) status = WriteDurably(fs, rejected, name + ".error", why + "\n");
  if (status.ok()) status = WriteDurably(fs, rejected, name, content);
  if (status.ok()) status = fs.Unlink(dir + "/" + name);
  if (status.ok()) status = fs.FsyncDir(dir);
  return status;
}

// "NOT_FOUND, reason NOT_FOUND" or "UNAVAILABLE" for an error without one.
std::string CodeAndReason(const Status& status) {
  std::string out = StatusCodeName(status.code());
  if (!status.reason().empty()) out += ", reason " + status.reason();
  return out;
}

std::atomic<bool> auto_flush_done{false};

}  // namespace

const char* SpoolDecisionName(SpoolDecision decision) {
  switch (decision) {
    case SpoolDecision::kReject:
      return "reject";
    case SpoolDecision::kKeepAndStop:
      return "keep-and-stop";
    case SpoolDecision::kKeepAndGoOn:
      return "keep-and-go-on";
  }
  return "?";
}

SpoolDecision DecideSpooledEntry(const Status& status) {
  struct Rule {
    const char* reason;
    SpoolDecision decision;
  };
  // Why each: client/README.md, "The spool".
  static constexpr Rule kRules[] = {
      {reason::kInvalidField, SpoolDecision::kReject},
      {reason::kRequestIdReused, SpoolDecision::kReject},
      {reason::kNotFound, SpoolDecision::kReject},
      {reason::kAlreadyExists, SpoolDecision::kReject},
      {reason::kSessionFull, SpoolDecision::kReject},
      {reason::kSessionClosed, SpoolDecision::kReject},
      {reason::kFailedPrecondition, SpoolDecision::kReject},
      {reason::kPermissionDenied, SpoolDecision::kKeepAndGoOn},
      {reason::kInternal, SpoolDecision::kKeepAndGoOn},
      {reason::kDiskFull, SpoolDecision::kKeepAndStop},
      {reason::kStoreUnavailable, SpoolDecision::kKeepAndStop},
      {reason::kServerOverloaded, SpoolDecision::kKeepAndStop},
      {reason::kTokenLimit, SpoolDecision::kKeepAndStop},
      {reason::kUnauthenticated, SpoolDecision::kKeepAndStop},
      {reason::kCancelled, SpoolDecision::kKeepAndStop},
      {reason::kDeadlineExceeded, SpoolDecision::kKeepAndStop},
      {reason::kAborted, SpoolDecision::kKeepAndStop},
      {reason::kUnimplemented, SpoolDecision::kKeepAndStop},
      {reason::kDataLoss, SpoolDecision::kKeepAndStop},
  };
  if (!status.reason().empty()) {
    for (const Rule& rule : kRules) {
      if (status.reason() == rule.reason) return rule.decision;
    }
  }
  return DecideByCode(status.code());
}

Status ListSpoolEntries(SpoolFs& fs, const std::string& dir, std::vector<std::string>* names) {
  names->clear();
  std::vector<SpoolFileInfo> files;
  if (Status listed = fs.List(dir, &files); !listed.ok()) return listed;
  for (const SpoolFileInfo& file : files) {
    const std::string& name = file.name;
    if (name.empty() || name[0] == '.' || file.is_dir) continue;
    if (name.size() < 6 || name.compare(name.size() - 5, 5, ".json") != 0) continue;
    names->push_back(name);
  }
  std::sort(names->begin(), names->end());
  return OkStatus();
}

std::vector<std::string> SpoolEntryNames(const std::string& dir) {
  std::vector<std::string> names;
  if (!ListSpoolEntries(PosixSpoolFs(), dir, &names).ok()) names.clear();
  return names;
}

namespace {

// INVALID_ARGUMENT when `text` (the content of `path`) is not a valid entry.
Status ParseSpoolEntry(const std::string& path, const std::string& text, SpoolEntry* entry) {
  nlohmann::json j = nlohmann::json::parse(text, nullptr, false);
  if (j.is_discarded() || !j.is_object() || !j.contains("request")) {
    return InvalidArgumentError(path + ": not a spool entry (unreadable JSON)");
  }
  entry->file = path;
  entry->created = j.value("created", "");
  entry->created_unix_ms = j.value("created_unix_ms", static_cast<int64_t>(0));
  google::protobuf::util::JsonParseOptions options;
  options.ignore_unknown_fields = true;
  const auto status =
      google::protobuf::util::JsonStringToMessage(j["request"].dump(), &entry->request, options);
  if (!status.ok()) {
    return InvalidArgumentError(
        path + ": bad request in the spool entry: " + std::string(status.message()));
  }
  return OkStatus();
}

}  // namespace

Status ReadSpoolEntry(SpoolFs& fs, const std::string& path, SpoolEntry* entry) {
  std::string text;
  if (Status read = fs.ReadFile(path, &text); !read.ok()) return read;
  return ParseSpoolEntry(path, text, entry);
}

bool ReadSpoolEntry(const std::string& path, SpoolEntry* entry, std::string* error) {
  const Status status = ReadSpoolEntry(PosixSpoolFs(), path, entry);
  if (!status.ok()) *error = status.message();
  return status.ok();
}

bool ShouldSpool(const GlobalOptions& global, const Status& status) {
  return !global.spool.empty() && (status.code() == StatusCode::kUnavailable ||
                                   status.code() == StatusCode::kDeadlineExceeded);
}

bool SpoolAppend(SpoolFs& fs, const std::string& dir, const client::v1::AddPointsRequest& request,
                 std::string* path, std::string* error) {
  if (Status made = MakeDirs(fs, dir); !made.ok()) {
    *error = made.message();
    return false;
  }
  RemoveStaleTemps(fs, dir);
  static std::atomic<int> sequence{0};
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
  if (Status written = WriteDurably(fs, dir, name, j.dump(1) + "\n"); !written.ok()) {
    *error = written.message();
    return false;
  }
  *path = dir + "/" + name;
  return true;
}

size_t RemoveStaleTemps(SpoolFs& fs, const std::string& dir) {
  std::vector<SpoolFileInfo> files;
  if (!fs.List(dir, &files).ok()) return 0;
  const auto now = std::chrono::system_clock::now();
  size_t removed = 0;
  for (const SpoolFileInfo& file : files) {
    if (file.name.rfind(".tmp-", 0) != 0 || !file.is_regular) continue;
    if (now - file.mtime < kStaleTempAge) continue;  // maybe being written
    if (fs.Unlink(dir + "/" + file.name).ok()) ++removed;
  }
  // Best effort: a removal a cut undoes is done again at the next flush.
  if (removed > 0) (void)fs.FsyncDir(dir);
  return removed;
}

SpoolFlushReport FlushSpool(SpoolFs& fs, const std::string& dir, client::Client& client,
                            std::chrono::milliseconds lock_wait,
                            std::chrono::steady_clock::time_point deadline) {
  SpoolFlushReport report;
  SpoolFileInfo info;
  if (Status there = fs.Stat(dir, &info); !there.ok()) {
    if (there.code() != StatusCode::kNotFound) report.local_error = there.message();
    return report;  // NOT_FOUND: nothing spooled yet
  }
  std::unique_ptr<SpoolLock> lock;
  if (Status locked = fs.Lock(dir, lock_wait, &lock); !locked.ok()) {
    report.local_error = locked.message();
    return report;
  }
  std::vector<std::string> names;
  if (!lock) {
    report.busy = true;
    (void)ListSpoolEntries(fs, dir, &names);
    report.remaining = names.size();
    return report;
  }
  report.removed_temps = RemoveStaleTemps(fs, dir);
  if (Status listed = ListSpoolEntries(fs, dir, &names); !listed.ok()) {
    report.local_error = listed.message();
    return report;
  }
  // Every local file error ends the flush: the disk misbehaves (or the power
  // is going), and going on could only send batches whose removal fails.
  for (const std::string& name : names) {
    if (std::chrono::steady_clock::now() >= deadline) break;
    const std::string path = dir + "/" + name;
    SpoolEntry entry;
    std::string content;
    Status read = fs.ReadFile(path, &content);
    if (read.code() == StatusCode::kNotFound) continue;  // gone meanwhile
    if (!read.ok()) {
      report.local_error = read.message();
      break;
    }
    if (Status parsed = ParseSpoolEntry(path, content, &entry); !parsed.ok()) {
      // Unparseable: it never will be. Only a damaged file gets here, since
      // an entry appears by a rename only once its content is durable.
      if (Status moved = Reject(fs, dir, name, content, parsed.message()); !moved.ok()) {
        report.local_error = moved.message();
        break;
      }
      report.rejected.push_back(name + ": " + parsed.message());
      continue;
    }
    auto added = client.AddPoints(entry.request);
    if (added.ok()) {
      // A cut before the removal is durable sends the batch again at the next
      // flush, with the same request id: a replay, never a second copy.
      Status removed = fs.Unlink(path);
      if (removed.code() == StatusCode::kNotFound) removed = OkStatus();
      if (removed.ok()) removed = fs.FsyncDir(dir);
      if (!removed.ok()) {
        report.local_error = removed.message();
        break;
      }
      ++report.sent;
      if (added->replayed()) ++report.replayed;
      report.points += static_cast<size_t>(entry.request.points_size());
      continue;
    }
    const std::string why = entry.request.parent() + " request id " + entry.request.request_id() +
                            ": " + added.status().message() + " (" + CodeAndReason(added.status()) +
                            ")";
    const SpoolDecision decision = DecideSpooledEntry(added.status());
    if (decision == SpoolDecision::kKeepAndStop) {
      report.stop_status = added.status();
      break;
    }
    if (decision == SpoolDecision::kKeepAndGoOn) {
      if (report.kept.empty()) report.kept_status = added.status();
      report.kept.push_back(name + ": " + why);
      continue;
    }
    if (Status moved = Reject(fs, dir, name, content, why); !moved.ok()) {
      report.local_error = moved.message();
      break;
    }
    report.rejected.push_back(name + ": " + why);
  }
  (void)ListSpoolEntries(fs, dir, &names);
  report.remaining = names.size();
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
  // The command's own token and TLS files, for every --server address.
  options.token = global.token;
  options.tls = {global.ca, global.cert, global.key};
  // Quietly: one try (one pass over the --server addresses), the command runs anyway.
  options.retry.max_attempts = 1;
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
  for (const auto& k : report.kept) {
    std::cerr << "handclasp: warning: spooled entry kept in " << global.spool
              << " until the cause is removed: " << k << std::endl;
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
