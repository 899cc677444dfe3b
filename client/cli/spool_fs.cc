#include "client/cli/spool_fs.h"

#include <dirent.h>
#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <thread>

namespace handclasp::cli {

namespace {

// ENOENT is NOT_FOUND (callers treat "gone" apart), a full disk
// RESOURCE_EXHAUSTED, the rest UNAVAILABLE: an I/O error may pass.
Status ErrnoStatus(const std::string& what, int error) {
  const std::string message = what + ": " + std::strerror(error);
  if (error == ENOENT) return NotFoundError(message);
  if (error == ENOSPC || error == EDQUOT) return ResourceExhaustedError(message);
  return UnavailableError(message);
}

std::chrono::system_clock::time_point MtimeOf(const struct stat& st) {
  return std::chrono::system_clock::time_point(
      std::chrono::duration_cast<std::chrono::system_clock::duration>(
          std::chrono::seconds(st.st_mtim.tv_sec) + std::chrono::nanoseconds(st.st_mtim.tv_nsec)));
}

Status FsyncPath(const std::string& path, int flags, const char* what) {
  const int fd = open(path.c_str(), flags | O_CLOEXEC);
  if (fd < 0) return ErrnoStatus(std::string("cannot open ") + what + " " + path, errno);
  const bool ok = fsync(fd) == 0;
  const int error = errno;
  close(fd);
  if (!ok) return ErrnoStatus(std::string("cannot fsync ") + what + " " + path, error);
  return OkStatus();
}

class PosixLock : public SpoolLock {
 public:
  explicit PosixLock(int fd) : fd_(fd) {}
  ~PosixLock() override { close(fd_); }  // releases the flock
  PosixLock(const PosixLock&) = delete;
  PosixLock& operator=(const PosixLock&) = delete;

 private:
  int fd_;
};

class Posix : public SpoolFs {
 public:
  Status WriteFile(const std::string& path, const std::string& content) override {
    const int fd = open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd < 0) return ErrnoStatus("cannot create " + path, errno);
    size_t written = 0;
    while (written < content.size()) {
      const ssize_t n = write(fd, content.data() + written, content.size() - written);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) {
        const int error = n < 0 ? errno : EIO;
        close(fd);
        return ErrnoStatus("cannot write " + path, error);
      }
      written += static_cast<size_t>(n);
    }
    if (close(fd) != 0) return ErrnoStatus("cannot write " + path, errno);
    return OkStatus();
  }

  // A fresh descriptor is enough: fsync flushes the file's dirty pages
  // whichever descriptor wrote them (Linux reports an unseen writeback error
  // to a descriptor opened after it, too).
  Status FsyncFile(const std::string& path) override { return FsyncPath(path, O_RDONLY, "file"); }

  Status Rename(const std::string& from, const std::string& to) override {
    if (rename(from.c_str(), to.c_str()) != 0) {
      return ErrnoStatus("cannot rename " + from + " to " + to, errno);
    }
    return OkStatus();
  }

  Status Unlink(const std::string& path) override {
    if (unlink(path.c_str()) != 0) return ErrnoStatus("cannot remove " + path, errno);
    return OkStatus();
  }

  Status FsyncDir(const std::string& dir) override {
    return FsyncPath(dir, O_RDONLY | O_DIRECTORY, "folder");
  }

  Status MakeDir(const std::string& dir, bool* created) override {
    *created = false;
    if (mkdir(dir.c_str(), 0755) == 0) {
      *created = true;
      return OkStatus();
    }
    if (errno != EEXIST) return ErrnoStatus("cannot create " + dir, errno);
    struct stat st {};
    if (stat(dir.c_str(), &st) != 0 || !S_ISDIR(st.st_mode)) {
      return FailedPreconditionError(dir + " is not a folder");
    }
    return OkStatus();
  }

  Status List(const std::string& dir, std::vector<SpoolFileInfo>* entries) override {
    entries->clear();
    DIR* d = opendir(dir.c_str());
    if (d == nullptr) return ErrnoStatus("cannot read the folder " + dir, errno);
    errno = 0;
    while (const dirent* e = readdir(d)) {
      const std::string name = e->d_name;
      if (name == "." || name == "..") continue;
      SpoolFileInfo info;
      info.name = name;
      struct stat st {};
      if (lstat((dir + "/" + name).c_str(), &st) == 0) {
        info.is_regular = S_ISREG(st.st_mode);
        info.is_dir = S_ISDIR(st.st_mode);
        info.mtime = MtimeOf(st);
      }
      entries->push_back(std::move(info));
      errno = 0;
    }
    const int error = errno;
    closedir(d);
    if (error != 0) return ErrnoStatus("cannot read the folder " + dir, error);
    return OkStatus();
  }

  Status ReadFile(const std::string& path, std::string* content) override {
    content->clear();
    const int fd = open(path.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) return ErrnoStatus("cannot open " + path, errno);
    char buffer[65536];
    while (true) {
      const ssize_t n = read(fd, buffer, sizeof(buffer));
      if (n < 0 && errno == EINTR) continue;
      if (n < 0) {
        const int error = errno;
        close(fd);
        return ErrnoStatus("cannot read " + path, error);
      }
      if (n == 0) break;
      content->append(buffer, static_cast<size_t>(n));
    }
    close(fd);
    return OkStatus();
  }

  Status Stat(const std::string& path, SpoolFileInfo* info) override {
    struct stat st {};
    if (stat(path.c_str(), &st) != 0) return ErrnoStatus("cannot stat " + path, errno);
    info->name = path;
    info->is_regular = S_ISREG(st.st_mode);
    info->is_dir = S_ISDIR(st.st_mode);
    info->mtime = MtimeOf(st);
    return OkStatus();
  }

  Status Lock(const std::string& dir, std::chrono::milliseconds wait,
              std::unique_ptr<SpoolLock>* lock) override {
    lock->reset();
    const std::string path = dir + "/.lock";
    const int fd = open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (fd < 0) return ErrnoStatus("cannot open the lock file " + path, errno);
    const auto deadline = std::chrono::steady_clock::now() + wait;
    while (true) {
      if (flock(fd, LOCK_EX | LOCK_NB) == 0) {
        *lock = std::make_unique<PosixLock>(fd);
        return OkStatus();
      }
      if (errno != EWOULDBLOCK && errno != EINTR) {
        const int error = errno;
        close(fd);
        return ErrnoStatus("cannot lock " + path, error);
      }
      if (std::chrono::steady_clock::now() >= deadline) {
        close(fd);
        return OkStatus();  // busy: another flusher holds it
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  }
};

}  // namespace

SpoolFs& PosixSpoolFs() {
  static Posix* const fs = new Posix();  // never destroyed: used until exit
  return *fs;
}

}  // namespace handclasp::cli
