// A power cut at any point of a push to the spool or of a flush never loses
// a spooled batch and never stores one twice (client/cli/spool.h).
//
// The spool runs in process on a simulated disk (sim_spool_fs.h) against the
// real handclaspd. A script of appends (the server away: pushes go to the
// spool) and flushes (the server back) runs until the power is cut after
// operation N; what the disk kept (the durable state plus a seeded random
// choice of what was not durable yet) is written into a real folder, and the
// next "boot" flushes it with the real file system. Then, for every N and a
// few seeds per N:
//   - every batch whose append returned true is on the server exactly once
//     (its points, counted by request id, once), or in rejected/ if the
//     server refuses it for good;
//   - the batch whose append the cut interrupted is there at most once;
//   - no other batch arrives, and no entry or temp file is left behind.
// The same script on a disk whose fsync (of the file, or of the folder) does
// nothing must lose batches: the test shows it would notice.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <iostream>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include "client/cli/spool.h"
#include "client/lib/client.h"
#include "tests/cli/sim_spool_fs.h"
#include "tests/e2e/server_fixture.h"

namespace handclasp {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using testing::SimSpoolFs;

constexpr const char* kSimRoot = "/sim";
constexpr const char* kSimSpool = "/sim/spool";
constexpr int kPointsPerBatch = 2;

// One step of the script: append batch `batch`, or flush (batch -1).
struct Step {
  int batch;
};
// Batch 1 goes to a session that does not exist: the flush rejects it
// (NOT_FOUND), so the cuts hit the move to rejected/ too.
constexpr int kBadBatch = 1;
constexpr int kBatches = 6;
const std::vector<Step> kScript = {{0}, {1}, {2}, {3}, {-1}, {4}, {5}, {-1}};

enum class Appended { kNotTried, kInterrupted, kDone };

struct Findings {
  int runs = 0;
  int cuts_mid_script = 0;  // runs whose cut came before the script's end
  int batches_checked = 0;  // appended batches whose fate was checked
  int replays = 0;          // batches the boot's flush found already stored
  int lost = 0;             // appended, yet neither on the server nor in rejected/
  int twice = 0;            // stored more than once
  int unexpected = 0;       // arrived without having been appended
  int left_behind = 0;      // entries or temp files still in the spool
  std::vector<std::string> notes;
  void Note(const std::string& note) {
    if (notes.size() < 20) notes.push_back(note);
  }
};

class SpoolPowerCut : public testing::ServerFixture {
 protected:
  SpoolPowerCut() : ServerFixture("spool-power-cut") {}

  void SetUp() override {
    ServerFixture::SetUp();
    if (HasFatalFailure()) return;
    client::ConnectionOptions options;
    options.target = server_->target();
    options.timeout = std::chrono::seconds(10);
    options.actor = "spool-power-cut";
    client_ = std::make_unique<client::Client>(options);
    v1::Cell cell;
    cell.mutable_robot1()->set_mount("floor");
    cell.mutable_robot2()->set_mount("wall");
    auto created = client_->CreateCell("c1", cell);
    ASSERT_TRUE(created.ok()) << created.status().message();
  }
  void TearDown() override {
    client_.reset();  // the server's graceful stop waits for connected clients
    ServerFixture::TearDown();
  }

  v1::AddPointsRequest Batch(const std::string& session, int run, int b) const {
    v1::AddPointsRequest request;
    request.set_parent(b == kBadBatch ? "cells/c1/sessions/999999" : session);
    request.set_request_id("run" + std::to_string(run) + "-batch" + std::to_string(b));
    for (int k = 0; k < kPointsPerBatch; ++k) {
      v1::Point* p = request.add_points();
      p->mutable_b1_p_mm()->set_x(100.0 * b + k);
      p->mutable_b1_p_mm()->set_y(run % 1000);
      p->mutable_b1_p_mm()->set_z(700);
      p->mutable_b2_p_mm()->set_x(-700);
      p->mutable_b2_p_mm()->set_y(100.0 * b + k);
      p->mutable_b2_p_mm()->set_z(1000);
    }
    return request;
  }

