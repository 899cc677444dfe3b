// Fuzz target: request validation through solving. Arbitrary bytes become an
// AddPoints and a SolveSession request for the REAL service
// (server::HandclaspServiceImpl, called in process with a default-constructed
// grpc::ServerContext) over a real SQLite store in /dev/shm.
//
// Input layout: solve_request_input.h (make_fuzz_corpus.cc writes the seeds).
//
// Each input runs on an empty session of its installation, so it replays the
// same way alone as inside a fuzzing run (a session is reused only while no
// input has added points to it). Every handler must return a status the
// client can act on (INTERNAL, UNKNOWN, ... mean a bug); Ceres aborts on
// misuse, so an abort here is a check missing from the validation. A solved
// calibration must be a rotation and finite numbers.
#include <google/protobuf/stubs/logging.h>
#include <grpc/grpc.h>
#include <grpcpp/server_context.h>
#include <spdlog/spdlog.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>

#include "core/resource_names.h"
#include "core/rotation.h"
#include "db/store.h"
#include "handclasp/v1/handclasp.pb.h"
#include "server/service.h"
#include "tests/fuzz/fuzz_util.h"
#include "tests/fuzz/solve_request_input.h"

namespace {

namespace v1 = handclasp::v1;
using grpc::StatusCode;
using handclasp::fuzz::kMountCount;
using handclasp::fuzz::kMounts;

constexpr const char* kCell = "fz";
// Keeps a solve small (the robust estimator fits up to 2000 minimal subsets)
// while leaving far more points than any family needs.
constexpr int kMaxPointsPerInput = 200;
// A fresh database file after this many sessions, so the file (and every
// SQLite page the store touches) stays small during a long run.
constexpr int kSessionsPerDatabase = 2000;

bool ClientActionable(StatusCode code) {
  switch (code) {
    case StatusCode::OK:
    case StatusCode::INVALID_ARGUMENT:
    case StatusCode::FAILED_PRECONDITION:
    case StatusCode::NOT_FOUND:
    case StatusCode::OUT_OF_RANGE:
      return true;
    default:
      return false;
  }
}

void CheckStatus(const grpc::Status& status, const char* method) {
  FUZZ_CHECK(ClientActionable(status.error_code()), "%s returned code %d: %s", method,
             static_cast<int>(status.error_code()), status.error_message().c_str());
}

class Fixture {
 public:
  Fixture() : path_(handclasp::fuzz::ScratchPath("store.db")) { Open(); }

  handclasp::server::HandclaspServiceImpl& service() { return *service_; }
  handclasp::db::Store& store() { return *store_; }

  // An empty session of installation `mount`: the previous one when no input
  // has added points to it yet.
  int64_t EmptySession(int mount) {
    if (session_[mount] != 0 && !used_[mount]) return session_[mount];
    if (sessions_created_ >= kSessionsPerDatabase) Open();
    v1::CreateSessionRequest request;
    request.set_parent(std::string("cells/") + kCell);
    request.mutable_session()->set_robot1_mount(kMounts[mount][0]);
    request.mutable_session()->set_robot2_mount(kMounts[mount][1]);
    v1::Session session;
    grpc::ServerContext context;
    const grpc::Status status = service_->CreateSession(&context, &request, &session);
    FUZZ_CHECK(status.ok(), "CreateSession: %s", status.error_message().c_str());
    std::string cell;
    int64_t id = 0;
    const std::string err = handclasp::ParseSessionName(session.name(), &cell, &id);
    FUZZ_CHECK(err.empty(), "CreateSession returned '%s'", session.name().c_str());
    ++sessions_created_;
    session_[mount] = id;
    used_[mount] = false;
    return id;
  }
  void MarkUsed(int mount) { used_[mount] = true; }

  void RemoveFiles() const {
    for (const char* suffix : {"", "-wal", "-shm", "-journal"}) {
      std::remove((path_ + suffix).c_str());
    }
  }

 private:
  void Open() {
    service_.reset();
    store_.reset();
    RemoveFiles();
    auto opened = handclasp::db::Store::OpenSqlite(path_);
    FUZZ_CHECK(opened.ok(), "OpenSqlite(%s): %s", path_.c_str(), opened.status().message().c_str());
    store_ = std::move(opened).value();
    service_ = std::make_unique<handclasp::server::HandclaspServiceImpl>(store_.get());
    v1::CreateCellRequest request;
    request.set_cell_id(kCell);
    request.mutable_cell()->mutable_robot1()->set_mount("floor");
    request.mutable_cell()->mutable_robot2()->set_mount("wall");
    v1::Cell cell;
    grpc::ServerContext context;
    const grpc::Status status = service_->CreateCell(&context, &request, &cell);
    FUZZ_CHECK(status.ok(), "CreateCell: %s", status.error_message().c_str());
    sessions_created_ = 0;
    for (auto& session : session_) session = 0;
  }

