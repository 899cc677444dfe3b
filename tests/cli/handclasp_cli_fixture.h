// The fixture of the tests that run the real `handclasp` binary on temporary
// CSV files (handclasp_cli_*_test.cc, one program: cli_handclasp_test): a
// temporary directory, exact and noisy point pairs written as CSV, a run of
// the binary, and the poses and JSON checks the tests share.
#pragma once

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <string>
#include <vector>

namespace handclasp::cli_test {

inline constexpr double kPi = 3.14159265358979323846;
// Exact synthetic data (17 significant digits in the CSV) must come back to
// rounding error.
inline constexpr double kExactTranslation_mm = 1e-6;
inline constexpr double kExactRotation = 1e-9;

inline double Deg(double deg) { return deg * kPi / 180.0; }
inline Eigen::Matrix3d Rz(double a) {
  return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ()).toRotationMatrix();
}
inline Eigen::Matrix3d Ry(double a) {
  return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitY()).toRotationMatrix();
}

struct RunResult {
  int exit_code = -1;
  std::string out;
  std::string err;
};

inline std::string ReadAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

inline std::string Quote(const std::string& arg) {
  std::string q = "'";
  for (char c : arg) {
    if (c == '\'') {
      q += "'\\''";
    } else {
      q += c;
    }
  }
  return q + "'";
}

class HandclaspCli : public testing::Test {
 protected:
  void SetUp() override {
    char pattern[] = "/tmp/handclasp_cli_test.XXXXXX";
    ASSERT_NE(mkdtemp(pattern), nullptr);
    dir_ = pattern;
  }
  void TearDown() override { std::system(("rm -rf " + Quote(dir_)).c_str()); }

  std::string WriteFile(const std::string& name, const std::string& text) {
    std::string path = dir_ + "/" + name;
    std::ofstream(path, std::ios::binary) << text;
    return path;
  }

  // One handclasp: robot 1's reading and robot 2's reading of one position.
  struct Pair {
    Eigen::Vector3d b1_p;
    Eigen::Vector3d b2_p;
  };

  // Exact pairs p2 = R^T (p1 - t) for the given p1 positions.
  static std::vector<Pair> ExactPairs(const std::vector<Eigen::Vector3d>& b1_points,
                                      const Eigen::Matrix3d& b1_R_b2,
                                      const Eigen::Vector3d& b1_t_b2) {
    std::vector<Pair> pairs;
    pairs.reserve(b1_points.size());
    for (const Eigen::Vector3d& b1_p : b1_points) {
      pairs.push_back({b1_p, b1_R_b2.transpose() * (b1_p - b1_t_b2)});
    }
    return pairs;
  }

  // Adds N(0, sigma^2) to every coordinate of both readings.
  static std::vector<Pair> WithNoise(std::vector<Pair> pairs, double sigma_mm, unsigned seed) {
    std::mt19937 rng(seed);
    std::normal_distribution<double> noise(0.0, sigma_mm);
    for (Pair& p : pairs) {
      for (int i = 0; i < 3; ++i) {
        p.b1_p[i] += noise(rng);
        p.b2_p[i] += noise(rng);
      }
    }
    return pairs;
  }

  // Writes the pairs after a comment line and the header, so that data row i
  // (0-based) is file line i + 3.
  std::string WritePairs(const std::string& name, const std::vector<Pair>& pairs) {
    std::string text = "# synthetic\nid,p1_x,p1_y,p1_z,p2_x,p2_y,p2_z\n";
    char line[512];
    int id = 0;
    for (const Pair& p : pairs) {
      std::snprintf(line, sizeof(line), "%d,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g\n", ++id,
                    p.b1_p.x(), p.b1_p.y(), p.b1_p.z(), p.b2_p.x(), p.b2_p.y(), p.b2_p.z());
      text += line;
    }
    return WriteFile(name, text);
  }

