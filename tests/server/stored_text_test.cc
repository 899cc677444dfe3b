// The text the server stores and hashes: the point-set content (whose SHA-256
// every calibration keeps, so its format may never change) and the residuals'
// JSON (read back by ToProto).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

#include "core/point_pair.h"
#include "server/convert.h"
#include "server/solve.h"

namespace handclasp::server {
namespace {

// The format the stored hashes were made with: each name, then the six
// coordinates as printf's "%.17g", one per line.
std::string ReferenceContent(const std::vector<std::string>& names, const PointPairs& pairs) {
  std::string content;
  char buf[64];
  for (size_t i = 0; i < names.size(); ++i) {
    content += names[i] + "\n";
    const double values[6] = {pairs[i].b1_p_mm.x(), pairs[i].b1_p_mm.y(), pairs[i].b1_p_mm.z(),
                              pairs[i].b2_p_mm.x(), pairs[i].b2_p_mm.y(), pairs[i].b2_p_mm.z()};
    for (double v : values) {
      std::snprintf(buf, sizeof(buf), "%.17g\n", v);
      content += buf;
    }
  }
  return content;
}

TEST(PointSetContent, IsPrintfsPercent17gForEveryKindOfValue) {
  std::vector<double> values = {0.0,
                                -0.0,
                                1.0,
                                -1.0,
                                0.1,
                                1e-5,
                                1e-300,
                                4.9e-324,
                                1e5,
                                123456789012345678.0,
                                1e21,
                                1e100,
                                99999.999999999985,
                                std::numeric_limits<double>::max(),
                                std::numeric_limits<double>::min()};
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> mm(-1e5, 1e5);
  std::uniform_int_distribution<int> exponent(-320, 300);
  for (int i = 0; i < 3000; ++i) {
    values.push_back(mm(rng));
    values.push_back(std::ldexp(mm(rng), exponent(rng) / 4));
  }
  std::vector<std::string> names;
  PointPairs pairs;
  for (size_t i = 0; i + 6 <= values.size(); i += 3) {
    names.push_back("cells/c1/sessions/1/points/" + std::to_string(i));
    PointPair p;
    p.b1_p_mm = {values[i], values[i + 1], values[i + 2]};
    p.b2_p_mm = {values[i + 3], values[i + 4], values[i + 5]};
    pairs.push_back(p);
  }
  EXPECT_EQ(PointSetContent(names, pairs), ReferenceContent(names, pairs));
}

TEST(ResidualsToJson, ReadsBackAsTheSameNumbersAndNames) {
  google::protobuf::RepeatedPtrField<v1::PointResidual> residuals;
  std::mt19937_64 rng(3);
  std::normal_distribution<double> noise(0.0, 0.05);
  const std::vector<std::string> names = {"cells/c1/sessions/2/points/1", "a\"quote", "back\\slash",
                                          std::string("tab\there")};
  for (int i = 0; i < 500; ++i) {
    v1::PointResidual* r = residuals.Add();
    r->set_point(names[static_cast<size_t>(i) % names.size()] + std::to_string(i));
    r->mutable_residual_mm()->set_x(noise(rng));
    r->mutable_residual_mm()->set_y(i == 0 ? -0.0 : noise(rng));
    r->mutable_residual_mm()->set_z(i == 1 ? 1e-310 : noise(rng));
    r->set_norm_mm(std::abs(noise(rng)));
  }
  const std::string json = ResidualsToJson(residuals);
  const nlohmann::json parsed = nlohmann::json::parse(json);
  ASSERT_TRUE(parsed.is_array());
  ASSERT_EQ(parsed.size(), static_cast<size_t>(residuals.size()));
  for (int i = 0; i < residuals.size(); ++i) {
    const auto& j = parsed[static_cast<size_t>(i)];
    const auto& r = residuals.Get(i);
    EXPECT_EQ(j.at("point").get<std::string>(), r.point());
    // Bit for bit: the text is the shortest that reads back as the double.
    EXPECT_EQ(j.at("residual_mm").at(0).get<double>(), r.residual_mm().x());
    EXPECT_EQ(j.at("residual_mm").at(1).get<double>(), r.residual_mm().y());
    EXPECT_EQ(j.at("residual_mm").at(2).get<double>(), r.residual_mm().z());
    EXPECT_EQ(j.at("norm_mm").get<double>(), r.norm_mm());
  }
  EXPECT_EQ(ResidualsToJson({}), "[]");
}

}  // namespace
}  // namespace handclasp::server
