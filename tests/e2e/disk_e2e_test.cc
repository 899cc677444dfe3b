// A full and a read-only store, through the real server.
//
// Full disk: the database on a small tmpfs, filled up by the store's own
// writes (its WAL grows with every batch). Writes fail with
// RESOURCE_EXHAUSTED and a message that says the disk holding the file is
// full; reads keep working; nothing is half-written; once space is freed,
// writes succeed again without a restart.
//
// Read-only store, decided behaviour (README, "Reliability"):
//   - at start: handclaspd refuses to start (exit 1) with a message naming
//     the file and the reason, rather than serving reads and failing every
//     write later;
//   - while running: writes fail with UNAVAILABLE and a message naming the
//     file and the reason (nothing is wrong with the request, and clients
//     such as the cell PC spool keep UNAVAILABLE pushes to send them again);
//     reads keep working; writes work again once the file is writable.
// As root, file modes do not stop writes, so the start-up cases use a tmpfs
// remounted read-only and a server run without capabilities. Without root
// the test enters a user and mount namespace of its own first (main below),
// where it is root and may mount a tmpfs, as the kernel allows unprivileged
// users; only the immutable flag needs the real root (CAP_LINUX_IMMUTABLE).
// deploy/test.sh fails a CI run in which any of these tests skipped. A file cannot turn
// read-only under a running server by chmod (its open descriptors keep
// writing) or by remounting (the kernel refuses while files are open for
// writing; only its emergency read-only remount after I/O errors does it),
// so the running case marks the database and its -wal immutable
// (chattr +i), which makes writes through open descriptors fail (EPERM) on
// ext4, like EROFS after an emergency remount. That case skips, saying why,
// on a file system that does not do this.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <linux/fs.h>
#include <sched.h>
#include <sys/ioctl.h>
#include <sys/mount.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "client/lib/client.h"
#include "tests/e2e/reliability_util.h"
#include "tests/e2e/server_process.h"

namespace handclasp {
namespace {

using client::Client;
using testing::ServerProcess;

constexpr const char* kCell = "cells/c1";
constexpr int kPointsPerBatch = 5;
// Room for the schema, some points and a few calibrations, small enough to
// fill in a moment; the reserve is freed to end the full disk.
constexpr int kVolumeSize_kib = 1024;
constexpr int kReserve_kib = 256;

// A tmpfs on `dir` while the object lives (unmounted lazily if still busy).
class TmpfsMount {
 public:
  TmpfsMount(std::string dir, int size_kib)
      : dir_(std::move(dir)), options_("size=" + std::to_string(size_kib) + "k,mode=0755") {
    std::filesystem::create_directories(dir_);
    if (mount("tmpfs", dir_.c_str(), "tmpfs", 0, options_.c_str()) == 0) {
      mounted_ = true;
    } else {
      error_ = errno;
    }
  }
  ~TmpfsMount() {
    if (mounted_ && umount2(dir_.c_str(), 0) != 0) umount2(dir_.c_str(), MNT_DETACH);
  }
  TmpfsMount(const TmpfsMount&) = delete;
  TmpfsMount& operator=(const TmpfsMount&) = delete;

  bool mounted() const { return mounted_; }
  std::string error() const { return std::strerror(error_); }
  // Remounts read-only or read-write; "" or the reason it failed.
  std::string Remount(bool read_only) {
    const unsigned long flags = MS_REMOUNT | (read_only ? MS_RDONLY : 0);
    if (mount("tmpfs", dir_.c_str(), "tmpfs", flags, options_.c_str()) == 0) return "";
    return std::strerror(errno);
  }

