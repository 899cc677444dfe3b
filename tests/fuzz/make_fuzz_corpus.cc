// Writes the binary seeds of the fuzz corpus (the text seeds are plain files):
//
//   make_fuzz_corpus DIR     writes DIR/fuzz_solve_request/gen-*.bin and
//                            DIR/fuzz_pose/gen-*.bin
//
// Regenerate the committed ones with
//   build/tests/fuzz/make_fuzz_corpus tests/fuzz/corpus
// (the test fuzz.corpus_is_generated fails while they differ).
//
// The bytes must not depend on the machine: no libm (sin, cos, ...) and no
// standard distributions, only IEEE arithmetic, sqrt and an integer generator.
// Rotations are built from exact cosine/sine pairs (3-4-5 triangles, sqrt(3)/2).
#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include "handclasp/v1/handclasp.pb.h"
#include "tests/fuzz/solve_request_input.h"

namespace {

namespace fs = std::filesystem;
namespace v1 = handclasp::v1;

Eigen::Matrix3d Rz(double c, double s) {
  Eigen::Matrix3d r;
  r << c, -s, 0, s, c, 0, 0, 0, 1;
  return r;
}
Eigen::Matrix3d Ry(double c, double s) {
  Eigen::Matrix3d r;
  r << c, 0, s, 0, 1, 0, -s, 0, c;
  return r;
}
Eigen::Matrix3d Rx(double c, double s) {
  Eigen::Matrix3d r;
  r << 1, 0, 0, 0, c, -s, 0, s, c;
  return r;
}

// xorshift64*: the same numbers everywhere.
class Noise {
 public:
  explicit Noise(uint64_t seed) : state_(seed) {}
  // Uniform in [-half_width, half_width].
  double Uniform(double half_width) {
    state_ ^= state_ >> 12;
    state_ ^= state_ << 25;
    state_ ^= state_ >> 27;
    const uint64_t bits = (state_ * 0x2545F4914F6CDD1DULL) >> 11;  // 53 bits
    return half_width * (2.0 * static_cast<double>(bits) / 9007199254740992.0 - 1.0);
  }

 private:
  uint64_t state_;
};

struct Truth {
  Eigen::Matrix3d b1_R_b2;
  Eigen::Vector3d b1_t_b2_mm;
};

// One rotation per installation, of the family the session's mounts imply.
Truth TruthFor(const std::string& mount1, const std::string& mount2) {
  const double r3 = std::sqrt(3.0) / 2;
  const Eigen::Vector3d t(1520.0, -310.5, 42.25);
  if (mount1 == "floor" && mount2 == "floor") return {Rz(0.6, 0.8), t};
  if (mount1 == "ceiling" && mount2 == "ceiling") return {Rz(-0.28, 0.96), t};
  if (mount1 == "floor" && mount2 == "ceiling") return {Rz(0.8, -0.6) * Rx(-1, 0), t};
  if (mount2 == "wall") return {Rz(0.6, 0.8) * Ry(0, 1) * Rz(0.28, -0.96), t};
  if (mount1 == "wall" && mount2 == "ceiling") return {Rz(0.8, 0.6) * Ry(0, 1) * Rz(0.6, 0.8), t};
  if (mount1 == "tilted:30") return {Rz(0.28, 0.96) * Ry(r3, 0.5) * Rz(0.8, 0.6), t};
  if (mount1 == "tilted:0.001") {
    const double s = 1.7453292519943e-5;
    return {Rz(0.6, -0.8) * Ry(std::sqrt(1 - s * s), s) * Rz(0.8, 0.6), t};
  }
  if (mount1 == "tilted:179.999") {
    const double s = 1.7453292519943e-5;
    return {Rz(0.6, 0.8) * Ry(-std::sqrt(1 - s * s), s) * Rz(0.28, 0.96), t};
  }
  return {Rz(0.6, 0.8) * Ry(r3, -0.5) * Rx(0.28, 0.96), t};  // SO(3)
}

int MountIndex(const std::string& mount1, const std::string& mount2) {
  for (int i = 0; i < handclasp::fuzz::kMountCount; ++i) {
    if (mount1 == handclasp::fuzz::kMounts[i][0] && mount2 == handclasp::fuzz::kMounts[i][1]) {
      return i;
    }
  }
  std::fprintf(stderr, "no session with mounts %s:%s\n", mount1.c_str(), mount2.c_str());
  std::exit(1);
}

void Set(const Eigen::Vector3d& v, v1::Vector3* out) {
  out->set_x(v.x());
  out->set_y(v.y());
  out->set_z(v.z());
}

// Robot 2 positions spread over a ~1 m box; what the robots would report.
std::vector<Eigen::Vector3d> Spread(int n, Noise& noise) {
  std::vector<Eigen::Vector3d> out;
  out.reserve(n);
  for (int i = 0; i < n; ++i) {
    out.emplace_back(800 + noise.Uniform(500), noise.Uniform(500), 400 + noise.Uniform(300));
  }
  return out;
}

v1::AddPointsRequest PointsFrom(const Truth& truth, const std::vector<Eigen::Vector3d>& b2_p_mm,
                                double noise_mm, Noise& noise) {
  v1::AddPointsRequest add;
  add.set_parent("cells/fz/sessions/1");
  add.set_request_id("seed");
  for (const Eigen::Vector3d& p2 : b2_p_mm) {
    Eigen::Vector3d p1 = truth.b1_R_b2 * p2 + truth.b1_t_b2_mm;
    for (int k = 0; k < 3; ++k) p1[k] += noise.Uniform(noise_mm);
    v1::Point* point = add.add_points();
    Set(p1, point->mutable_b1_p_mm());
    Set(p2, point->mutable_b2_p_mm());
  }
  return add;
}

v1::SolveSessionRequest SolveWith(v1::Estimator estimator) {
  v1::SolveSessionRequest solve;
  solve.set_name("cells/fz/sessions/1");
  solve.mutable_options()->set_estimator(estimator);
  return solve;
}

class Writer {
 public:
  explicit Writer(fs::path dir) : dir_(std::move(dir)) {}