  // Runs the script on `sim` until its power goes; what each append did.
  std::vector<Appended> RunScript(SimSpoolFs& sim, const std::string& session, int run) {
    std::vector<Appended> appended(kBatches, Appended::kNotTried);
    for (const Step& step : kScript) {
      if (sim.cut()) break;
      if (step.batch >= 0) {
        std::string path;
        std::string error;
        const bool ok =
            cli::SpoolAppend(sim, kSimSpool, Batch(session, run, step.batch), &path, &error);
        appended[static_cast<size_t>(step.batch)] = ok ? Appended::kDone : Appended::kInterrupted;
        EXPECT_TRUE(ok || sim.cut()) << error;
        continue;
      }
      const cli::SpoolFlushReport report =
          cli::FlushSpool(sim, kSimSpool, *client_, std::chrono::milliseconds(0),
                          Clock::now() + std::chrono::seconds(30));
      EXPECT_TRUE(report.local_error.empty() || sim.cut()) << report.local_error;
      EXPECT_TRUE(report.stop_status.ok()) << report.stop_status.ToString();
      EXPECT_TRUE(report.kept.empty());
    }
    return appended;
  }

  // The points on the server by request id.
  std::map<std::string, int> PointsByRequestId(const std::string& session) {
    std::map<std::string, int> counts;
    v1::ListPointsRequest request;
    request.set_parent(session);
    request.set_page_size(1000);
    do {
      auto page = client_->ListPoints(request);
      EXPECT_TRUE(page.ok()) << page.status().message();
      if (!page.ok()) break;
      for (const auto& p : page->points()) ++counts[p.request_id()];
      request.set_page_token(page->next_page_token());
    } while (!request.page_token().empty());
    return counts;
  }

  // One run: the script cut after `cut_after_ops`, the boot, the checks.
  void RunOnce(const SimSpoolFs::Options& options, uint64_t seed, int run, Findings* f) {
    auto session = client_->CreateSession("cells/c1", v1::Session());
    ASSERT_TRUE(session.ok()) << session.status().message();
    SimSpoolFs sim(kSimRoot, options);
    const std::vector<Appended> appended = RunScript(sim, session->name(), run);
    ++f->runs;
    if (sim.cut()) ++f->cuts_mid_script;

    // The boot: what the disk kept, as a real folder; its files as old as a
    // reboot makes them, so that the flush may remove stale temp files.
    const std::string root = dir_ + "/boot-" + std::to_string(run);
    fs::create_directories(root);
    const Status materialised =
        sim.Materialise(root, seed, std::chrono::system_clock::now() - std::chrono::hours(1));
    ASSERT_TRUE(materialised.ok()) << materialised.message();
    const std::string spool = root + "/spool";
    const cli::SpoolFlushReport boot = cli::FlushSpool(
        spool, *client_, std::chrono::milliseconds(0), Clock::now() + std::chrono::seconds(30));
    EXPECT_TRUE(boot.local_error.empty()) << boot.local_error;
    EXPECT_TRUE(boot.stop_status.ok()) << boot.stop_status.ToString();
    f->replays += static_cast<int>(boot.replayed);

    const std::string what = "run " + std::to_string(run) + " (cut after op " +
                             std::to_string(options.cut_after_ops) + ", seed " +
                             std::to_string(seed) + "): ";
    std::map<std::string, int> stored = PointsByRequestId(session->name());
    std::set<std::string> rejected;
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(spool + "/rejected", ec)) {
      const std::string name = e.path().filename().string();
      if (e.path().extension() == ".json") rejected.insert(name);
    }
    for (int b = 0; b < kBatches; ++b) {
      const auto fate = appended[static_cast<size_t>(b)];
      const std::string id = Batch(session->name(), run, b).request_id();
      int copies = 0;
      if (b == kBadBatch) {
        for (const auto& name : rejected) {
          if (name.find(id + ".json") != std::string::npos) ++copies;
        }
      } else {
        const int points = stored.count(id) ? stored[id] : 0;
        stored.erase(id);
        if (points % kPointsPerBatch != 0) f->Note(what + id + ": " + std::to_string(points));
        copies = points / kPointsPerBatch;
      }
      if (fate == Appended::kDone) ++f->batches_checked;
      if (fate == Appended::kDone && copies == 0) {
        ++f->lost;
        f->Note(what + id + " was spooled and is lost");
      }
      if (copies > 1) {
        ++f->twice;
        f->Note(what + id + " arrived " + std::to_string(copies) + " times");
      }
      if (fate == Appended::kNotTried && copies > 0) {
        ++f->unexpected;
        f->Note(what + id + " arrived but was never spooled");
      }
    }
    for (const auto& [id, points] : stored) {
      ++f->unexpected;
      f->Note(what + "unknown request id " + id + " (" + std::to_string(points) + " points)");
    }
    for (const auto& e : fs::directory_iterator(spool, ec)) {
      const std::string name = e.path().filename().string();
      if (name == ".lock" || name == "rejected") continue;
      ++f->left_behind;
      f->Note(what + "left behind: " + name);
    }
    if (!HasFailure()) fs::remove_all(root, ec);
  }