 private:
  std::string dir_;
  std::string options_;
  bool mounted_ = false;
  int error_ = 0;
};

// Sets or clears FS_IMMUTABLE_FL; "" or the reason it failed.
std::string SetImmutable(const std::string& path, bool on) {
  const int fd = open(path.c_str(), O_RDONLY | O_NONBLOCK);
  if (fd < 0) return path + ": " + std::strerror(errno);
  int flags = 0;
  std::string error;
  if (ioctl(fd, FS_IOC_GETFLAGS, &flags) != 0) {
    error = path + ": FS_IOC_GETFLAGS: " + std::strerror(errno);
  } else {
    flags = on ? (flags | FS_IMMUTABLE_FL) : (flags & ~FS_IMMUTABLE_FL);
    if (ioctl(fd, FS_IOC_SETFLAGS, &flags) != 0) {
      error = path + ": FS_IOC_SETFLAGS: " + std::strerror(errno);
    }
  }
  close(fd);
  return error;
}

// "" when writes through a descriptor opened before the file was made
// immutable fail on the file system of `dir`; otherwise why this cannot be
// used to make a file read-only under a running server.
std::string ImmutableStopsOpenWriters(const std::string& dir) {
  const std::string probe = dir + "/immutable-probe";
  const int fd = open(probe.c_str(), O_RDWR | O_CREAT | O_TRUNC, 0644);
  if (fd < 0) return "cannot create " + probe + ": " + std::strerror(errno);
  std::string why = SetImmutable(probe, true);
  if (why.empty()) {
    const ssize_t n = write(fd, "x", 1);
    if (n >= 0) why = "a write through an open descriptor of an immutable file succeeds here";
    why += SetImmutable(probe, false);
  }
  close(fd);
  unlink(probe.c_str());
  return why;
}

// Clears the immutable flags it set, also when an assertion returns early
// (an immutable file could not even be removed).
class ImmutableFiles {
 public:
  ~ImmutableFiles() { Clear(); }
  std::string Set(const std::string& path) {
    std::string error = SetImmutable(path, true);
    if (error.empty()) paths_.push_back(path);
    return error;
  }
  std::string Clear() {
    std::string errors;
    for (const std::string& p : paths_) errors += SetImmutable(p, false);
    paths_.clear();
    return errors;
  }

 private:
  std::vector<std::string> paths_;
};

v1::Point MakePoint(int batch, int i) {
  // Distinct, well spread points consistent with b1 = b2 + (1000, 0, 0).
  const double x_mm = 37.0 * i + 3.0 * batch, y_mm = 11.0 * i * i - batch, z_mm = 800.0 + 5.0 * i;
  v1::Point p;
  p.mutable_b2_p_mm()->set_x(x_mm);
  p.mutable_b2_p_mm()->set_y(y_mm);
  p.mutable_b2_p_mm()->set_z(z_mm);
  p.mutable_b1_p_mm()->set_x(x_mm + 1000.0);
  p.mutable_b1_p_mm()->set_y(y_mm);
  p.mutable_b1_p_mm()->set_z(z_mm);
  return p;
}

v1::AddPointsRequest Batch(const std::string& session, int batch) {
  v1::AddPointsRequest request;
  request.set_parent(session);
  request.set_request_id("batch-" + std::to_string(batch));
  for (int i = 0; i < kPointsPerBatch; ++i) *request.add_points() = MakePoint(batch, i);
  return request;
}

bool Contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

class DiskE2e : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = testing::MakeTempDir();
    ASSERT_FALSE(dir_.empty());
  }
  void TearDown() override {
    client_.reset();
    server_.reset();  // before the mount goes: SIGKILLs a server still running
    mount_.reset();
    if (!HasFailure()) testing::RemoveDir(dir_);
  }

  // Mounts the tmpfs on dir_/vol; skips when this process may not mount.
  void MountVolume() {
    mount_ = std::make_unique<TmpfsMount>(dir_ + "/vol", kVolumeSize_kib);
    if (!mount_->mounted()) {
      GTEST_SKIP() << "cannot mount a tmpfs (needs root or CAP_SYS_ADMIN): " << mount_->error();
    }
  }

  void StartServer(const std::string& db_path) {
    server_ = std::make_unique<ServerProcess>(dir_, db_path);
    std::string error;
    ASSERT_TRUE(server_->Start(&error)) << error;
    ASSERT_TRUE(server_->WaitServing()) << server_->stderr_text();
    client::ConnectionOptions options;
    options.target = server_->target();
    options.timeout = std::chrono::seconds(10);
    options.actor = "disk-e2e";
    client_ = std::make_unique<Client>(options);
  }

  void StopServer() {
    client_.reset();
    ASSERT_EQ(server_->Terminate(), 0) << server_->stderr_text();
  }

