// A simulated disk under the spool (client/cli/spool_fs.h) that models a
// power cut, for tests only.
//
// The model is POSIX's promise and nothing more: a file's content becomes
// durable at FsyncFile of that file; a folder's entries (a creation, a
// rename within the folder, a removal) at FsyncDir of that folder. A rename
// across folders is two independent changes (the new name in the target, the
// old name gone from the source), each durable with its own folder, so a cut
// may leave the file under both names or under neither. A rename within a
// folder is atomic (the new name or the old one).
//
// Every call counts as one operation, reads too (a cut between a read and the
// call to the server it leads to is a point of its own). With
// Options::cut_after_ops = N, operations 1..N run and every later one fails
// with UNAVAILABLE "power cut". Materialise() then writes what survived into
// a real folder for the next "boot": the durable state plus a seeded random
// subset of the operations not yet durable, applied in order; a file whose
// last write was not fsync'd gets, at random, its durable content, the new
// content or a torn prefix of the new content.
//
// Paths are virtual: everything lives under `root` (say "/sim"), which
// exists durably from the start; Materialise maps `root` to a real folder.
// Renaming folders is not supported (the spool never does it).
#pragma once

#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "client/cli/spool_fs.h"

namespace handclasp::testing {

class SimSpoolFs : public cli::SpoolFs {
 public:
  struct Options {
    int64_t cut_after_ops = -1;  // -1: the power never goes
    // Test-only breakages, to show that a test of the spool notices them.
    bool fsync_file_is_noop = false;
    bool fsync_dir_is_noop = false;
  };
  SimSpoolFs(std::string root, Options options);

  Status WriteFile(const std::string& path, const std::string& content) override;
  Status FsyncFile(const std::string& path) override;
  Status Rename(const std::string& from, const std::string& to) override;
  Status Unlink(const std::string& path) override;
  Status FsyncDir(const std::string& dir) override;
  Status MakeDir(const std::string& dir, bool* created) override;
  Status List(const std::string& dir, std::vector<cli::SpoolFileInfo>* entries) override;
  Status ReadFile(const std::string& path, std::string* content) override;
  Status Stat(const std::string& path, cli::SpoolFileInfo* info) override;
  Status Lock(const std::string& dir, std::chrono::milliseconds wait,
              std::unique_ptr<cli::SpoolLock>* lock) override;

  // Operations attempted so far (the one the cut failed included).
  int64_t ops() const { return ops_; }
  bool cut() const { return cut_; }
  // Directory changes not yet durable.
  size_t pending() const { return pending_.size(); }

  // Writes the state that survives a cut now into the existing, empty real
  // folder `real_root` (standing for `root`), choosing among what was not
  // durable with `seed`; every file gets `mtime`.
  Status Materialise(const std::string& real_root, uint64_t seed,
                     std::chrono::system_clock::time_point mtime) const;

 private:
  struct Inode {
    std::string content;  // as the program sees it
    std::string durable;  // as the disk has it
    bool dirty = false;   // written since the last FsyncFile
    std::chrono::system_clock::time_point mtime;
  };
  struct Node {
    bool is_dir = false;
    int inode = -1;  // files only
  };
  using Folder = std::map<std::string, Node>;
  struct FolderOp {
    enum Kind { kAdd, kRemove, kRename } kind = kAdd;
    std::string dir;
    std::string name;
    std::string to;  // kRename: the new name in the same folder
    Node node;       // kAdd
  };

  // Counts the operation; the cut's error once the power is gone.
  Status Begin(const char* what, const std::string& path);
  // The folder and the name of `path`; false when it is not under root_.
  bool Split(const std::string& path, std::string* dir, std::string* name) const;
  const Node* Find(const std::string& path) const;
  static void Apply(const FolderOp& op, std::map<std::string, Folder>* folders);

  std::string root_;
  Options options_;
  int64_t ops_ = 0;
  bool cut_ = false;
  std::map<std::string, Folder> folders_;  // what the program sees, by folder path
  std::map<std::string, Folder> durable_;  // what the disk has
  std::vector<FolderOp> pending_;          // in order; not yet durable
  std::vector<Inode> inodes_;
};

}  // namespace handclasp::testing
