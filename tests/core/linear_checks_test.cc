// The linear-time point checks against the pairwise versions they replace.
//
// The pairwise versions are written out here as they were in core/ before
// (every pair compared): the distinct-position count and first coincident
// pair of validation.cc, the duplicate pair list of diagnostics.cc, and the
// SVD rank tests. On small sets built to hit every case (exact repeats,
// triples, chains of positions 0.3 mm apart, pairs just inside and just
// outside the tolerance, positions on hash-cell boundaries, one robot-1
// position with many robot-2 positions) the linear versions must give the
// same answers.
#include <gtest/gtest.h>

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "core/diagnostics.h"
#include "core/estimator.h"
#include "core/position_groups.h"
#include "core/rotation.h"
#include "core/tolerances.h"
#include "core/validation.h"
#include "test_util.h"

namespace handclasp {
namespace {

using testing::Uniform;

// --- the pairwise references ------------------------------------------------

bool Within(const PointPair& a, const PointPair& b, double tol_mm) {
  return (a.b1_p_mm - b.b1_p_mm).norm() < tol_mm && (a.b2_p_mm - b.b2_p_mm).norm() < tol_mm;
}

// Leader clustering as validation.cc's CountDistinct did it: every leader
// compared with every later point.
std::vector<int> PairwiseLeaders(const PointPairs& points, double tol_mm) {
  std::vector<int> leader(points.size(), -1);
  for (size_t i = 0; i < points.size(); ++i) {
    if (leader[i] >= 0) continue;
    leader[i] = static_cast<int>(i);
    for (size_t j = i + 1; j < points.size(); ++j) {
      if (leader[j] < 0 && Within(points[i], points[j], tol_mm)) leader[j] = static_cast<int>(i);
    }
  }
  return leader;
}

// The old count and first pair (validation.cc before).
int PairwiseDistinct(const PointPairs& points, std::vector<int>* first_pair) {
  std::vector<bool> duplicate(points.size(), false);
  int distinct = 0;
  for (size_t i = 0; i < points.size(); ++i) {
    if (duplicate[i]) continue;
    ++distinct;
    for (size_t j = i + 1; j < points.size(); ++j) {
      if (!duplicate[j] && Within(points[i], points[j], tol::kCoincident_mm)) {
        duplicate[j] = true;
        if (first_pair->empty()) *first_pair = {static_cast<int>(i), static_cast<int>(j)};
      }
    }
  }
  return distinct;
}

// The old duplicate list (diagnostics.cc before): every pair.
std::vector<std::pair<int, int>> PairwiseDuplicatePairs(const PointPairs& points) {
  std::vector<std::pair<int, int>> pairs;
  for (size_t i = 0; i < points.size(); ++i) {
    for (size_t j = i + 1; j < points.size(); ++j) {
      if (Within(points[i], points[j], tol::kDuplicate_mm)) {
        pairs.emplace_back(static_cast<int>(i), static_cast<int>(j));
      }
    }
  }
  return pairs;
}

// The old rank tests: singular values of the centred n x 3 spread.
Eigen::Vector3d PairwiseSpread(const PointPairs& points, bool robot1) {
  Eigen::MatrixX3d x(points.size(), 3);
  for (size_t i = 0; i < points.size(); ++i) {
    x.row(i) = (robot1 ? points[i].b1_p_mm : points[i].b2_p_mm).transpose();
  }
  x.rowwise() -= x.colwise().mean();
  Eigen::Vector3d s = Eigen::Vector3d::Zero();
  const Eigen::JacobiSVD<Eigen::MatrixX3d> svd(x);
  s.head(svd.singularValues().size()) = svd.singularValues();
  return s;
}

// --- sets that hit every case --------------------------------------------

const Eigen::Matrix3d kR = Rz(0.7) * Ry(kPi / 2) * Rz(-0.4);
const Eigen::Vector3d kT(1300, -100, 1400);

PointPair Exact(const Eigen::Vector3d& b1_p) { return {b1_p, kR.transpose() * (b1_p - kT)}; }

Eigen::Vector3d RandomDirection(std::mt19937_64& rng) {
  std::normal_distribution<double> g(0, 1);
  return Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
}

// A small set of distinct positions, then repeats of some of them at
// distances around `tol_mm` (in both frames, or only in one), chains, and
// positions on the 2 tol hash-cell boundaries.
PointPairs TrickySet(std::mt19937_64& rng, double tol_mm, int base) {
  PointPairs points;
  for (int i = 0; i < base; ++i) {
    points.push_back(
        Exact({Uniform(rng, 200, 1400), Uniform(rng, -600, 600), Uniform(rng, 200, 1000)}));
  }
  const int extra = 3 * base;
  for (int e = 0; e < extra; ++e) {
    const PointPair& of = points[std::uniform_int_distribution<size_t>(0, points.size() - 1)(rng)];
    PointPair p = of;
    switch (e % 7) {
      case 0:  // exact repeat
        break;
      case 1:  // just inside the tolerance in both frames
        p.b1_p_mm += 0.999 * tol_mm * RandomDirection(rng);
        p.b2_p_mm += 0.999 * tol_mm * RandomDirection(rng);
        break;
      case 2:  // just outside in robot 1's frame only
        p.b1_p_mm += 1.001 * tol_mm * RandomDirection(rng);
        break;
      case 3:  // just outside in robot 2's frame only
        p.b2_p_mm += 1.001 * tol_mm * RandomDirection(rng);
        break;
      case 4:  // a chain step: 0.6 tol from the last point, in both frames
        p = points.back();
        p.b1_p_mm += 0.6 * tol_mm * Eigen::Vector3d::UnitX();
        p.b2_p_mm += 0.6 * tol_mm * Eigen::Vector3d::UnitY();
        break;
      case 5: {  // on a hash-cell boundary, and a repeat across it
        const double cell = 2 * tol_mm;
        p.b1_p_mm = (p.b1_p_mm / cell).array().round().matrix() * cell;
        points.push_back(p);
        p.b1_p_mm.x() -= 0.5 * tol_mm;
        break;
      }
      case 6:  // the same robot-1 position, another robot-2 position
        p.b2_p_mm += Eigen::Vector3d(Uniform(rng, -300, 300), Uniform(rng, -300, 300), 0);
        break;
    }
    points.push_back(p);
  }
  std::shuffle(points.begin(), points.end(), rng);
  return points;
}

StopPoller never;

TEST(LinearChecks, GroupsAreThePairwiseLeaderClustering) {
  std::mt19937_64 rng(21);
  for (const double tol_mm : {tol::kCoincident_mm, tol::kDuplicate_mm, 5.0}) {
    for (int trial = 0; trial < 200; ++trial) {
      const PointPairs points = TrickySet(rng, tol_mm, 2 + trial % 12);
      const auto groups = GroupPositions(points, tol_mm, never);
      ASSERT_TRUE(groups.ok());
      const std::vector<int> expected = PairwiseLeaders(points, tol_mm);
      ASSERT_EQ(groups->leader, expected) << "tol " << tol_mm << " trial " << trial;
      int leaders = 0;
      for (size_t i = 0; i < expected.size(); ++i) leaders += expected[i] == static_cast<int>(i);
      EXPECT_EQ(groups->groups, leaders);
    }
  }
}

// A robot-1 position pushed with many robot-2 positions (a stuck reading),
// and one position pushed many times: the hash keys on both frames, so
// neither makes the grouping compare every pair; the answers stay exact.
TEST(LinearChecks, DegenerateLayoutsGroupExactly) {
  std::mt19937_64 rng(22);
  PointPairs stuck;
  for (int i = 0; i < 3000; ++i) {
    stuck.push_back({Eigen::Vector3d(500, 0, 500),
                     Eigen::Vector3d(Uniform(rng, -500, 500), Uniform(rng, -500, 500), 100)});
  }
  auto groups = GroupPositions(stuck, tol::kDuplicate_mm, never);
  ASSERT_TRUE(groups.ok());
  EXPECT_EQ(groups->leader, PairwiseLeaders(stuck, tol::kDuplicate_mm));

  const PointPairs same(20000, Exact({500, 0, 500}));
  groups = GroupPositions(same, tol::kDuplicate_mm, never);
  ASSERT_TRUE(groups.ok());
  EXPECT_EQ(groups->groups, 1);
  EXPECT_EQ(groups->repeated_points(), 19999);
}

// Validation's distinct count and its message: the same as the pairwise
// count (a few distinct positions, each repeated, incl. repeats 0.999e-3 mm
// apart and positions 1.001e-3 mm apart).
TEST(LinearChecks, DistinctCountAndMessageAsPairwise) {
  std::mt19937_64 rng(23);
  int refused = 0;
  for (int trial = 0; trial < 300; ++trial) {
    const int base = 1 + trial % 3;  // 1..3 distinct positions: some sets refused
    PointPairs points = TrickySet(rng, tol::kCoincident_mm, base);
    for (const char* name : {"floor:floor", "floor:wall", "general"}) {
      const Model model = *ParseModel(name);
      const int need = MinimumPoints(model.family);
      std::vector<int> pair;
      const int distinct = PairwiseDistinct(points, &pair);
      const Status s = ValidateForFamily(points, model.family);
      if (distinct >= need) {
        EXPECT_NE(s.kind(), ErrorKind::kCoincidentPoints) << s.message();
        continue;
      }
      ++refused;
      ASSERT_EQ(s.kind(), ErrorKind::kCoincidentPoints) << name << ": " << s.message();
      const std::string expected = "only " + std::to_string(distinct) +
                                   " distinct handclasp position" + (distinct == 1 ? "" : "s") +
                                   " among " + std::to_string(points.size()) + " points (points " +
                                   std::to_string(pair[0] + 1) + " and " +
                                   std::to_string(pair[1] + 1) + " coincide";
      EXPECT_EQ(s.message().rfind(expected, 0), 0u) << s.message() << "\nexpected: " << expected;
    }
  }
  EXPECT_GT(refused, 100);  // the comparison covered the refusals
}

// The rank tests (collinear, vertical line, coplanar) decide as the SVD of
// the n x 3 spread does, also within a factor 10 of the 1e-9 threshold.
TEST(LinearChecks, RankTestsAsTheSvd) {
  std::mt19937_64 rng(24);
  int degenerate = 0, fine = 0;
  for (int trial = 0; trial < 400; ++trial) {
    const double off = std::pow(10.0, Uniform(rng, -13, -4));  // relative offset off the line
    const Eigen::Vector3d dir = trial % 4 == 0 ? Eigen::Vector3d::UnitZ() : RandomDirection(rng);
    const Eigen::Vector3d normal = dir.cross(RandomDirection(rng)).normalized();
    PointPairs points;
    const int n = 3 + trial % 40;
    for (int i = 0; i < n; ++i) {
      const double along = Uniform(rng, -800, 800);
      const Eigen::Vector3d b1 =
          Eigen::Vector3d(800, 0, 600) + along * dir + (i % 2 ? 1 : -1) * off * 800 * normal;
      points.push_back(Exact(b1));
    }
    for (const char* name : {"floor:floor", "floor:wall", "general"}) {
      const Model model = *ParseModel(name);
      bool expected_degenerate = false;
      for (const bool robot1 : {true, false}) {
        if (model.family.kind == FamilyKind::kAboutZ) {
          Eigen::MatrixX3d x(points.size(), 3);
          for (size_t i = 0; i < points.size(); ++i) {
            x.row(i) = (robot1 ? points[i].b1_p_mm : points[i].b2_p_mm).transpose();
          }
          x.rowwise() -= x.colwise().mean();
          expected_degenerate |= x.leftCols<2>().norm() <= tol::kRelativeRank * x.norm();
        } else {
          const Eigen::Vector3d s = PairwiseSpread(points, robot1);
          expected_degenerate |= s[1] <= tol::kRelativeRank * s[0];
        }
      }
      const Status s = ValidateForFamily(points, model.family);
      EXPECT_EQ(s.kind() == ErrorKind::kDegenerateGeometry, expected_degenerate)
          << name << " offset " << off << ": " << s.message();
      (expected_degenerate ? degenerate : fine) += 1;
    }
    // The paper's plane test.
    PointPairs plane = points;
    plane.push_back(Exact(Eigen::Vector3d(800, 0, 600) + 500 * normal.cross(dir)));
    const Eigen::Vector3d s2 = PairwiseSpread(plane, false);
    const Status s = ValidateForLinearFit(plane);
    EXPECT_EQ(s.kind() == ErrorKind::kDegenerateGeometry, s2[2] <= tol::kRelativeRank * s2[0])
        << "plane offset " << off << ": " << s.message();
  }
  EXPECT_GT(degenerate, 100);
  EXPECT_GT(fine, 100);
}

// The diagnostics report repeats with counts and the first pairs; on sets of
// isolated double pushes those pairs are the old pairwise list itself, and
// in general every example is a pair the old list had.
TEST(LinearChecks, DuplicatesReportedWithCounts) {
  std::mt19937_64 rng(25);
  const Model model = *ParseModel("floor:wall");
  for (int trial = 0; trial < 100; ++trial) {
    const PointPairs points = TrickySet(rng, tol::kDuplicate_mm, 6 + trial % 10);
    auto s = Solve(Problem{points, model}, EstimatorKind::kOptimal);
    ASSERT_TRUE(s.ok()) << s.status().message();
    const Diagnostics& d = s->diagnostics;
    const std::vector<int> leader = PairwiseLeaders(points, tol::kDuplicate_mm);
    std::vector<std::pair<int, int>> expected;
    int repeats = 0;
    std::vector<int> positions;
    for (size_t j = 0; j < leader.size(); ++j) {
      if (leader[j] == static_cast<int>(j)) continue;
      ++repeats;
      positions.push_back(leader[j]);
      if (expected.size() < static_cast<size_t>(tol::kMaxDuplicateExamples)) {
        expected.emplace_back(leader[j], static_cast<int>(j));
      }
    }
    std::sort(positions.begin(), positions.end());
    positions.erase(std::unique(positions.begin(), positions.end()), positions.end());
    EXPECT_EQ(d.duplicate_count, repeats);
    EXPECT_EQ(d.duplicate_positions, static_cast<int>(positions.size()));
    EXPECT_EQ(d.duplicate_points, expected);
    const auto all_pairs = PairwiseDuplicatePairs(points);
    for (const auto& p : d.duplicate_points) {
      EXPECT_NE(std::find(all_pairs.begin(), all_pairs.end(), p), all_pairs.end());
    }
    EXPECT_EQ(d.duplicate_count > 0, !all_pairs.empty());
    const bool warned = std::any_of(s->warnings.begin(), s->warnings.end(), [](const auto& w) {
      return w.find("repeat an earlier position") != std::string::npos ||
             w.find("repeats an earlier position") != std::string::npos;
    });
    EXPECT_EQ(warned, repeats > 0);
  }

  // Isolated double pushes: the examples are the old list, and it is counted.
  std::mt19937_64 rng2(26);
  PointPairs points;
  for (int i = 0; i < 30; ++i) {
    points.push_back(
        Exact({Uniform(rng2, 200, 1400), Uniform(rng2, -600, 600), Uniform(rng2, 200, 1000)}));
  }
  for (const int i : {3, 11, 17, 29}) points.push_back(points[i]);
  auto s = Solve(Problem{points, model}, EstimatorKind::kOptimal);
  ASSERT_TRUE(s.ok());
  EXPECT_EQ(s->diagnostics.duplicate_points, PairwiseDuplicatePairs(points));
  EXPECT_EQ(s->diagnostics.duplicate_count, 4);
  EXPECT_EQ(s->diagnostics.duplicate_positions, 4);
}

// 5000 pushes of 4 positions: the report is counts and at most 10 pairs (the
// old list had 3.1 million pairs).
TEST(LinearChecks, ManyRepeatsGiveBoundedExamples) {
  PointPairs points;
  const std::vector<Eigen::Vector3d> corners = {
      {200, -500, 300}, {1400, -400, 350}, {700, 600, 900}, {900, 0, 200}};
  for (int i = 0; i < 5000; ++i) points.push_back(Exact(corners[i % 4]));
  auto s = Solve(Problem{points, *ParseModel("general")}, EstimatorKind::kOptimal);
  ASSERT_TRUE(s.ok()) << s.status().message();
  EXPECT_EQ(s->diagnostics.duplicate_count, 4996);
  EXPECT_EQ(s->diagnostics.duplicate_positions, 4);
  EXPECT_EQ(s->diagnostics.duplicate_points.size(),
            static_cast<size_t>(tol::kMaxDuplicateExamples));
  EXPECT_EQ(s->diagnostics.duplicate_points.front(), std::make_pair(0, 4));
  const auto w = std::find_if(s->warnings.begin(), s->warnings.end(), [](const auto& text) {
    return text.find("4996 points repeat an earlier position") != std::string::npos;
  });
  EXPECT_NE(w, s->warnings.end());
}

}  // namespace
}  // namespace handclasp
