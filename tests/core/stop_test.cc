// Problem::stop: a solve polls the caller's check between and inside its
// steps, and once the check answers non-OK returns that status unchanged
// and no solution.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <ostream>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "core/estimator.h"
#include "core/rotation.h"
#include "core/stop_poller.h"
#include "test_util.h"

namespace handclasp {
namespace {

using testing::Uniform;

// n noisy points of a known pose for `model`, with a few gross errors so
// that the robust estimator iterates.
Problem NoisyProblem(const char* model_name, int n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  const Model model = *ParseModel(model_name);
  Eigen::Matrix3d r = Eigen::Matrix3d::Identity();
  switch (model.family.kind) {
    case FamilyKind::kAboutZ:
      r = Rz(0.7) * model.family.AboutZOffset();
      break;
    case FamilyKind::kKnownTilt: {
      const double angles[2] = {0.7, -0.4};
      r = model.family.Rotation(angles);
      break;
    }
    case FamilyKind::kFree:
      r = testing::RandomRotation(rng);
      break;
  }
  const Eigen::Vector3d t(1300, -100, 1400);
  PointPairs points = testing::ExactPoints(rng, n, r, t);
  std::normal_distribution<double> noise(0, 0.3);
  for (size_t i = 0; i < points.size(); ++i) {
    for (int k = 0; k < 3; ++k) points[i].b1_p_mm[k] += noise(rng);
    if (i % 50 == 7) points[i].b1_p_mm.x() += 40;  // gross errors
  }
  return Problem{points, model};
}

// A check that answers OK `allowed` times, then `stop_with` for ever.
StopCheck FlipsAfter(int allowed, const Status& stop_with, const std::shared_ptr<int>& calls) {
  return [allowed, stop_with, calls] { return (*calls)++ < allowed ? Status::Ok() : stop_with; };
}

struct Case {
  const char* model;
  EstimatorKind kind;
};

void PrintTo(const Case& c, std::ostream* os) { *os << c.model << " " << EstimatorName(c.kind); }

class StopPolling : public ::testing::TestWithParam<Case> {};

// For every K below the number of polls of the full solve, a check that flips
// after K polls makes the solve return its status, in whichever step the K-th
// poll falls; from K = that number on it does not stop the solve.
TEST_P(StopPolling, FlipAfterKPollsReturnsThatStatus) {
  const Case c = GetParam();
  Problem problem = NoisyProblem(c.model, 400, 31);
  auto calls = std::make_shared<int>(0);
  problem.stop = FlipsAfter(1 << 30, Status::Ok(), calls);
  const auto full = Solve(problem, c.kind);
  ASSERT_TRUE(full.ok()) << full.status().message();
  const int polls = *calls;
  ASSERT_GE(polls, 4) << "a solve polls at least between its steps";

  const Status cancelled(StatusCode::kCancelled, "the client cancelled the call");
  for (int k = 0; k < polls; k += 1 + k / 4) {
    *calls = 0;
    problem.stop = FlipsAfter(k, cancelled, calls);
    const auto stopped = Solve(problem, c.kind);
    ASSERT_FALSE(stopped.ok()) << "K = " << k << " of " << polls;
    EXPECT_EQ(stopped.status().code(), StatusCode::kCancelled) << "K = " << k;
    EXPECT_EQ(stopped.status().message(), cancelled.message()) << "K = " << k;
    // It stopped at the first non-OK answer: one more call, not more.
    EXPECT_EQ(*calls, k + 1) << "K = " << k;
  }
  *calls = 0;
  problem.stop = FlipsAfter(polls, cancelled, calls);
  const auto again = Solve(problem, c.kind);
  ASSERT_TRUE(again.ok()) << again.status().message();
  EXPECT_EQ(again->b1_t_b2_mm, full->b1_t_b2_mm);  // polling changes nothing
}

INSTANTIATE_TEST_SUITE_P(Estimators, StopPolling,
                         ::testing::Values(Case{"floor:floor", EstimatorKind::kAuto},
                                           Case{"floor:wall", EstimatorKind::kAuto},
                                           Case{"floor:wall", EstimatorKind::kOptimal},
                                           Case{"floor:ceiling", EstimatorKind::kRobust},
                                           Case{"general", EstimatorKind::kAuto},
                                           Case{"floor:wall", EstimatorKind::kPaper}),
                         [](const auto& param_info) {
                           std::string name = std::string(param_info.param.model) + "_" +
                                              std::string(EstimatorName(param_info.param.kind));
                           for (char& ch : name) {
                             if (ch == ':') ch = '_';
                           }
                           return name;
                         });

// The tilt prior's Ceres fit (large and small sets) polls too.
TEST(StopPolling, TiltPriorStops) {
  for (const int n : {300, 3000}) {
    Problem problem = NoisyProblem("floor:wall", n, 32);
    problem.options.tilt_sigma_deg = 0.2;
    auto calls = std::make_shared<int>(0);
    problem.stop = FlipsAfter(1 << 30, Status::Ok(), calls);
    ASSERT_TRUE(Solve(problem, EstimatorKind::kOptimal).ok());
    const int polls = *calls;
    const Status late(StatusCode::kDeadlineExceeded, "deadline");
    for (int k = 0; k < polls; ++k) {
      *calls = 0;
      problem.stop = FlipsAfter(k, late, calls);
      const auto s = Solve(problem, EstimatorKind::kOptimal);
      ASSERT_FALSE(s.ok()) << n << " points, K = " << k;
      EXPECT_EQ(s.status().code(), StatusCode::kDeadlineExceeded);
    }
  }
}

// A flag set by another thread while a large solve runs (as a server sets it
// at the deadline): the solve returns DEADLINE_EXCEEDED, and polls while it
// works, not only at its end.
TEST(StopPolling, FlagSetDuringALargeSolve) {
  Problem problem = NoisyProblem("floor:wall", 50000, 33);
  std::atomic<bool> expired{false};
  std::atomic<int> polls{0};
  problem.stop = [&]() -> Status {
    ++polls;
    return expired ? Status(StatusCode::kDeadlineExceeded, "the deadline passed") : Status::Ok();
  };
  std::thread timer([&] {
    // The solve is under way once it polled; a solve that never polls gets
    // its flag after 2 s and then fails below, instead of hanging the test.
    const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(2);
    while (polls < 3 && std::chrono::steady_clock::now() < give_up) std::this_thread::yield();
    expired = true;
  });
  const auto s = Solve(problem, EstimatorKind::kAuto);
  timer.join();
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), StatusCode::kDeadlineExceeded);
  EXPECT_EQ(s.status().message(), "the deadline passed");
}

