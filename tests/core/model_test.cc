#include "core/model.h"

#include <gtest/gtest.h>

#include "core/rotation.h"
#include "test_util.h"

namespace handclasp {
namespace {

struct Row {
  const char* text;
  FamilyKind kind;
  double tilt_deg;  // ignored for kFree
};

// The table of core/README.md, "Mounts and families": every pair the CLI accepts.
TEST(Model, EveryMountPairMapsToItsFamily) {
  const Row rows[] = {
      {"floor:floor", FamilyKind::kAboutZ, 0},
      {"ceiling:ceiling", FamilyKind::kAboutZ, 0},
      {"floor:ceiling", FamilyKind::kAboutZ, 180},
      {"ceiling:floor", FamilyKind::kAboutZ, 180},
      {"floor:wall", FamilyKind::kKnownTilt, 90},
      {"wall:floor", FamilyKind::kKnownTilt, 90},
      {"ceiling:wall", FamilyKind::kKnownTilt, 90},
      {"wall:ceiling", FamilyKind::kKnownTilt, 90},
      {"wall:wall", FamilyKind::kFree, 0},
      {"general", FamilyKind::kFree, 0},
      {"floor:unknown", FamilyKind::kFree, 0},
      {"floor:tilted:30", FamilyKind::kKnownTilt, 30},
      {"ceiling:tilted:30", FamilyKind::kKnownTilt, 150},
      {"tilted:30:tilted:10", FamilyKind::kFree, 0},
      {"tilted:180:floor", FamilyKind::kAboutZ, 180},
  };
  for (const Row& row : rows) {
    auto model = ParseModel(row.text);
    ASSERT_TRUE(model.ok()) << row.text << ": " << model.status().message();
    EXPECT_EQ(model->family.kind, row.kind) << row.text;
    if (row.kind == FamilyKind::kFree) {
      EXPECT_FALSE(model->tilt_deg.has_value()) << row.text;
    } else {
      ASSERT_TRUE(model->tilt_deg.has_value()) << row.text;
      EXPECT_NEAR(*model->tilt_deg, row.tilt_deg, 1e-12) << row.text;
      EXPECT_NEAR(model->family.tilt_rad, DegToRad(row.tilt_deg), 1e-15) << row.text;
    }
    EXPECT_EQ(model->name, std::string(row.text)) << row.text;
  }
  EXPECT_EQ(ParseModel("floor:floor")->family.free_parameters(), 4);
  EXPECT_EQ(ParseModel("floor:wall")->family.free_parameters(), 5);
  EXPECT_EQ(ParseModel("general")->family.free_parameters(), 6);
}

TEST(Model, TiltOverrideSelectsTheFamily) {
  auto tilted = ParseModel("general", 89.874);
  ASSERT_TRUE(tilted.ok());
  EXPECT_EQ(tilted->family.kind, FamilyKind::kKnownTilt);
  EXPECT_NEAR(*tilted->tilt_deg, 89.874, 1e-12);
  EXPECT_EQ(ParseModel("floor:wall", 0.0)->family.kind, FamilyKind::kAboutZ);
  auto flipped = ParseModel("floor:wall", 180.0);
  EXPECT_EQ(flipped->family.kind, FamilyKind::kAboutZ);
  EXPECT_EQ(flipped->family.tilt_rad, kPi);
}

TEST(Model, FamilyMembersRoundTripThroughAngles) {
  std::mt19937_64 rng(21);
  for (const char* text : {"floor:floor", "floor:ceiling", "floor:wall", "floor:tilted:17"}) {
    const RotationFamily family = ParseModel(text)->family;
    for (int i = 0; i < 500; ++i) {
      const double angles[2] = {testing::Uniform(rng, -kPi, kPi), testing::Uniform(rng, -kPi, kPi)};
      const Eigen::Matrix3d r = family.Rotation(angles);
      ASSERT_TRUE(IsRotation(r));
      // The relative tilt is the angle between the two z axes.
      ASSERT_NEAR(std::acos(std::clamp(r(2, 2), -1.0, 1.0)), family.tilt_rad, 1e-7) << text;
      const Eigen::Vector3d back = family.Angles(r);
      ASSERT_EIGEN_NEAR(family.Rotation(back.data()), r, 1e-12);
    }
  }
}

TEST(Model, RejectsUnknownMountsWithAHint) {
  for (const char* text :
       {"floor", "floor:roof", "floor:wall:wall", "tilted:200:floor", "tilted:x:floor", ""}) {
    auto model = ParseModel(text);
    ASSERT_FALSE(model.ok()) << text;
    EXPECT_EQ(model.status().code(), StatusCode::kInvalidArgument) << text;
    EXPECT_EQ(model.status().kind(), ErrorKind::kBadOption) << text;
  }
  EXPECT_NE(ParseModel("floor:roof").status().message().find("roof"), std::string::npos);
  EXPECT_FALSE(ParseModel("floor:floor", -1.0).ok());
  EXPECT_FALSE(ParseModel("floor:floor", std::nan("")).ok());
}

}  // namespace
}  // namespace handclasp