  std::string CreateCellAndSession() {
    v1::Cell cell;
    cell.mutable_robot1()->set_mount("floor");
    cell.mutable_robot2()->set_mount("floor");
    auto created = client_->CreateCell("c1", cell);
    EXPECT_TRUE(created.ok()) << created.status().message();
    auto session = client_->CreateSession(kCell, v1::Session());
    EXPECT_TRUE(session.ok()) << session.status().message();
    return session.ok() ? session->name() : std::string();
  }

  handclasp::Status Push(const v1::AddPointsRequest& request) {
    auto added = client_->AddPoints(request);
    if (!added.ok()) return added.status();
    if (added->replayed())
      return handclasp::Status(handclasp::StatusCode::kAlreadyExists, "replayed");
    acked_[request.request_id()] = request;
    return handclasp::OkStatus();
  }

  handclasp::Status Solve(const std::string& session) {
    v1::SolveSessionRequest request;
    request.set_name(session);
    auto solved = client_->SolveSession(request);
    if (solved.ok()) last_version_ = solved->version();
    return solved.ok() ? handclasp::OkStatus() : solved.status();
  }

  handclasp::Status Activate(int64_t version) {
    auto activated = client_->ActivateCalibration(
        std::string(kCell) + "/calibrations/" + std::to_string(version), "disk e2e");
    if (!activated.ok()) return activated.status();
    active_version_ = version;
    return handclasp::OkStatus();
  }

  // Reads that must keep working: the points (every acknowledged batch once,
  // `absent` request ids not at all), the session, the active calibration.
  void ExpectReadsWork(const std::string& session, const std::vector<std::string>& absent) {
    std::vector<v1::Point> points;
    const handclasp::Status listed = testing::ListAllPoints(*client_, session, &points);
    ASSERT_TRUE(listed.ok()) << listed.message();
    std::map<std::string, std::vector<const v1::Point*>> by_request;
    for (size_t i = 0; i < points.size(); ++i) {
      EXPECT_EQ(points[i].name(), session + "/points/" + std::to_string(i + 1));
      by_request[points[i].request_id()].push_back(&points[i]);
    }
    size_t expected = 0;
    for (const auto& [request_id, request] : acked_) {
      ASSERT_EQ(by_request[request_id].size(), static_cast<size_t>(kPointsPerBatch)) << request_id;
      for (int i = 0; i < kPointsPerBatch; ++i) {
        EXPECT_EQ(by_request[request_id][i]->b1_p_mm().x(), request.points(i).b1_p_mm().x());
        EXPECT_EQ(by_request[request_id][i]->b2_p_mm().y(), request.points(i).b2_p_mm().y());
      }
      expected += kPointsPerBatch;
    }
    for (const std::string& request_id : absent) {
      EXPECT_EQ(by_request.count(request_id), 0u) << "failed batch " << request_id << " stored";
    }
    EXPECT_EQ(points.size(), expected);
    auto got = client_->GetSession(session);
    ASSERT_TRUE(got.ok()) << got.status().message();
    EXPECT_EQ(got->point_count(), static_cast<int64_t>(expected));
    if (active_version_ != 0) {
      auto active = client_->GetCalibration(std::string(kCell) + "/calibrations/active");
      ASSERT_TRUE(active.ok()) << active.status().message();
      EXPECT_EQ(active->version(), active_version_);
    }
    EXPECT_TRUE(server_->WaitServing(std::chrono::seconds(2))) << "health is not SERVING";
  }

  std::string dir_;
  std::unique_ptr<TmpfsMount> mount_;
  std::unique_ptr<ServerProcess> server_;
  std::unique_ptr<Client> client_;
  std::map<std::string, v1::AddPointsRequest> acked_;
  int64_t last_version_ = 0;    // of the last acknowledged solve
  int64_t active_version_ = 0;  // of the last acknowledged activation
};