  std::string path_;
  std::unique_ptr<handclasp::db::Store> store_;
  std::unique_ptr<handclasp::server::HandclaspServiceImpl> service_;
  int64_t session_[kMountCount] = {};
  bool used_[kMountCount] = {};
  int sessions_created_ = 0;
};

Fixture& TheFixture() {
  // Reachable for the whole run (not a leak); the files go at exit.
  static Fixture* fixture = [] {
    spdlog::set_level(spdlog::level::off);     // one log line per call otherwise
    google::protobuf::SetLogHandler(nullptr);  // e.g. "invalid UTF-8" per bad input
    grpc_init();                               // once, instead of per ServerContext
    auto* f = new Fixture;
    std::atexit([] { TheFixture().RemoveFiles(); });
    return f;
  }();
  return *fixture;
}

// Names our cell's sessions get replaced by the fresh one: any other session of
// the cell holds points from earlier inputs, which would make the outcome
// depend on the run. Names that do not parse, or name another (absent) cell,
// are kept and must be refused.
void NameSession(bool keep, const std::string& session, std::string* name) {
  std::string cell;
  int64_t id = 0;
  if (!keep || (handclasp::ParseSessionName(*name, &cell, &id).empty() && cell == kCell)) {
    *name = session;
  }
}

void CheckCalibration(const v1::Calibration& c, const v1::SolveSessionRequest& request) {
  const auto& m = c.b1_r_b2().matrix_row_major();
  FUZZ_CHECK(m.size() == 9, "rotation with %d entries", m.size());
  Eigen::Matrix3d r;
  for (int i = 0; i < 9; ++i) r(i / 3, i % 3) = m.Get(i);
  FUZZ_CHECK(handclasp::IsRotation(r), "solved rotation is not one: %g %g %g; %g %g %g; %g %g %g",
             r(0, 0), r(0, 1), r(0, 2), r(1, 0), r(1, 1), r(1, 2), r(2, 0), r(2, 1), r(2, 2));
  const auto& t = c.b1_t_b2_mm();
  FUZZ_CHECK(std::isfinite(t.x()) && std::isfinite(t.y()) && std::isfinite(t.z()),
             "translation %g %g %g", t.x(), t.y(), t.z());
  FUZZ_CHECK(std::isfinite(c.rss_mm2()) && c.rss_mm2() >= 0 && std::isfinite(c.rms_mm()) &&
                 std::isfinite(c.max_residual_mm()),
             "rss %g rms %g max %g", c.rss_mm2(), c.rms_mm(), c.max_residual_mm());
  FUZZ_CHECK(c.points_used() > 0 && c.points_used() <= c.point_set().points_size(),
             "points_used %d of %d", c.points_used(), c.point_set().points_size());
  FUZZ_CHECK(c.residuals_size() == c.point_set().points_size(), "%d residuals for %d points",
             c.residuals_size(), c.point_set().points_size());
  for (const auto& residual : c.residuals()) {
    FUZZ_CHECK(std::isfinite(residual.norm_mm()), "residual %g", residual.norm_mm());
  }
  // Intervals and diagnostics are numbers a client prints or compares; only
  // the degrees of freedom may be infinite (an a-priori sigma).
  const auto& u = c.uncertainty();
  bool finite = std::isfinite(u.rotation_ci95_deg()) && std::isfinite(u.sigma_mm());
  for (double v : u.translation_ci95_mm()) finite = finite && std::isfinite(v);
  const auto& d = c.diagnostics();
  finite = finite && std::isfinite(d.condition_number()) && std::isfinite(d.robust_scale_mm()) &&
           std::isfinite(d.robust_threshold_mm());
  if (d.has_installation_check()) {
    finite = finite && std::isfinite(d.installation_check().declared_tilt_deg()) &&
             std::isfinite(d.installation_check().estimated_tilt_deg()) &&
             std::isfinite(d.installation_check().ci95_deg());
  }
  FUZZ_CHECK(finite, "non-finite interval or diagnostic: %s", c.ShortDebugString().c_str());
  FUZZ_CHECK(request.validate_only() == c.name().empty(), "validate_only %d, name '%s'",
             request.validate_only(), c.name().c_str());
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  Fixture& fixture = TheFixture();
  if (size < 3) return 0;
  const int mount = (data[0] & 0x0F) % kMountCount;
  const bool keep_names = (data[0] & handclasp::fuzz::kKeepNames) != 0;
  const size_t add_size = std::min<size_t>(data[1] | (size_t{data[2]} << 8), size - 3);
  v1::AddPointsRequest add;
  v1::SolveSessionRequest solve;
  if (!add.ParseFromArray(data + 3, static_cast<int>(add_size)) ||
      !solve.ParseFromArray(data + 3 + add_size, static_cast<int>(size - 3 - add_size))) {
    return 0;
  }
  if (add.points_size() > kMaxPointsPerInput) {
    add.mutable_points()->DeleteSubrange(kMaxPointsPerInput,
                                         add.points_size() - kMaxPointsPerInput);
  }
  const int64_t session_id = fixture.EmptySession(mount);
  const std::string session = handclasp::SessionName(kCell, session_id);
  NameSession(keep_names, session, add.mutable_parent());
  NameSession(keep_names, session, solve.mutable_name());

  {
    grpc::ServerContext context;
    v1::AddPointsResponse response;
    const grpc::Status status = fixture.service().AddPoints(&context, &add, &response);
    CheckStatus(status, "AddPoints");
    if (status.ok()) {
      fixture.MarkUsed(mount);
      FUZZ_CHECK(response.points_size() == add.points_size(), "%d points stored of %d",
                 response.points_size(), add.points_size());
    } else {
      // "Nothing is written when a function returns an error" (db/store.h).
      const auto stored = fixture.store().GetSession(kCell, session_id);
      FUZZ_CHECK(stored.ok() && stored->point_count == 0, "refused AddPoints left %lld points",
                 stored.ok() ? static_cast<long long>(stored->point_count) : -1LL);
    }
  }
  {
    grpc::ServerContext context;
    v1::Calibration calibration;
    const grpc::Status status = fixture.service().SolveSession(&context, &solve, &calibration);
    CheckStatus(status, "SolveSession");
    if (status.ok()) CheckCalibration(calibration, solve);
  }
  return 0;
}