  // The script once without a cut: how many operations it does.
  int64_t ScriptOps() {
    auto session = client_->CreateSession("cells/c1", v1::Session());
    EXPECT_TRUE(session.ok());
    SimSpoolFs sim(kSimRoot, {});
    RunScript(sim, session.ok() ? session->name() : "", 0);
    return sim.ops();
  }

  // Every cut point 0..ops (cut after the last operation: the power goes
  // when the script is done), `seeds` seeds each.
  Findings Sweep(SimSpoolFs::Options options, int seeds, int first_run) {
    const int64_t ops = ScriptOps();
    EXPECT_GT(ops, 50);  // the script is long enough to be interesting
    Findings f;
    int run = first_run;
    for (int64_t cut = 0; cut <= ops; ++cut) {
      for (int s = 0; s < seeds; ++s) {
        options.cut_after_ops = cut;
        RunOnce(options, static_cast<uint64_t>(cut * 7919 + s), ++run, &f);
        if (HasFatalFailure()) return f;
      }
    }
    std::cout << "ops in the script " << ops << ", runs " << f.runs << " (" << f.cuts_mid_script
              << " cut mid-script), batches checked " << f.batches_checked
              << ", replays after a cut " << f.replays << ", lost " << f.lost << ", twice "
              << f.twice << ", unexpected " << f.unexpected << ", left behind " << f.left_behind
              << std::endl;
    for (const auto& note : f.notes) std::cout << "  " << note << std::endl;
    RecordProperty("runs", f.runs);
    RecordProperty("batches_checked", f.batches_checked);
    RecordProperty("lost", f.lost);
    return f;
  }

  std::unique_ptr<client::Client> client_;
};

TEST_F(SpoolPowerCut, APowerCutAnywhereNeitherLosesNorDuplicatesABatch) {
  const Findings f = Sweep({}, 3, 0);
  EXPECT_GT(f.runs, 150);
  EXPECT_GT(f.replays, 0);  // some cuts fell between the server's answer and the removal
  EXPECT_EQ(f.lost, 0);
  EXPECT_EQ(f.twice, 0);
  EXPECT_EQ(f.unexpected, 0);
  EXPECT_EQ(f.left_behind, 0);
}

// Without the fsync of the entry file its name may survive a cut while its
// content does not: the boot finds a torn entry and the batch is gone.
TEST_F(SpoolPowerCut, WithoutFsyncOfTheFileTheTestFindsLostBatches) {
  SimSpoolFs::Options broken;
  broken.fsync_file_is_noop = true;
  const Findings f = Sweep(broken, 1, 100000);
  EXPECT_GT(f.lost, 0);
}

// Without the fsync of the folder an entry's name (or the spool folder
// itself) may vanish at a cut after its append returned.
TEST_F(SpoolPowerCut, WithoutFsyncOfTheFolderTheTestFindsLostBatches) {
  SimSpoolFs::Options broken;
  broken.fsync_dir_is_noop = true;
  const Findings f = Sweep(broken, 1, 200000);
  EXPECT_GT(f.lost, 0);
}

}  // namespace
}  // namespace handclasp