TEST_F(DiskE2e, FullDiskFailsWritesCleanlyKeepsReadsAndRecoversWhenSpaceIsFreed) {
  MountVolume();
  if (IsSkipped()) return;
  const std::string db_path = dir_ + "/vol/handclasp.db";
  StartServer(db_path);
  const std::string session = CreateCellAndSession();
  ASSERT_FALSE(session.empty());
  int next_batch = 0;
  for (; next_batch < 3; ++next_batch) ASSERT_TRUE(Push(Batch(session, next_batch)).ok());
  ASSERT_TRUE(Solve(session).ok());
  ASSERT_TRUE(Activate(last_version_).ok());
  ASSERT_TRUE(Solve(session).ok());
  const int64_t candidate_version = last_version_;

  // Some of the space goes to a file that is deleted later to free it; the
  // store fills the rest (its WAL grows with every batch).
  const std::string reserve = dir_ + "/vol/reserve";
  {
    std::ofstream out(reserve, std::ios::binary);
    out << std::string(static_cast<size_t>(kReserve_kib) * 1024, 'r');
    ASSERT_TRUE(out.good()) << "cannot write " << reserve;
  }
  std::vector<v1::AddPointsRequest> failed_requests;
  std::vector<std::string> failed;
  handclasp::Status full;
  for (int attempt = 0; attempt < 2000 && failed.empty(); ++attempt, ++next_batch) {
    const v1::AddPointsRequest request = Batch(session, next_batch);
    const handclasp::Status pushed = Push(request);
    if (pushed.ok()) continue;
    ASSERT_EQ(pushed.code(), handclasp::StatusCode::kResourceExhausted) << pushed.message();
    failed_requests.push_back(request);
    failed.push_back(request.request_id());
    full = pushed;
  }
  ASSERT_FALSE(failed.empty()) << "the store never reported a full disk";
  std::printf("disk full after %d batches of %d points; the client got: %s\n", next_batch,
              kPointsPerBatch, full.message().c_str());
  EXPECT_TRUE(Contains(full.message(), "disk full")) << full.message();
  EXPECT_TRUE(Contains(full.message(), db_path)) << full.message();
  EXPECT_TRUE(Contains(full.message(), "free space")) << full.message();

  // Other writes fail the same way while the disk is full.
  const v1::AddPointsRequest another = Batch(session, next_batch++);
  const handclasp::Status pushed = Push(another);
  EXPECT_EQ(pushed.code(), handclasp::StatusCode::kResourceExhausted) << pushed.message();
  if (!pushed.ok()) {
    failed_requests.push_back(another);
    failed.push_back(another.request_id());
  }
  const handclasp::Status solved = Solve(session);
  EXPECT_EQ(solved.code(), handclasp::StatusCode::kResourceExhausted) << solved.message();
  EXPECT_TRUE(Contains(solved.message(), "disk full")) << solved.message();
  const handclasp::Status activated = Activate(candidate_version);
  EXPECT_EQ(activated.code(), handclasp::StatusCode::kResourceExhausted) << activated.message();

  ExpectReadsWork(session, failed);
  ASSERT_TRUE(server_->running()) << server_->stderr_text();

  // An operator restarting the server while the disk is full: it stops
  // cleanly, starts again and serves reads (its start writes nothing).
  StopServer();
  StartServer(db_path);
  ExpectReadsWork(session, failed);
  const v1::AddPointsRequest after_restart = Batch(session, next_batch++);
  const handclasp::Status refused = Push(after_restart);
  EXPECT_EQ(refused.code(), handclasp::StatusCode::kResourceExhausted) << refused.message();
  if (!refused.ok()) failed.push_back(after_restart.request_id());

  // Free the space: the same server takes writes again, and the failed
  // batches were not half-stored (a retry stores them, not a replay).
  ASSERT_EQ(unlink(reserve.c_str()), 0);
  const handclasp::Status retried = Push(failed_requests.front());
  ASSERT_TRUE(retried.ok()) << retried.message() << " (ALREADY_EXISTS = it had landed)";
  ASSERT_TRUE(Push(Batch(session, next_batch++)).ok());
  ASSERT_TRUE(Solve(session).ok());
  ASSERT_TRUE(Activate(last_version_).ok());
  ExpectReadsWork(session, {failed.begin() + 1, failed.end()});

  StopServer();
  EXPECT_EQ(testing::StoreFileProblems(db_path), "");
}

