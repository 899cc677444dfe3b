// Concurrent activations and rejections keep the activation log a chain and
// never leave a rejected version active (hostile_fixture.h).
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <map>
#include <random>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "tests/e2e/hostile_fixture.h"

namespace handclasp::hostile {
namespace {

// --- concurrent activations ----------------------------------------------------------------

struct Outcome {
  int64_t version = 0;
  bool activate = true;
  StatusCode code = StatusCode::kOk;
  std::string message;
  std::string reason;
};

// Checks the cell's activation log as a chain and returns it: sequences 1..n,
// each event's previous_version the version of the event before.
std::vector<v1::ActivationEvent> ExpectChain(const std::vector<v1::ActivationEvent>& events) {
  for (size_t i = 0; i < events.size(); ++i) {
    EXPECT_EQ(events[i].sequence(), static_cast<int64_t>(i) + 1);
    EXPECT_EQ(events[i].previous_version(), i == 0 ? 0 : events[i - 1].version())
        << "event " << i + 1 << " (version " << events[i].version() << ")";
    EXPECT_NE(events[i].version(), events[i].previous_version()) << "event " << i + 1;
  }
  return events;
}

TEST_F(HostileTest, ConcurrentActivationsKeepTheLogAChain) {
  // v5..v8 besides the seeded v1..v4 (v2 ACTIVE, v4 REJECTED).
  for (int i = 0; i < 4; ++i) {
    v1::SolveSessionRequest r;
    r.set_name(s1_);
    ASSERT_TRUE(client_->SolveSession(r).ok());
  }
  const std::string masked_before = Snapshot(/*mask_states=*/true);
  constexpr int kThreads = 8;
  constexpr int kRounds = 3;
  std::vector<std::vector<Outcome>> outcomes(kThreads);
  std::atomic<int> ready{0};
  std::vector<std::thread> threads;
  threads.reserve(kThreads);
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      ConnectionOptions options = client_->options();
      options.actor = "thread-" + std::to_string(t);
      Client client(options);
      std::vector<int64_t> versions = {1, 2, 3, 4, 5, 6, 7, 8};
      std::mt19937 rng(t);
      // All threads start together, for as much overlap as possible.
      ++ready;
      while (ready.load() < kThreads) std::this_thread::yield();
      for (int round = 0; round < kRounds; ++round) {
        std::shuffle(versions.begin(), versions.end(), rng);
        for (int64_t v : versions) {
          Outcome o;
          o.version = v;
          o.reason =
              "t" + std::to_string(t) + " r" + std::to_string(round) + " v" + std::to_string(v);
          auto r =
              client.ActivateCalibration("cells/c1/calibrations/" + std::to_string(v), o.reason);
          o.code = r.status().code();
          o.message = r.status().message();
          outcomes[t].push_back(o);
        }
      }
    });
  }
  for (auto& t : threads) t.join();

  std::multiset<std::string> ok_reasons;
  for (const auto& per_thread : outcomes) {
    for (const Outcome& o : per_thread) {
      if (o.version == 4) {
        EXPECT_EQ(handclasp::StatusCodeName(o.code), std::string("FAILED_PRECONDITION"))
            << o.reason << ": " << o.message;
      } else {
        EXPECT_TRUE(o.code == StatusCode::kOk || o.code == StatusCode::kAlreadyExists)
            << o.reason << ": " << handclasp::StatusCodeName(o.code) << " " << o.message;
      }
      if (o.code == StatusCode::kOk) ok_reasons.insert(o.reason);
    }
  }
  const int expected_events = 2 + static_cast<int>(ok_reasons.size());
  const auto events =
      ExpectChain(ReadEvents("cells/c1", expected_events, std::chrono::milliseconds(500)));
  ASSERT_EQ(static_cast<int>(events.size()), expected_events)
      << "one event per OK activation, and no other";
  std::multiset<std::string> logged_reasons;
  std::set<int64_t> activated;
  for (size_t i = 0; i < events.size(); ++i) {
    if (i >= 2) logged_reasons.insert(events[i].reason());
    activated.insert(events[i].version());
    EXPECT_NE(events[i].version(), 4) << "a REJECTED version was activated";
  }
  EXPECT_EQ(logged_reasons, ok_reasons);
  // One audit event per activation that happened, none for the refused ones.
  EXPECT_EQ(CountAudit("cells/c1", "ActivateCalibration"), expected_events);
  auto active = client_->GetCalibration("cells/c1/calibrations/active");
  ASSERT_TRUE(active.ok());
  EXPECT_EQ(active->version(), events.back().version());
  v1::ListCalibrationsRequest list;
  list.set_parent("cells/c1");
  auto all = client_->ListCalibrations(list);
  ASSERT_TRUE(all.ok());
  for (const auto& c : all->calibrations()) {
    const v1::CalibrationState want = c.version() == events.back().version() ? v1::ACTIVE
                                      : c.version() == 4                     ? v1::REJECTED
                                      : activated.count(c.version())         ? v1::SUPERSEDED
                                                                             : v1::CANDIDATE;
    EXPECT_EQ(c.state(), want) << c.name();
  }
  // Nothing but the states changed.
  const std::string masked_after = Snapshot(/*mask_states=*/true);
  EXPECT_TRUE(masked_after == masked_before) << FirstDifference(masked_before, masked_after);
  ExpectServing("after concurrent activations");
  events_["cells/c1"] = expected_events;
  before_ = Snapshot();
}

