#include "core/validation.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "core/estimator.h"
#include "core/rotation.h"
#include "test_util.h"

namespace handclasp {
namespace {

const Eigen::Matrix3d kR = Rz(0.4);
const Eigen::Vector3d kT(37.9, 1476.5, 54.5);

PointPair Pair(const Eigen::Vector3d& b1_p) { return {b1_p, kR.transpose() * (b1_p - kT)}; }

Problem MakeProblem(const char* model, const PointPairs& points) {
  return Problem{points, *ParseModel(model)};
}

PointPairs Tetrahedron() {
  return {Pair({0, 0, 0}), Pair({1000, 0, 0}), Pair({0, 1000, 0}), Pair({0, 0, 1000})};
}

TEST(Validation, NonFiniteNamesRowAndField) {
  for (const double bad : {std::nan(""), std::numeric_limits<double>::infinity()}) {
    PointPairs points = Tetrahedron();
    points[2].b2_p_mm.y() = bad;
    for (const auto kind : {EstimatorKind::kOptimal, EstimatorKind::kPaper}) {
      auto s = Solve(MakeProblem("floor:floor", points), kind);
      ASSERT_FALSE(s.ok());
      EXPECT_EQ(s.status().code(), StatusCode::kInvalidArgument);
      EXPECT_EQ(s.status().kind(), ErrorKind::kNonFinite);
      EXPECT_EQ(s.status().row(), 2);
      EXPECT_EQ(s.status().field(), "p2_y");
      EXPECT_NE(s.status().message().find("point 3, p2_y"), std::string::npos);
    }
  }
}

TEST(Validation, CoordinatesBeyond100mAreRejected) {
  PointPairs points = Tetrahedron();
  points[0].b1_p_mm.x() = 100'000.5;
  auto s = Solve(MakeProblem("general", points), EstimatorKind::kOptimal);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().kind(), ErrorKind::kOutOfRange);
  EXPECT_EQ(s.status().field(), "p1_x");
  points[0].b1_p_mm.x() = 99'999.0;  // a far but valid point
  EXPECT_TRUE(ValidateCoordinates(points).ok());
}

TEST(Validation, TooFewPointsStatesTheNumber) {
  const PointPairs one = {Pair({0, 0, 0})};
  auto s = Solve(MakeProblem("floor:floor", one), EstimatorKind::kOptimal);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(s.status().kind(), ErrorKind::kTooFewPoints);
  EXPECT_NE(s.status().message().find("at least 2"), std::string::npos);
  EXPECT_NE(s.status().message().find("got 1"), std::string::npos);

  const PointPairs two = {Pair({0, 0, 0}), Pair({1000, 0, 0})};
  auto wall = Solve(MakeProblem("floor:wall", two), EstimatorKind::kOptimal);
  EXPECT_EQ(wall.status().kind(), ErrorKind::kTooFewPoints);
  EXPECT_NE(wall.status().message().find("at least 3"), std::string::npos);

  const PointPairs three = {Pair({0, 0, 0}), Pair({1000, 0, 0}), Pair({0, 1000, 0})};
  auto paper = Solve(MakeProblem("floor:floor", three), EstimatorKind::kPaper);
  EXPECT_EQ(paper.status().kind(), ErrorKind::kTooFewPoints);
  EXPECT_NE(paper.status().message().find("at least 4"), std::string::npos);
}

TEST(Validation, CoincidentPointsAreNotDistinctPositions) {
  const PointPairs same = {Pair({100, 200, 300}), Pair({100, 200, 300}), Pair({100, 200, 300})};
  auto s = Solve(MakeProblem("floor:floor", same), EstimatorKind::kOptimal);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().kind(), ErrorKind::kCoincidentPoints);
  EXPECT_NE(s.status().message().find("only 1 distinct"), std::string::npos);
  // A repeated handclasp next to enough distinct ones is fine.
  PointPairs repeated = Tetrahedron();
  repeated.push_back(repeated[1]);
  EXPECT_TRUE(Solve(MakeProblem("general", repeated), EstimatorKind::kOptimal).ok());
}

// A constraint can make degenerate-looking data solvable, and report it
// correctly both ways.
TEST(Validation, TwoPointsAndCollinearHorizontalPointsSolveFloorFloor) {
  const PointPairs two = {Pair({0, 0, 500}), Pair({800, 300, 500})};
  auto s = Solve(MakeProblem("floor:floor", two), EstimatorKind::kOptimal);
  ASSERT_TRUE(s.ok()) << s.status().message();
  EXPECT_EIGEN_NEAR(s->b1_R_b2, kR, 1e-12);
  EXPECT_EIGEN_NEAR(s->b1_t_b2_mm, kT, 1e-12);

  PointPairs line;
  for (int i = 0; i < 6; ++i) line.push_back(Pair({100.0 * i, 50.0 * i, 700}));
  EXPECT_TRUE(Solve(MakeProblem("floor:floor", line), EstimatorKind::kOptimal).ok());
  EXPECT_TRUE(Solve(MakeProblem("floor:ceiling", line), EstimatorKind::kOptimal).ok());
  // ... but not for the models whose rotation about that line is free.
  for (const char* model : {"general", "floor:wall"}) {
    auto d = Solve(MakeProblem(model, line), EstimatorKind::kOptimal);
    ASSERT_FALSE(d.ok()) << model;
    EXPECT_EQ(d.status().code(), StatusCode::kFailedPrecondition);
    EXPECT_EQ(d.status().kind(), ErrorKind::kDegenerateGeometry);
    EXPECT_NE(d.status().message().find("one line"), std::string::npos) << model;
  }
}

TEST(Validation, VerticalLineLeavesYawUndetermined) {
  PointPairs vertical;
  for (int i = 0; i < 5; ++i) vertical.push_back(Pair({300, 400, 100.0 + 200 * i}));
  auto s = Solve(MakeProblem("floor:floor", vertical), EstimatorKind::kOptimal);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().kind(), ErrorKind::kDegenerateGeometry);
  EXPECT_NE(s.status().message().find("vertical line"), std::string::npos);
}

TEST(Validation, PaperNeedsPointsOffAPlane) {
  PointPairs plane;
  for (int i = 0; i < 8; ++i) plane.push_back(Pair({100.0 * i, 300.0 * (i % 3), 400}));
  auto paper = Solve(MakeProblem("floor:wall", plane), EstimatorKind::kPaper);
  ASSERT_FALSE(paper.ok());
  EXPECT_EQ(paper.status().kind(), ErrorKind::kDegenerateGeometry);
  EXPECT_NE(paper.status().message().find("one plane"), std::string::npos);
  // The optimal estimator needs no such thing.
  EXPECT_TRUE(Solve(MakeProblem("floor:wall", plane), EstimatorKind::kOptimal).ok());
  EXPECT_TRUE(Solve(MakeProblem("general", plane), EstimatorKind::kOptimal).ok());
}

TEST(Validation, MinimumPointsPerFamily) {
  EXPECT_EQ(MinimumPoints(ParseModel("floor:floor")->family), 2);
  EXPECT_EQ(MinimumPoints(ParseModel("ceiling:floor")->family), 2);
  EXPECT_EQ(MinimumPoints(ParseModel("floor:wall")->family), 3);
  EXPECT_EQ(MinimumPoints(ParseModel("general")->family), 3);
}

}  // namespace
}  // namespace handclasp