TEST_F(DiskE2e, StartOnAReadOnlyFileSystemIsRefusedWithTheFileAndTheReason) {
  MountVolume();
  if (IsSkipped()) return;
  const std::string db_path = dir_ + "/vol/handclasp.db";
  StartServer(db_path);
  const std::string session = CreateCellAndSession();
  ASSERT_TRUE(Push(Batch(session, 0)).ok());
  StopServer();

  ASSERT_EQ(mount_->Remount(true), "");
  std::string error;
  EXPECT_FALSE(server_->Start(&error));
  EXPECT_TRUE(Contains(error, "status 1")) << error;
  EXPECT_TRUE(Contains(error, db_path)) << error;
  EXPECT_TRUE(Contains(error, "Read-only file system")) << error;
  std::printf("handclaspd on a read-only file system: %s\n", error.c_str());
  // A new database there: the folder is named as the reason.
  ServerProcess fresh(dir_, dir_ + "/vol/new.db");
  EXPECT_FALSE(fresh.Start(&error));
  EXPECT_TRUE(Contains(error, dir_ + "/vol/: Read-only file system")) << error;

  ASSERT_EQ(mount_->Remount(false), "");
  StartServer(db_path);
  ASSERT_TRUE(Push(Batch(session, 1)).ok());
  ExpectReadsWork(session, {});
  StopServer();
  EXPECT_EQ(testing::StoreFileProblems(db_path), "");
}

TEST_F(DiskE2e, StartOnAFileOrFolderTheServerMayNotWriteIsRefused) {
  // The server runs without capabilities, so the modes of its own files stop
  // it even as root (no CAP_DAC_OVERRIDE), as they stop a service user.
  const std::string store_dir = dir_ + "/store";
  ASSERT_EQ(mkdir(store_dir.c_str(), 0755), 0);
  const std::string db_path = store_dir + "/handclasp.db";
  server_ = std::make_unique<ServerProcess>(dir_, db_path);
  server_->set_without_capabilities(true);
  {
    std::string error;
    ASSERT_TRUE(server_->Start(&error)) << error;
    ASSERT_TRUE(server_->WaitServing()) << server_->stderr_text();
    client::ConnectionOptions options;
    options.target = server_->target();
    client_ = std::make_unique<Client>(options);
    ASSERT_FALSE(CreateCellAndSession().empty());
    StopServer();
  }
  struct Case {
    const char* what;
    mode_t file_mode;
    mode_t folder_mode;
  };
  for (const Case& c : {Case{"read-only file", 0444, 0755}, Case{"read-only folder", 0644, 0555}}) {
    SCOPED_TRACE(c.what);
    ASSERT_EQ(chmod(db_path.c_str(), c.file_mode), 0);
    ASSERT_EQ(chmod(store_dir.c_str(), c.folder_mode), 0);
    std::string error;
    EXPECT_FALSE(server_->Start(&error));
    EXPECT_TRUE(Contains(error, "status 1")) << error;
    EXPECT_TRUE(Contains(error, db_path)) << error;
    EXPECT_TRUE(Contains(error, "Permission denied")) << error;
    std::printf("handclaspd without capabilities on a %s: %s\n", c.what, error.c_str());
  }
  ASSERT_EQ(chmod(db_path.c_str(), 0644), 0);
  ASSERT_EQ(chmod(store_dir.c_str(), 0755), 0);
  std::string error;
  ASSERT_TRUE(server_->Start(&error)) << error;
  ASSERT_TRUE(server_->WaitServing()) << server_->stderr_text();
  client::ConnectionOptions options;
  options.target = server_->target();
  client_ = std::make_unique<Client>(options);
  auto session = client_->CreateSession(kCell, v1::Session());
  EXPECT_TRUE(session.ok()) << session.status().message();
  StopServer();
  EXPECT_EQ(testing::StoreFileProblems(db_path), "");
}