// Polling is cheap: a 100,000-point auto solve calls the check often enough
// to stop quickly (every StopPoller::kItemsPerPoll items of work, tens of
// times per solve or more) but far less than once per point.
TEST(StopPolling, PollsScaleWithTheWorkNotThePoints) {
  Problem problem = NoisyProblem("floor:floor", 100000, 34);
  int polls = 0;
  problem.stop = [&polls] {
    ++polls;
    return Status::Ok();
  };
  const auto s = Solve(problem, EstimatorKind::kAuto);
  ASSERT_TRUE(s.ok()) << s.status().message();
  EXPECT_GE(polls, 50);
  EXPECT_LE(polls, 100000 / 20);
}

TEST(StopPoller, StaysStoppedAndCountsItems) {
  int calls = 0;
  StopPoller stop(
      [&calls] { return ++calls >= 2 ? Status(StatusCode::kCancelled, "stop") : Status::Ok(); });
  EXPECT_TRUE(stop.Tick(StopPoller::kItemsPerPoll - 1).ok());
  EXPECT_EQ(calls, 0);  // not yet a poll's worth of work
  EXPECT_TRUE(stop.Tick(1).ok());
  EXPECT_EQ(calls, 1);
  EXPECT_EQ(stop.Poll().code(), StatusCode::kCancelled);
  EXPECT_EQ(stop.Poll().code(), StatusCode::kCancelled);  // sticky, not asked again
  EXPECT_EQ(calls, 2);
  EXPECT_TRUE(StopPoller().Poll().ok());  // no check: never stops
}

}  // namespace
}  // namespace handclasp