TEST_F(HostileTest, ConcurrentActivateAndRejectNeverLeaveARejectedVersionActive) {
  // Eight new candidates, v5..v12, fought over by activators and rejecters.
  for (int i = 0; i < 8; ++i) {
    v1::SolveSessionRequest r;
    r.set_name(s1_);
    ASSERT_TRUE(client_->SolveSession(r).ok());
  }
  const std::string masked_before = Snapshot(/*mask_states=*/true);
  constexpr int kThreads = 8;
  std::vector<std::vector<Outcome>> outcomes(kThreads);
  std::atomic<int> ready{0};
  std::vector<std::thread> threads;
  threads.reserve(kThreads);
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      Client client(client_->options());
      std::vector<int64_t> versions = {5, 6, 7, 8, 9, 10, 11, 12};
      std::mt19937 rng(100 + t);
      ++ready;
      while (ready.load() < kThreads) std::this_thread::yield();
      for (int round = 0; round < 2; ++round) {
        std::shuffle(versions.begin(), versions.end(), rng);
        for (int64_t v : versions) {
          Outcome o;
          o.version = v;
          o.activate = t % 2 == 0;
          o.reason =
              "t" + std::to_string(t) + " r" + std::to_string(round) + " v" + std::to_string(v);
          const std::string name = "cells/c1/calibrations/" + std::to_string(v);
          auto r = o.activate ? client.ActivateCalibration(name, o.reason)
                              : client.RejectCalibration(name, o.reason);
          o.code = r.status().code();
          o.message = r.status().message();
          outcomes[t].push_back(o);
        }
      }
    });
  }
  for (auto& t : threads) t.join();

  int activations = 0;
  std::map<int64_t, int> rejections;
  for (const auto& per_thread : outcomes) {
    for (const Outcome& o : per_thread) {
      // Activate: OK, already ACTIVE, or REJECTED. Reject: OK, already
      // REJECTED, or it is the ACTIVE one.
      EXPECT_TRUE(o.code == StatusCode::kOk || o.code == StatusCode::kAlreadyExists ||
                  o.code == StatusCode::kFailedPrecondition)
          << (o.activate ? "activate " : "reject ") << o.reason << ": "
          << handclasp::StatusCodeName(o.code) << " " << o.message;
      if (o.code != StatusCode::kOk) continue;
      if (o.activate) ++activations;
      if (!o.activate) ++rejections[o.version];
    }
  }
  for (const auto& [version, n] : rejections)
    EXPECT_EQ(n, 1) << "v" << version << " rejected twice";

  const int expected_events = 2 + activations;
  EXPECT_EQ(CountAudit("cells/c1", "ActivateCalibration"), expected_events);
  EXPECT_EQ(CountAudit("cells/c1", "RejectCalibration"), 1 + static_cast<int>(rejections.size()));
  const auto events =
      ExpectChain(ReadEvents("cells/c1", expected_events, std::chrono::milliseconds(500)));
  ASSERT_EQ(static_cast<int>(events.size()), expected_events);
  v1::ListCalibrationsRequest list;
  list.set_parent("cells/c1");
  auto all = client_->ListCalibrations(list);
  ASSERT_TRUE(all.ok());
  std::map<int64_t, v1::Calibration> by_version;
  for (const auto& c : all->calibrations()) by_version[c.version()] = c;
  for (int64_t v = 5; v <= 12; ++v) {
    EXPECT_EQ(by_version[v].state() == v1::REJECTED, rejections.count(v) == 1) << "v" << v;
  }
  // No activation after a rejection, and the active version is not rejected.
  for (const auto& e : events) {
    const v1::Calibration& c = by_version[e.version()];
    if (c.state() != v1::REJECTED) continue;
    const auto& at = c.rejection().reject_time();
    EXPECT_TRUE(e.event_time().seconds() < at.seconds() ||
                (e.event_time().seconds() == at.seconds() && e.event_time().nanos() <= at.nanos()))
        << "v" << e.version() << " was activated after it was rejected";
  }
  const int64_t active_version = events.back().version();
  EXPECT_EQ(by_version[active_version].state(), v1::ACTIVE);
  auto active = client_->GetCalibration("cells/c1/calibrations/active");
  ASSERT_TRUE(active.ok());
  EXPECT_EQ(active->version(), active_version);
  const std::string masked_after = Snapshot(/*mask_states=*/true);
  EXPECT_TRUE(masked_after == masked_before) << FirstDifference(masked_before, masked_after);
  ExpectServing("after concurrent activations and rejections");
  events_["cells/c1"] = expected_events;
  before_ = Snapshot();
}

}  // namespace
}  // namespace handclasp::hostile
