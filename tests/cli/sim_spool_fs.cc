#include "tests/cli/sim_spool_fs.h"

#include <filesystem>
#include <fstream>
#include <random>
#include <system_error>
#include <utility>

namespace handclasp::testing {

namespace {

class SimLock : public cli::SpoolLock {};

}  // namespace

SimSpoolFs::SimSpoolFs(std::string root, Options options)
    : root_(std::move(root)), options_(options) {
  folders_[root_];
  durable_[root_];
}

Status SimSpoolFs::Begin(const char* what, const std::string& path) {
  if (!cut_) {
    ++ops_;
    if (options_.cut_after_ops >= 0 && ops_ > options_.cut_after_ops) cut_ = true;
  }
  if (cut_) return UnavailableError(std::string("cannot ") + what + " " + path + ": power cut");
  return OkStatus();
}

bool SimSpoolFs::Split(const std::string& path, std::string* dir, std::string* name) const {
  if (path.size() <= root_.size() + 1 || path.compare(0, root_.size() + 1, root_ + "/") != 0) {
    return false;
  }
  const size_t slash = path.find_last_of('/');
  *dir = path.substr(0, slash);
  *name = path.substr(slash + 1);
  return !name->empty();
}

const SimSpoolFs::Node* SimSpoolFs::Find(const std::string& path) const {
  std::string dir;
  std::string name;
  if (!Split(path, &dir, &name)) return nullptr;
  const auto folder = folders_.find(dir);
  if (folder == folders_.end()) return nullptr;
  const auto node = folder->second.find(name);
  return node == folder->second.end() ? nullptr : &node->second;
}

void SimSpoolFs::Apply(const FolderOp& op, std::map<std::string, Folder>* folders) {
  Folder& folder = (*folders)[op.dir];
  switch (op.kind) {
    case FolderOp::kAdd:
      folder[op.name] = op.node;
      break;
    case FolderOp::kRemove:
      folder.erase(op.name);
      break;
    case FolderOp::kRename: {
      // Without its creation (not chosen) the rename finds nothing to move:
      // the file is lost, as a disk may lose it.
      const auto from = folder.find(op.name);
      if (from == folder.end()) break;
      const Node node = from->second;
      folder.erase(from);
      folder[op.to] = node;
      break;
    }
  }
}

Status SimSpoolFs::WriteFile(const std::string& path, const std::string& content) {
  if (Status s = Begin("write", path); !s.ok()) return s;
  std::string dir;
  std::string name;
  if (!Split(path, &dir, &name) || folders_.count(dir) == 0) {
    return NotFoundError("cannot create " + path + ": no such folder");
  }
  const auto now = std::chrono::system_clock::now();
  if (const Node* node = Find(path)) {
    if (node->is_dir) return FailedPreconditionError("cannot create " + path + ": a folder");
    Inode& inode = inodes_[static_cast<size_t>(node->inode)];
    inode.content = content;
    inode.dirty = true;
    inode.mtime = now;
    return OkStatus();
  }
  Inode inode;
  inode.content = content;
  inode.dirty = true;
  inode.mtime = now;
  inodes_.push_back(std::move(inode));
  Node node;
  node.inode = static_cast<int>(inodes_.size() - 1);
  folders_[dir][name] = node;
  FolderOp op;
  op.kind = FolderOp::kAdd;
  op.dir = dir;
  op.name = name;
  op.node = node;
  pending_.push_back(op);
  return OkStatus();
}

Status SimSpoolFs::FsyncFile(const std::string& path) {
  if (Status s = Begin("fsync", path); !s.ok()) return s;
  const Node* node = Find(path);
  if (node == nullptr || node->is_dir) return NotFoundError("cannot fsync " + path + ": no file");
  if (options_.fsync_file_is_noop) return OkStatus();
  Inode& inode = inodes_[static_cast<size_t>(node->inode)];
  inode.durable = inode.content;
  inode.dirty = false;
  return OkStatus();
}

Status SimSpoolFs::Rename(const std::string& from, const std::string& to) {
  if (Status s = Begin("rename", from); !s.ok()) return s;
  std::string from_dir;
  std::string from_name;
  std::string to_dir;
  std::string to_name;
  const Node* node = Find(from);
  if (node == nullptr || !Split(from, &from_dir, &from_name)) {
    return NotFoundError("cannot rename " + from + ": no such file");
  }
  if (!Split(to, &to_dir, &to_name) || folders_.count(to_dir) == 0) {
    return NotFoundError("cannot rename to " + to + ": no such folder");
  }
  if (node->is_dir) return FailedPreconditionError("cannot rename the folder " + from);
  if (const Node* target = Find(to); target != nullptr && target->is_dir) {
    return FailedPreconditionError("cannot rename " + from + " onto the folder " + to);
  }
  const Node moved = *node;
  folders_[from_dir].erase(from_name);
  folders_[to_dir][to_name] = moved;
  if (from_dir == to_dir) {
    FolderOp op;
    op.kind = FolderOp::kRename;
    op.dir = from_dir;
    op.name = from_name;
    op.to = to_name;
    pending_.push_back(op);
  } else {
    FolderOp add;
    add.kind = FolderOp::kAdd;
    add.dir = to_dir;
    add.name = to_name;
    add.node = moved;
    pending_.push_back(add);
    FolderOp remove;
    remove.kind = FolderOp::kRemove;
    remove.dir = from_dir;
    remove.name = from_name;
    pending_.push_back(remove);
  }
  return OkStatus();
}

Status SimSpoolFs::Unlink(const std::string& path) {
  if (Status s = Begin("remove", path); !s.ok()) return s;
  const Node* node = Find(path);
  if (node == nullptr) return NotFoundError("cannot remove " + path + ": no such file");
  if (node->is_dir) return FailedPreconditionError("cannot remove the folder " + path);
  std::string dir;
  std::string name;
  Split(path, &dir, &name);
  folders_[dir].erase(name);
  FolderOp op;
  op.kind = FolderOp::kRemove;
  op.dir = dir;
  op.name = name;
  pending_.push_back(op);
  return OkStatus();
}

Status SimSpoolFs::FsyncDir(const std::string& dir) {
  if (Status s = Begin("fsync", dir); !s.ok()) return s;
  if (folders_.count(dir) == 0) return NotFoundError("cannot fsync " + dir + ": no such folder");
  if (options_.fsync_dir_is_noop) return OkStatus();
  std::vector<FolderOp> still_pending;
  for (const FolderOp& op : pending_) {
    if (op.dir == dir) {
      Apply(op, &durable_);
    } else {
      still_pending.push_back(op);
    }
  }
  pending_ = std::move(still_pending);
  return OkStatus();
}

Status SimSpoolFs::MakeDir(const std::string& dir, bool* created) {
  *created = false;
  if (Status s = Begin("create", dir); !s.ok()) return s;
  if (dir == root_) return OkStatus();
  if (const Node* node = Find(dir)) {
    if (!node->is_dir) return FailedPreconditionError(dir + " is not a folder");
    return OkStatus();
  }
  std::string parent;
  std::string name;
  if (!Split(dir, &parent, &name) || folders_.count(parent) == 0) {
    // Above the root: the real folders there exist, as for the spool's
    // MakeDirs walking down from "/".
    if (root_.compare(0, dir.size(), dir) == 0) return OkStatus();
    return NotFoundError("cannot create " + dir + ": no such folder");
  }
  Node node;
  node.is_dir = true;
  folders_[parent][name] = node;
  folders_[dir];
  durable_[dir];  // its (empty) content; reachable only once its name is durable
  FolderOp op;
  op.kind = FolderOp::kAdd;
  op.dir = parent;
  op.name = name;
  op.node = node;
  pending_.push_back(op);
  *created = true;
  return OkStatus();
}

Status SimSpoolFs::List(const std::string& dir, std::vector<cli::SpoolFileInfo>* entries) {
  entries->clear();
  if (Status s = Begin("list", dir); !s.ok()) return s;
  const auto folder = folders_.find(dir);
  if (folder == folders_.end()) return NotFoundError("cannot read the folder " + dir);
  for (const auto& [name, node] : folder->second) {
    cli::SpoolFileInfo info;
    info.name = name;
    info.is_dir = node.is_dir;
    info.is_regular = !node.is_dir;
    if (!node.is_dir) info.mtime = inodes_[static_cast<size_t>(node.inode)].mtime;
    entries->push_back(info);
  }
  return OkStatus();
}

Status SimSpoolFs::ReadFile(const std::string& path, std::string* content) {
  content->clear();
  if (Status s = Begin("read", path); !s.ok()) return s;
  const Node* node = Find(path);
  if (node == nullptr || node->is_dir) return NotFoundError("cannot open " + path);
  *content = inodes_[static_cast<size_t>(node->inode)].content;
  return OkStatus();
}

Status SimSpoolFs::Stat(const std::string& path, cli::SpoolFileInfo* info) {
  if (Status s = Begin("stat", path); !s.ok()) return s;
  info->name = path;
  if (path == root_) {
    info->is_dir = true;
    return OkStatus();
  }
  const Node* node = Find(path);
  if (node == nullptr) return NotFoundError("cannot stat " + path);
  info->is_dir = node->is_dir;
  info->is_regular = !node->is_dir;
  if (!node->is_dir) info->mtime = inodes_[static_cast<size_t>(node->inode)].mtime;
  return OkStatus();
}

Status SimSpoolFs::Lock(const std::string& dir, std::chrono::milliseconds /*wait*/,
                        std::unique_ptr<cli::SpoolLock>* lock) {
  lock->reset();
  if (Status s = Begin("lock", dir); !s.ok()) return s;
  if (folders_.count(dir) == 0) return NotFoundError("cannot open the lock file in " + dir);
  *lock = std::make_unique<SimLock>();  // one process: nobody else can hold it
  return OkStatus();
}

Status SimSpoolFs::Materialise(const std::string& real_root, uint64_t seed,
                               std::chrono::system_clock::time_point mtime) const {
  std::mt19937_64 random(seed);
  std::map<std::string, Folder> after = durable_;
  for (const FolderOp& op : pending_) {
    if (random() % 2 == 0) Apply(op, &after);
  }
  const auto file_time = std::filesystem::file_time_type::clock::now() +
                         std::chrono::duration_cast<std::filesystem::file_time_type::duration>(
                             mtime - std::chrono::system_clock::now());
  // Depth first from the root, through the names that survived only.
  std::vector<std::string> todo = {root_};
  while (!todo.empty()) {
    const std::string dir = todo.back();
    todo.pop_back();
    const std::string real_dir = real_root + dir.substr(root_.size());
    for (const auto& [name, node] : after[dir]) {
      const std::string real = real_dir + "/" + name;
      std::error_code ec;
      if (node.is_dir) {
        std::filesystem::create_directory(real, ec);
        if (ec) return UnavailableError("cannot create " + real + ": " + ec.message());
        todo.push_back(dir + "/" + name);
        continue;
      }
      const Inode& inode = inodes_[static_cast<size_t>(node.inode)];
      std::string content = inode.durable;
      if (inode.dirty) {
        switch (random() % 3) {
          case 0:
            break;  // the write never reached the disk
          case 1:
            content = inode.content;  // all of it did
            break;
          default:  // torn: a prefix did
            content = inode.content.substr(0, random() % (inode.content.size() + 1));
            break;
        }
      }
      std::ofstream(real, std::ios::binary) << content;
      std::filesystem::last_write_time(real, file_time, ec);
      if (ec) return UnavailableError("cannot set the time of " + real + ": " + ec.message());
    }
  }
  return OkStatus();
}

}  // namespace handclasp::testing