TEST_F(DiskE2e, FileTurnedReadOnlyWhileRunningFailsWritesKeepsReadsAndRecovers) {
  if (const std::string why = ImmutableStopsOpenWriters(dir_); !why.empty()) {
    GTEST_SKIP() << "cannot make a file read-only under a running server on the file system of "
                 << dir_ << ": " << why;
  }
  const std::string db_path = dir_ + "/var/handclasp.db";
  StartServer(db_path);
  const std::string session = CreateCellAndSession();
  ASSERT_FALSE(session.empty());
  for (int b = 0; b < 3; ++b) ASSERT_TRUE(Push(Batch(session, b)).ok());
  ASSERT_TRUE(Solve(session).ok());
  ASSERT_TRUE(Activate(last_version_).ok());
  ASSERT_TRUE(Solve(session).ok());
  const int64_t candidate_version = last_version_;

  ImmutableFiles immutable;
  ASSERT_EQ(immutable.Set(db_path), "");
  if (std::filesystem::exists(db_path + "-wal")) {
    ASSERT_EQ(immutable.Set(db_path + "-wal"), "");
  }

  const v1::AddPointsRequest refused = Batch(session, 3);
  const handclasp::Status pushed = Push(refused);
  EXPECT_EQ(pushed.code(), handclasp::StatusCode::kUnavailable) << pushed.message();
  EXPECT_TRUE(Contains(pushed.message(), db_path)) << pushed.message();
  EXPECT_TRUE(Contains(pushed.message(), "read-only")) << pushed.message();
  std::printf("the client got: %s\n", pushed.message().c_str());
  const handclasp::Status solved = Solve(session);
  EXPECT_EQ(solved.code(), handclasp::StatusCode::kUnavailable) << solved.message();
  EXPECT_TRUE(Contains(solved.message(), "read-only")) << solved.message();
  const handclasp::Status activated = Activate(candidate_version);
  EXPECT_EQ(activated.code(), handclasp::StatusCode::kUnavailable) << activated.message();
  auto opened = client_->CreateSession(kCell, v1::Session());
  EXPECT_EQ(opened.status().code(), handclasp::StatusCode::kUnavailable)
      << opened.status().message();
  ExpectReadsWork(session, {refused.request_id()});

  ASSERT_EQ(immutable.Clear(), "");
  const handclasp::Status retried = Push(refused);
  ASSERT_TRUE(retried.ok()) << retried.message() << " (ALREADY_EXISTS = it had landed)";
  ASSERT_TRUE(Solve(session).ok());
  ASSERT_TRUE(Activate(last_version_).ok());
  ExpectReadsWork(session, {});
  ASSERT_TRUE(server_->running());
  StopServer();
  EXPECT_EQ(testing::StoreFileProblems(db_path), "");
}

}  // namespace
}  // namespace handclasp

namespace {

// Enters a new user and mount namespace in which this process is root
// (uid_map "0 <uid> 1"): there it may mount a tmpfs. The kernel allows this
// for unprivileged users unless user namespaces are switched off
// (user.max_user_namespaces = 0, or a security module). unshare() with
// CLONE_NEWUSER needs a single-threaded process, hence before GoogleTest.
std::string EnterUserNamespace() {
  const uid_t uid = geteuid();
  const gid_t gid = getegid();
  if (unshare(CLONE_NEWUSER | CLONE_NEWNS) != 0) {
    return std::string("unshare(CLONE_NEWUSER | CLONE_NEWNS): ") + std::strerror(errno);
  }
  const auto write_file = [](const char* path, const std::string& text) {
    std::ofstream out(path);
    out << text;
    out.close();
    return out.good();
  };
  if (!write_file("/proc/self/setgroups", "deny") ||
      !write_file("/proc/self/uid_map", "0 " + std::to_string(uid) + " 1") ||
      !write_file("/proc/self/gid_map", "0 " + std::to_string(gid) + " 1")) {
    return "cannot write /proc/self/{setgroups,uid_map,gid_map}";
  }
  // Our mounts stay in this namespace and vanish with it.
  if (mount("none", "/", nullptr, MS_REC | MS_PRIVATE, nullptr) != 0) {
    return std::string("cannot make the mounts private: ") + std::strerror(errno);
  }
  return "";
}

}  // namespace

int main(int argc, char** argv) {
  if (geteuid() != 0) {
    if (const std::string why = EnterUserNamespace(); !why.empty()) {
      std::fprintf(stderr,
                   "disk_e2e_test: not root and no user namespace (%s): tests that mount "
                   "will skip\n",
                   why.c_str());
    }
  }
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