  void Write(const std::string& target, const std::string& name, const std::string& bytes) {
    const fs::path folder = dir_ / target;
    fs::create_directories(folder);
    std::ofstream out(folder / ("gen-" + name + ".bin"), std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    if (!out) {
      std::fprintf(stderr, "cannot write %s\n", (folder / name).c_str());
      std::exit(1);
    }
    ++count_;
  }
  void Solve(const std::string& name, uint8_t flags, const v1::AddPointsRequest& add,
             const v1::SolveSessionRequest& solve) {
    Write("fuzz_solve_request", name, handclasp::fuzz::EncodeSolveInput(flags, add, solve));
  }
  // fuzz_pose mode 'b': convention index, 7 pose values, 3 tool values.
  void Pose(const std::string& name, int convention, std::vector<double> values) {
    values.resize(10, 0.0);
    std::string bytes = "b";
    bytes += static_cast<char>(convention);
    for (double v : values) {
      char raw[sizeof(double)];
      std::memcpy(raw, &v, sizeof raw);
      bytes.append(raw, sizeof raw);
    }
    Write("fuzz_pose", name, bytes);
  }
  int count() const { return count_; }

 private:
  fs::path dir_;
  int count_ = 0;
};

void SolveSeeds(Writer& w) {
  using handclasp::fuzz::kKeepNames;
  struct Case {
    const char* name;
    const char* mount1;
    const char* mount2;
    int points;
    double noise_mm;
    v1::Estimator estimator;
  };
  // Every installation with a solvable set, each estimator somewhere.
  const Case cases[] = {
      {"floor-floor-exact-optimal", "floor", "floor", 6, 0, v1::OPTIMAL},
      {"floor-ceiling-noisy-auto", "floor", "ceiling", 9, 0.5, v1::AUTO},
      {"floor-wall-noisy-robust", "floor", "wall", 12, 0.5, v1::ROBUST},
      {"wall-ceiling-exact-paper", "wall", "ceiling", 5, 0, v1::PAPER},
      {"tilted30-noisy-optimal", "tilted:30", "floor", 10, 0.3, v1::OPTIMAL},
      {"tilted0.001-noisy-auto", "tilted:0.001", "floor", 8, 0.3, v1::AUTO},
      {"tilted179.999-noisy-robust", "tilted:179.999", "floor", 8, 0.3, v1::ROBUST},
      {"unknown-noisy-unspecified", "unknown", "unknown", 7, 0.2, v1::ESTIMATOR_UNSPECIFIED},
      {"wall-wall-exact-paper", "wall", "wall", 4, 0, v1::PAPER},
      {"ceiling-ceiling-minimal", "ceiling", "ceiling", 2, 0, v1::OPTIMAL},
      {"two-tilted-minimal", "tilted:45", "tilted:45", 3, 0, v1::OPTIMAL},
  };
  uint64_t seed = 1;
  for (const Case& c : cases) {
    Noise noise(seed++);
    const Truth truth = TruthFor(c.mount1, c.mount2);
    const auto add = PointsFrom(truth, Spread(c.points, noise), c.noise_mm, noise);
    w.Solve(c.name, static_cast<uint8_t>(MountIndex(c.mount1, c.mount2)), add,
            SolveWith(c.estimator));
  }

  const uint8_t floor_wall = static_cast<uint8_t>(MountIndex("floor", "wall"));
  const uint8_t floor_floor = static_cast<uint8_t>(MountIndex("floor", "floor"));
  const uint8_t general = static_cast<uint8_t>(MountIndex("unknown", "unknown"));
  const Truth wall = TruthFor("floor", "wall");
  Noise noise(100);
  const auto good = PointsFrom(wall, Spread(8, noise), 0.5, noise);

  // Robust with two gross errors in twelve.
  {
    auto add = PointsFrom(wall, Spread(12, noise), 0.5, noise);
    add.mutable_points(3)->mutable_b1_p_mm()->set_x(add.points(3).b1_p_mm().x() + 40);
    add.mutable_points(8)->mutable_b1_p_mm()->set_z(add.points(8).b1_p_mm().z() - 25);
    w.Solve("floor-wall-two-outliers-auto", floor_wall, add, SolveWith(v1::AUTO));
  }
  // Degenerate geometry: a line, a vertical line, a plane, coincident points.
  {
    std::vector<Eigen::Vector3d> line, vertical, plane;
    for (int i = 0; i < 6; ++i) {
      line.emplace_back(500 + 100 * i, 50.0 * i, 300 + 20 * i);
      vertical.emplace_back(700, -100, 100 + 150 * i);
      plane.emplace_back(400 + 90 * i, (i % 3) * 200.0, 250);
    }
    w.Solve("floor-wall-collinear", floor_wall, PointsFrom(wall, line, 0, noise),
            SolveWith(v1::OPTIMAL));
    w.Solve("floor-floor-vertical-line", floor_floor,
            PointsFrom(TruthFor("floor", "floor"), vertical, 0, noise), SolveWith(v1::OPTIMAL));
    w.Solve("general-coplanar-paper", general,
            PointsFrom(TruthFor("unknown", "unknown"), plane, 0, noise), SolveWith(v1::PAPER));
    std::vector<Eigen::Vector3d> same(4, Eigen::Vector3d(812.5, -40.25, 630));
    same.emplace_back(900, 10, 500);
    w.Solve("general-coincident", general,
            PointsFrom(TruthFor("unknown", "unknown"), same, 0, noise), SolveWith(v1::OPTIMAL));
  }
  // Bad coordinates: NaN, Inf, beyond 100 m, a point without b2.
  {
    auto nan = good;
    nan.mutable_points(2)->mutable_b2_p_mm()->set_y(std::numeric_limits<double>::quiet_NaN());
    w.Solve("nan-coordinate", floor_wall, nan, SolveWith(v1::OPTIMAL));
    auto inf = good;
    inf.mutable_points(0)->mutable_b1_p_mm()->set_z(-std::numeric_limits<double>::infinity());
    w.Solve("inf-coordinate", floor_wall, inf, SolveWith(v1::OPTIMAL));
    auto far = good;
    far.mutable_points(5)->mutable_b1_p_mm()->set_x(1e6);
    w.Solve("beyond-100m", floor_wall, far, SolveWith(v1::OPTIMAL));
    auto half = good;
    half.mutable_points(1)->clear_b2_p_mm();
    w.Solve("missing-b2", floor_wall, half, SolveWith(v1::OPTIMAL));
    w.Solve("no-points", floor_wall, v1::AddPointsRequest(), SolveWith(v1::OPTIMAL));
  }
  // Raw controller poses with the points: a valid one, a zero quaternion.
  {
    auto posed = good;
    for (int i = 0; i < posed.points_size(); ++i) {
      v1::Pose* pose = posed.mutable_points(i)->mutable_robot1_pose();
      *pose->mutable_position_mm() = posed.points(i).b1_p_mm();
      pose->mutable_orientation_wxyz()->set_w(0.6);
      pose->mutable_orientation_wxyz()->set_z(0.8);
    }
    w.Solve("with-poses", floor_wall, posed, SolveWith(v1::OPTIMAL));
    posed.mutable_points(4)->mutable_robot1_pose()->mutable_orientation_wxyz()->set_w(0);
    posed.mutable_points(4)->mutable_robot1_pose()->mutable_orientation_wxyz()->set_z(0);
    w.Solve("zero-quaternion", floor_wall, posed, SolveWith(v1::OPTIMAL));
  }
  // Options: tilt override (valid, out of range, NaN), priors, validate_only,
  // the tilt prior with paper (refused), an unknown estimator.
  {
    auto solve = SolveWith(v1::OPTIMAL);
    solve.mutable_options()->set_tilt_deg_override(90);
    w.Solve("tilt-override-90", floor_floor, good, solve);
    solve.mutable_options()->set_tilt_deg_override(200);
    w.Solve("tilt-override-200", floor_floor, good, solve);
    solve.mutable_options()->set_tilt_deg_override(std::numeric_limits<double>::quiet_NaN());
    w.Solve("tilt-override-nan", floor_floor, good, solve);

    solve = SolveWith(v1::ROBUST);
    solve.mutable_options()->set_prior_sigma_mm(0.5);
    solve.mutable_options()->set_tilt_sigma_deg(0.2);
    w.Solve("priors-robust", floor_wall, good, solve);
    // The prior weighs the tilt against the residual scale, here only rounding.
    solve = SolveWith(v1::OPTIMAL);
    solve.mutable_options()->set_tilt_sigma_deg(0.2);
    Noise exact(7);
    w.Solve("tilt-sigma-exact-data", floor_wall, PointsFrom(wall, Spread(8, exact), 0, exact),
            solve);
    solve = SolveWith(v1::PAPER);
    solve.mutable_options()->set_tilt_sigma_deg(0.2);
    w.Solve("tilt-sigma-paper", floor_wall, good, solve);
    solve = SolveWith(v1::OPTIMAL);
    solve.mutable_options()->set_prior_sigma_mm(-1);
    w.Solve("negative-prior", floor_wall, good, solve);
    solve = SolveWith(v1::OPTIMAL);
    solve.set_validate_only(true);
    solve.set_label("after crash repair");
    w.Solve("validate-only", floor_wall, good, solve);
    solve = SolveWith(static_cast<v1::Estimator>(99));
    w.Solve("unknown-estimator", floor_wall, good, solve);
  }
  // Own names kept: bad ones and another cell's are refused.
  {
    auto add = good;
    auto solve = SolveWith(v1::OPTIMAL);
    add.set_parent("cells/FZ/sessions/01");
    solve.set_name("cells/other/sessions/1");
    w.Solve("kept-bad-names", floor_wall | kKeepNames, add, solve);
    add.set_parent("cells/fz/sessions/1");
    solve.set_name("cells/fz/sessions/1/points/2");
    w.Solve("kept-names-point-as-session", floor_wall | kKeepNames, add, solve);
  }
}

void PoseSeeds(Writer& w) {
  enum { kAbb, kKuka, kFanuc, kYaskawa, kZyz };
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  const double tiny = std::numeric_limits<double>::denorm_min();
  w.Pose("abb", kAbb, {812.5, -40.25, 630, 0.6, 0, 0.8, 0, 0, 0, 150});
  w.Pose("abb-norm-0.9995", kAbb, {0, 0, 0, 0.9995, 0, 0, 0});
  w.Pose("abb-norm-1.002", kAbb, {0, 0, 0, 1.002, 0, 0, 0});
  w.Pose("abb-w0", kAbb, {1, 2, 3, 0, 0.6, 0, 0.8});
  w.Pose("abb-zero", kAbb, {1, 2, 3, 0, 0, 0, 0});
  for (int c : {kKuka, kFanuc, kYaskawa}) {
    const std::string name = c == kKuka ? "kuka" : c == kFanuc ? "fanuc" : "yaskawa";
    w.Pose(name, c, {812.5, -40, 630, 90, 0, 180, 0, 0, 150});
    w.Pose(name + "-gimbal+90", c, {0, 0, 0, 30, 90, 20});
    w.Pose(name + "-gimbal-90", c, {0, 0, 0, -45, -90, 170});
    w.Pose(name + "-near-gimbal", c, {0, 0, 0, 10, 89.9999999, -30});
    w.Pose(name + "-angle-1e300", c, {0, 0, 0, 1e300, -1e300, 7.5});
  }
  w.Pose("zyz", kZyz, {812.5, -40, 630, 30, 120, -60, 10, 0, 50});
  w.Pose("zyz-theta0", kZyz, {0, 0, 0, 30, 0, 20});
  w.Pose("zyz-theta180", kZyz, {0, 0, 0, 30, 180, 20});
  w.Pose("zyz-theta-tiny", kZyz, {0, 0, 0, 30, 1e-9, 20});
  w.Pose("nan-angle", kKuka, {0, 0, 0, nan, 0, 0});
  w.Pose("inf-position", kFanuc, {inf, 0, 0, 0, 0, 0});
  w.Pose("huge-position-tool", kYaskawa, {1e308, -1e308, 1e308, 10, 20, 30, 0, 1e308, 1e308});
  w.Pose("subnormal", kZyz, {tiny, -tiny, tiny, tiny, tiny, -tiny, tiny, tiny, tiny});
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s DIR  (writes DIR/fuzz_solve_request, DIR/fuzz_pose)\n",
                 argv[0]);
    return 1;
  }
  Writer w{fs::path(argv[1])};
  SolveSeeds(w);
  PoseSeeds(w);
  std::printf("%d seeds written to %s\n", w.count(), argv[1]);
  return 0;
}
