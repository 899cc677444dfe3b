#include "core/metrics.h"

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "core/rotation.h"

namespace handclasp {
namespace {

// Tolerances of the issue: the paper prints 1 decimal for mm and 3 for deg.
constexpr double kTranTolerance_mm = 0.25;
constexpr double kRotTolerance_deg = 0.01;

struct TableRow {
  std::string mount;
  double v[22];  // columns after `mount`, in file order
};

std::vector<TableRow> ReadTable() {
  std::ifstream in(HANDCLASP_PAPER_TABLE1);
  std::vector<TableRow> rows;
  std::string line;
  bool header = true;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    if (header) {
      header = false;
      continue;
    }
    std::stringstream ss(line);
    TableRow row;
    std::getline(ss, row.mount, ',');
    std::string cell;
    for (double& x : row.v) {
      std::getline(ss, cell, ',');
      x = std::stod(cell);
    }
    rows.push_back(row);
  }
  return rows;
}

EulerZyz EulerDeg(const double* v) { return {DegToRad(v[0]), DegToRad(v[1]), DegToRad(v[2])}; }
Eigen::Vector3d Vec(const double* v) { return {v[0], v[1], v[2]}; }

// Columns: tru xyz(0-2) zyz(3-5), c1 xyz(6-8) zyz(9-11), e_tran1(12),
// e_rot1(13), c2 xyz(14-16) zyz(17-19), e_tran2(20), e_rot2(21).
TEST(Metrics, ReproducesPaperTable1) {
  const auto rows = ReadTable();
  ASSERT_EQ(rows.size(), 15u);
  for (const auto& r : rows) {
    for (const int c : {6, 14}) {
      const int e = c == 6 ? 12 : 20;
      EXPECT_NEAR(ETran_mm(Vec(r.v), Vec(r.v + c)), r.v[e], kTranTolerance_mm)
          << r.mount << " column " << c;
      EXPECT_NEAR(ERot_deg(EulerDeg(r.v + 3), EulerDeg(r.v + c + 3)), r.v[e + 1], kRotTolerance_deg)
          << r.mount << " column " << c;
    }
  }
}

TEST(Metrics, ERotWrapsAnglesAndFollowsEq32) {
  // 179.9 and -179.9 deg differ by 0.2 deg, not 359.8.
  EXPECT_NEAR(ERot_deg(EulerZyz{DegToRad(179.9), 0.1, 0.2}, EulerZyz{DegToRad(-179.9), 0.1, 0.2}),
              0.2, 1e-9);
  // On matrices with parallel z axes eq. 32 puts the whole yaw into psi, so a
  // pure yaw difference shows up once.
  EXPECT_NEAR(ERot_deg(Rz(DegToRad(-44.5)), Rz(DegToRad(-44.593))), 0.093, 1e-9);
  EXPECT_NEAR(ERot_deg(Rz(0.1) * Rx(kPi), Rz(0.1) * Rx(kPi)), 0.0, 1e-12);
}

TEST(Metrics, GeodesicAndTranslation) {
  EXPECT_NEAR(GeodesicError_deg(Rz(0.0), Rz(DegToRad(1.5))), 1.5, 1e-12);
  EXPECT_NEAR(GeodesicError_deg(Rx(kPi), Eigen::Matrix3d::Identity()), 180.0, 1e-9);
  EXPECT_DOUBLE_EQ(ETran_mm({1, 2, 3}, {1.5, -2, 3}), 4.0);
}

}  // namespace
}  // namespace handclasp