  // Writes exact pairs p2 = R^T (p1 - t) for the given p1 positions.
  std::string WritePoints(const std::string& name, const std::vector<Eigen::Vector3d>& b1_points,
                          const Eigen::Matrix3d& b1_R_b2, const Eigen::Vector3d& b1_t_b2) {
    return WritePairs(name, ExactPairs(b1_points, b1_R_b2, b1_t_b2));
  }

  RunResult Run(const std::vector<std::string>& args, const std::string& env = "") {
    std::string command = env + " " + Quote(HANDCLASP_BINARY);
    for (const std::string& a : args) command += " " + Quote(a);
    const std::string out = dir_ + "/stdout", err = dir_ + "/stderr";
    command += " >" + Quote(out) + " 2>" + Quote(err);
    const int status = std::system(command.c_str());
    RunResult r;
    r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    r.out = ReadAll(out);
    r.err = ReadAll(err);
    return r;
  }

  nlohmann::json RunJson(const std::vector<std::string>& args) {
    const RunResult r = Run(args);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    EXPECT_TRUE(nlohmann::json::accept(r.out)) << r.out;
    if (!nlohmann::json::accept(r.out)) return nlohmann::json::object();
    return nlohmann::json::parse(r.out);
  }

  static std::vector<Eigen::Vector3d> RandomPoints(int n, unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(-500, 500);
    std::vector<Eigen::Vector3d> points;
    points.reserve(n);
    for (int i = 0; i < n; ++i) {
      points.emplace_back(700 + u(rng), u(rng), 800 + 0.8 * u(rng));
    }
    return points;
  }

  static void ExpectPose(const nlohmann::json& j, const Eigen::Matrix3d& r,
                         const Eigen::Vector3d& t) {
    ASSERT_TRUE(j.contains("translation_mm"));
    ASSERT_TRUE(j.contains("rotation"));
    for (int i = 0; i < 3; ++i) {
      EXPECT_NEAR(j["translation_mm"][i].get<double>(), t[i], kExactTranslation_mm) << "axis " << i;
      for (int k = 0; k < 3; ++k) {
        EXPECT_NEAR(j["rotation"][i][k].get<double>(), r(i, k), kExactRotation)
            << "R(" << i << "," << k << ")";
      }
    }
  }

  std::string dir_;
};

// A member of the floor:wall family (tilt exactly 90 deg), for exact data.
inline const Eigen::Matrix3d kFloorWallR = Rz(Deg(150.0)) * Ry(Deg(90.0)) * Rz(Deg(-120.0));
inline const Eigen::Vector3d kFloorWallT(1303.3, -102.3, 1386.3);
// The paper's floor:wall true pose (Table 1), which the shipped example was
// generated from; its tilt is 89.874 deg, so it is NOT in the floor:wall
// family and a floor:wall fit is off by about 0.126 deg.
inline const Eigen::Matrix3d kPaperFloorWallR =
    Rz(Deg(180.0)) * Ry(Deg(89.874)) * Rz(Deg(-179.997));
inline const Eigen::Matrix3d kNominalFloorWallR =
    Rz(Deg(180.0)) * Ry(Deg(90.0)) * Rz(Deg(-179.997));

// --- checks of the JSON output ------------------------------------------------

inline bool Contains(const nlohmann::json& array, int value) {
  for (const auto& v : array) {
    if (v.is_number_integer() && v.get<int>() == value) return true;
  }
  return false;
}

inline bool AnyContains(const nlohmann::json& strings, const std::string& word) {
  for (const auto& s : strings) {
    if (s.is_string() && s.get<std::string>().find(word) != std::string::npos) return true;
  }
  return false;
}

inline void ExpectVector3OfNumbers(const nlohmann::json& v, const std::string& what) {
  ASSERT_TRUE(v.is_array()) << what << ": " << v;
  ASSERT_EQ(v.size(), 3u) << what;
  for (const auto& x : v) EXPECT_TRUE(x.is_number()) << what << ": " << v;
}

}  // namespace handclasp::cli_test
