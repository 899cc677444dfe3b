#include "tests/e2e/hostile_fixture.h"

#include <grpcpp/generic/generic_stub.h>

#include <Eigen/Core>
#include <cstdio>
#include <future>
#include <iostream>
#include <random>

#include "core/rotation.h"

namespace handclasp::hostile {
namespace {

// Longer status messages are a bug of their own: they travel in HTTP/2
// trailers (a few KiB at most), so an echoed 1 MB input would turn the answer
// into a transport error.
constexpr size_t kMaxMessage_bytes = 1024;
constexpr const char* kService = "/handclasp.v1.HandclaspService/";
const std::string kSnapshotFailed = "SNAPSHOT FAILED: ";
// Sessions up to this size have their points listed in a snapshot.
constexpr int64_t kListPointsUpTo = 20000;

// floor:wall ground truth b1_T_b2 of cell c1.
Eigen::Matrix3d C1Rotation() {
  return Rz(DegToRad(30.0)) * Ry(DegToRad(90.0)) * Rz(DegToRad(-50.0));
}
const Eigen::Vector3d kC1Translation_mm(1500.0, -200.0, 800.0);

void SetVector(const Eigen::Vector3d& v, v1::Vector3* out) {
  out->set_x(v.x());
  out->set_y(v.y());
  out->set_z(v.z());
}

// n points of cell c1's pose with 0.05 mm noise; `salt` varies the layout.
void AddC1Points(int n, int salt, v1::AddPointsRequest* request) {
  std::mt19937 rng(1000 + salt);
  std::uniform_real_distribution<double> reach(-800.0, 800.0);
  std::normal_distribution<double> noise(0.0, 0.05);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d b2(reach(rng), reach(rng), reach(rng) + 1000.0);
    const Eigen::Vector3d b1 =
        C1Rotation() * b2 + kC1Translation_mm + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    v1::Point* p = request->add_points();
    SetVector(b1, p->mutable_b1_p_mm());
    SetVector(b2, p->mutable_b2_p_mm());
  }
}

}  // namespace

std::string Printable(const std::string& s, size_t max) {
  std::string out;
  for (size_t i = 0; i < s.size() && i < max; ++i) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    if (c >= 0x20 && c < 0x7f) {
      out.push_back(static_cast<char>(c));
    } else {
      char buf[8];
      std::snprintf(buf, sizeof(buf), "\\x%02x", c);
      out += buf;
    }
  }
  if (s.size() > max) out += "... (" + std::to_string(s.size()) + " bytes)";
  return out;
}

std::string Varint(uint64_t v) {
  std::string out;
  while (v >= 0x80) {
    out.push_back(static_cast<char>((v & 0x7f) | 0x80));
    v >>= 7;
  }
  out.push_back(static_cast<char>(v));
  return out;
}
std::string Tag(int field, int wire_type) {
  return Varint((static_cast<uint64_t>(field) << 3) | static_cast<uint64_t>(wire_type));
}
std::string LenField(int field, const std::string& payload) {
  return Tag(field, 2) + Varint(payload.size()) + payload;
}
std::string EnumField(int field, int32_t value) {
  return Tag(field, 0) + Varint(static_cast<uint64_t>(static_cast<int64_t>(value)));
}

v1::AddPointsRequest PointsRequest(const std::string& session, int n, int salt,
                                   const std::string& request_id) {
  v1::AddPointsRequest request;
  request.set_parent(session);
  request.set_request_id(request_id);
  AddC1Points(n, salt, &request);
  return request;
}

void HostileTest::SetUp() {
  dir_ = testing::MakeTempDir();
  ASSERT_FALSE(dir_.empty());
  server_ = std::make_unique<ServerProcess>(dir_, dir_ + "/hostile.db");
  std::string error;
  ASSERT_TRUE(server_->Start(&error)) << error;
  ASSERT_TRUE(server_->WaitServing()) << server_->stderr_text();
  ConnectionOptions options;
  options.target = server_->target();
  // Listing 100,000 points for a snapshot takes a while on a busy machine.
  options.timeout = std::chrono::seconds(60);
  options.actor = "hostile-test";
  // The code as the server sent it: no retries.
  options.retry.max_attempts = 1;
  client_ = std::make_unique<Client>(options);
  channel_ = grpc::CreateChannel(server_->target(), grpc::InsecureChannelCredentials());
  stub_ = v1::HandclaspService::NewStub(channel_);
  health_ = grpc::health::v1::Health::NewStub(channel_);
  ASSERT_NO_FATAL_FAILURE(Seed());
  before_ = Snapshot();
}

void HostileTest::TearDown() {
  // The per-case snapshots do not wait for activation events beyond the
  // expected ones (a new event also changes the calibrations' states, which
  // they compare); this last one does.
  if (server_ != nullptr && server_->Alive() && !before_.empty()) {
    const std::string after = Snapshot(/*mask_states=*/false, std::chrono::milliseconds(300));
    if (after != before_) {
      ADD_FAILURE() << "end of test: the store changed: " << FirstDifference(before_, after);
    }
  }
  if (HasFailure() && server_ != nullptr) {
    std::cout << "--- handclaspd stderr (tail) ---\n" << Tail(server_->stderr_text(), 40);
  }
  client_.reset();
  stub_.reset();
  health_.reset();
  channel_.reset();
  server_.reset();  // SIGKILLs a server still running
  testing::RemoveDir(dir_);
}

std::string HostileTest::Tail(const std::string& text, int lines) {
  size_t at = text.size();
  for (int i = 0; i <= lines && at != std::string::npos && at > 0; ++i) {
    at = text.rfind('\n', at - 1);
  }
  return at == std::string::npos ? text : text.substr(at + 1);
}

void HostileTest::Seed() {
  v1::Cell c1;
  c1.set_display_name("hostile c1");
  c1.set_description("seeded by the hostile-input suite");
  c1.mutable_robot1()->set_display_name("R1");
  c1.mutable_robot1()->set_model("IRB 6700");
  c1.mutable_robot1()->set_mount("floor");
  c1.mutable_robot2()->set_display_name("R2");
  c1.mutable_robot2()->set_mount("wall");
  c1.mutable_robot2()->mutable_tool_offset_mm()->set_z(150.0);
  ASSERT_TRUE(client_->CreateCell("c1", c1).ok());
  v1::Cell c2;
  c2.mutable_robot1()->set_mount("floor");
  c2.mutable_robot2()->set_mount("floor");
  ASSERT_TRUE(client_->CreateCell("c2", c2).ok());

  auto s1 = client_->CreateSession("cells/c1", v1::Session());
  ASSERT_TRUE(s1.ok()) << s1.status().message();
  s1_ = s1->name();
  auto added = client_->AddPoints(PointsRequest(s1_, 12, 1, "seed-1"));
  ASSERT_TRUE(added.ok()) << added.status().message();
  point_ = added->points(0).name();
  for (int v = 1; v <= 4; ++v) {
    if (v == 2) {
      ASSERT_TRUE(client_->ExcludePoint(added->points(11).name(), "bumped").ok());
    }
    v1::SolveSessionRequest solve;
    solve.set_name(s1_);
    solve.set_label("seed v" + std::to_string(v));
    auto c = client_->SolveSession(solve);
    ASSERT_TRUE(c.ok()) << c.status().message();
    ASSERT_EQ(c->version(), v);
  }
  ASSERT_TRUE(client_->ActivateCalibration("cells/c1/calibrations/1", "first").ok());
  ASSERT_TRUE(client_->ActivateCalibration("cells/c1/calibrations/2", "second").ok());
  ASSERT_TRUE(client_->RejectCalibration("cells/c1/calibrations/4", "bad").ok());
  events_["cells/c1"] = 2;

  auto s2 = client_->CreateSession("cells/c1", v1::Session());
  ASSERT_TRUE(s2.ok());
  s2_ = s2->name();
  ASSERT_TRUE(client_->AddPoints(PointsRequest(s2_, 6, 2)).ok());
  ASSERT_TRUE(client_->CloseSession(s2_).ok());

  auto s3 = client_->CreateSession("cells/c2", v1::Session());
  ASSERT_TRUE(s3.ok());
  s3_ = s3->name();
  v1::AddPointsRequest floor_points;
  floor_points.set_parent(s3_);
  for (int i = 0; i < 8; ++i) {
    const Eigen::Vector3d b2(100.0 * i, 50.0 * (i % 3), 300.0 + 40.0 * (i % 4));
    const Eigen::Vector3d b1 = Rz(DegToRad(40.0)) * b2 + Eigen::Vector3d(2000, 100, 0);
    v1::Point* p = floor_points.add_points();
    SetVector(b1, p->mutable_b1_p_mm());
    SetVector(b2, p->mutable_b2_p_mm());
  }
  ASSERT_TRUE(client_->AddPoints(floor_points).ok());
}

std::string HostileTest::Snapshot(bool mask_states, std::chrono::milliseconds extra_events_wait) {
  std::ostringstream out;
  v1::ListCellsRequest cells;
  cells.set_page_size(1000);
  std::vector<std::string> names;
  while (true) {
    auto page = client_->ListCells(cells);
    if (!page.ok()) return kSnapshotFailed + "ListCells: " + page.status().message();
    for (const auto& c : page->cells()) {
      out << c.ShortDebugString() << "\n";
      names.push_back(c.name());
    }
    if (page->next_page_token().empty()) break;
    cells.set_page_token(page->next_page_token());
  }
  for (const std::string& cell : names) {
    v1::ListSessionsRequest sessions;
    sessions.set_parent(cell);
    sessions.set_page_size(1000);
    while (true) {
      auto page = client_->ListSessions(sessions);
      if (!page.ok()) return kSnapshotFailed + "ListSessions: " + page.status().message();
      for (const auto& s : page->sessions()) {
        out << s.ShortDebugString() << "\n";
        // Points are append-only and change only by exclusion, so for the
        // 100,000-point session the session's point_count and
        // excluded_count stand for its points (listing them takes seconds).
        if (s.point_count() <= kListPointsUpTo) AppendPoints(s.name(), &out);
      }
      if (page->next_page_token().empty()) break;
      sessions.set_page_token(page->next_page_token());
    }
    v1::ListCalibrationsRequest calibrations;
    calibrations.set_parent(cell);
    calibrations.set_page_size(1000);
    calibrations.set_view(v1::FULL);
    while (true) {
      auto page = client_->ListCalibrations(calibrations);
      if (!page.ok()) return kSnapshotFailed + "ListCalibrations: " + page.status().message();
      for (v1::Calibration c : page->calibrations()) {
        if (mask_states) {
          c.clear_state();
          c.clear_rejection();
        }
        out << c.ShortDebugString() << "\n";
      }
      if (page->next_page_token().empty()) break;
      calibrations.set_page_token(page->next_page_token());
    }
    // The audit log has one event per change that happened, and none for a
    // change that failed.
    v1::ListAuditEventsRequest audit;
    audit.set_parent(cell);
    audit.set_page_size(1000);
    while (!mask_states) {
      auto page = client_->ListAuditEvents(audit);
      if (!page.ok()) return kSnapshotFailed + "ListAuditEvents: " + page.status().message();
      for (const auto& e : page->events()) out << e.ShortDebugString() << "\n";
      if (page->next_page_token().empty()) break;
      audit.set_page_token(page->next_page_token());
    }
    if (!mask_states) {
      for (const auto& e : ReadEvents(cell, events_[cell], extra_events_wait)) {
        out << e.ShortDebugString() << "\n";
      }
    }
  }
  return out.str();
}

void HostileTest::AppendPoints(const std::string& session, std::ostringstream* out) {
  v1::ListPointsRequest points;
  points.set_parent(session);
  points.set_page_size(1000);
  while (true) {
    auto page = client_->ListPoints(points);
    if (!page.ok()) {
      *out << kSnapshotFailed << "ListPoints: " << page.status().message() << "\n";
      return;
    }
    for (const auto& p : page->points()) *out << p.ShortDebugString() << "\n";
    if (page->next_page_token().empty()) return;
    points.set_page_token(page->next_page_token());
  }
}

std::vector<v1::ActivationEvent> HostileTest::ReadEvents(const std::string& cell, int expected,
                                                         std::chrono::milliseconds extra_wait) {
  std::vector<v1::ActivationEvent> events;
  v1::WatchCalibrationsRequest request;
  request.set_parent(cell);
  request.set_after_sequence(0);
  v1::ActivationEvent e;
  if (expected > 0) {
    auto watch = client_->WatchCalibrations(request, std::chrono::seconds(10));
    while (static_cast<int>(events.size()) < expected && watch->Next(&e)) events.push_back(e);
  }
  if (extra_wait.count() > 0) {
    request.set_after_sequence(events.empty() ? 0 : events.back().sequence());
    auto watch = client_->WatchCalibrations(request, extra_wait);
    while (watch->Next(&e)) events.push_back(e);
  }
  return events;
}

int HostileTest::CountAudit(const std::string& cell, const std::string& action) {
  v1::ListAuditEventsRequest r;
  r.set_parent(cell);
  r.set_page_size(1000);
  int n = 0;
  while (true) {
    auto page = client_->ListAuditEvents(r);
    if (!page.ok()) return -1;
    for (const auto& e : page->events()) n += e.action() == action ? 1 : 0;
    if (page->next_page_token().empty()) return n;
    r.set_page_token(page->next_page_token());
  }
}

std::string HostileTest::FirstDifference(const std::string& a, const std::string& b) {
  std::istringstream in_a(a), in_b(b);
  std::string line_a, line_b;
  for (int line = 1;; ++line) {
    const bool more_a = static_cast<bool>(std::getline(in_a, line_a));
    const bool more_b = static_cast<bool>(std::getline(in_b, line_b));
    if (!more_a && !more_b) return "(no difference)";
    if (!more_a) line_a = "(end)";
    if (!more_b) line_b = "(end)";
    if (line_a != line_b) {
      return "line " + std::to_string(line) + "\n  before: " + Printable(line_a, 400) +
             "\n  after:  " + Printable(line_b, 400);
    }
  }
}

bool HostileTest::ExpectServing(const std::string& what) {
  if (!server_->Alive()) {
    ADD_FAILURE() << what << ": handclaspd died; stderr:\n" << Tail(server_->stderr_text(), 40);
    return false;
  }
  const Status health = Health(health_.get());
  if (!health.ok()) {
    // Tell a dead server from a broken connection of this caller.
    auto fresh = grpc::health::v1::Health::NewStub(grpc::CreateCustomChannel(
        server_->target(), grpc::InsecureChannelCredentials(), FreshChannelArgs()));
    const Status again = Health(fresh.get());
    ADD_FAILURE() << what << ": health on the caller's connection: "
                  << handclasp::StatusCodeName(health.code()) << " \"" << health.message()
                  << "\"; on a new connection: " << handclasp::StatusCodeName(again.code()) << " \""
                  << again.message() << "\"";
  }
  auto cell = client_->GetCell("cells/c1");
  if (!cell.ok() || cell->display_name() != "hostile c1") {
    ADD_FAILURE() << what << ": a real read (GetCell cells/c1) failed: "
                  << handclasp::StatusCodeName(cell.status().code()) << " \""
                  << cell.status().message() << "\"";
  }
  return true;
}

Status HostileTest::Health(grpc::health::v1::Health::Stub* stub) {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  grpc::health::v1::HealthCheckRequest request;
  grpc::health::v1::HealthCheckResponse response;
  const grpc::Status status = stub->Check(&context, request, &response);
  if (status.ok() && response.status() != grpc::health::v1::HealthCheckResponse::SERVING) {
    return UnavailableError("health says NOT_SERVING");
  }
  return client::FromGrpcStatus(status);
}

grpc::ChannelArguments HostileTest::FreshChannelArgs() {
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  return args;
}

void HostileTest::ExpectUnchanged(const std::string& what) {
  const std::string now = Snapshot();
  if (now.find(kSnapshotFailed) != std::string::npos) {
    ADD_FAILURE() << what << ": cannot read the store back: "
                  << Printable(now.substr(now.find(kSnapshotFailed)), 300);
  } else if (now != before_) {
    ADD_FAILURE() << what << ": the store changed: " << FirstDifference(before_, now);
    before_ = now;  // report each change once
  }
}

bool HostileTest::Check(const Case& c) {
  const Status status = c.call();
  const std::string& message = status.message();
  // The observed outcome of every case, for the record.
  std::cout << "[hostile] " << c.what << " -> " << handclasp::StatusCodeName(status.code())
            << (message.empty() ? "" : " \"" + Printable(message, 100) + "\"") << "\n";
  // One line per broken expectation, so that the list of failures reads as
  // the list of fixes.
  if (status.code() != c.code) {
    ADD_FAILURE() << c.what << ": want " << handclasp::StatusCodeName(c.code) << ", got "
                  << handclasp::StatusCodeName(status.code()) << " \"" << Printable(message)
                  << "\"";
  } else if (c.code != StatusCode::kOk) {
    if (message.empty()) {
      ADD_FAILURE() << c.what << ": empty message";
    } else if (message.find(c.names) == std::string::npos) {
      ADD_FAILURE() << c.what << ": the message does not name '" << c.names << "': \""
                    << Printable(message) << "\"";
    }
    if (message.size() > kMaxMessage_bytes) {
      ADD_FAILURE() << c.what << ": a " << message.size() << "-byte status message";
    }
  }
  ExpectUnchanged(c.what);
  return ExpectServing(c.what);
}

void HostileTest::CheckAll(const std::vector<Case>& cases) {
  for (const Case& c : cases) {
    if (!Check(c)) return;
  }
}

Status HostileTest::Raw(const std::string& method, const std::string& bytes,
                        std::string* response) {
  grpc::GenericStub stub(channel_);
  grpc::ClientContext context;
  // Watch is a stream: a wrongly accepted request would never end.
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(20));
  context.AddMetadata("x-handclasp-actor", "hostile-test");
  grpc::Slice slice(bytes);
  grpc::ByteBuffer request(&slice, 1);
  grpc::ByteBuffer reply;
  std::promise<grpc::Status> done;
  stub.UnaryCall(&context, kService + method, grpc::StubOptions(), &request, &reply,
                 [&done](grpc::Status s) { done.set_value(std::move(s)); });
  const grpc::Status status = done.get_future().get();
  if (response != nullptr && status.ok()) {
    std::vector<grpc::Slice> slices;
    (void)reply.Dump(&slices);
    response->clear();
    for (const auto& s : slices) {
      response->append(reinterpret_cast<const char*>(s.begin()), s.size());
    }
  }
  return client::FromGrpcStatus(status);
}

Case HostileTest::RawCase(std::string what, std::string method, std::string bytes, StatusCode code,
                          std::string names) {
  return Case{
      std::move(what),
      [this, method = std::move(method), bytes = std::move(bytes)] { return Raw(method, bytes); },
      code, std::move(names)};
}

Status HostileTest::Watch(const v1::WatchCalibrationsRequest& request) {
  auto watch = client_->WatchCalibrations(request, std::chrono::seconds(5));
  v1::ActivationEvent e;
  while (watch->Next(&e)) {
  }
  return watch->Finish();
}

std::vector<Case> HostileTest::NameCases(const std::string& label, const std::string& cell_id,
                                         const std::string& cell_name,
                                         const std::string& session_name,
                                         const std::string& point_name,
                                         const std::string& calibration_name, StatusCode code) {
  std::vector<Case> cases;
  auto add = [&](const std::string& method, const std::string& field,
                 std::function<Status()> call) {
    cases.push_back(Case{method + "." + field + " = " + label, std::move(call), code, field});
  };
  if (!cell_id.empty()) {
    add("CreateCell", "cell_id",
        [this, cell_id] { return client_->CreateCell(cell_id, v1::Cell()).status(); });
  }
  if (!cell_name.empty()) {
    add("GetCell", "name", [this, cell_name] { return client_->GetCell(cell_name).status(); });
    add("CreateSession", "parent",
        [this, cell_name] { return client_->CreateSession(cell_name, v1::Session()).status(); });
    add("ListSessions", "parent", [this, cell_name] {
      v1::ListSessionsRequest r;
      r.set_parent(cell_name);
      return client_->ListSessions(r).status();
    });
    add("ListCalibrations", "parent", [this, cell_name] {
      v1::ListCalibrationsRequest r;
      r.set_parent(cell_name);
      return client_->ListCalibrations(r).status();
    });
    add("ListAuditEvents", "parent", [this, cell_name] {
      v1::ListAuditEventsRequest r;
      r.set_parent(cell_name);
      return client_->ListAuditEvents(r).status();
    });
    add("WatchCalibrations", "parent", [this, cell_name] {
      v1::WatchCalibrationsRequest r;
      r.set_parent(cell_name);
      r.set_after_sequence(0);
      return Watch(r);
    });
  }
  if (!session_name.empty()) {
    add("GetSession", "name",
        [this, session_name] { return client_->GetSession(session_name).status(); });
    add("CloseSession", "name",
        [this, session_name] { return client_->CloseSession(session_name).status(); });
    add("AddPoints", "parent", [this, session_name] {
      return client_->AddPoints(PointsRequest(session_name, 3, 50)).status();
    });
    add("ListPoints", "parent", [this, session_name] {
      v1::ListPointsRequest r;
      r.set_parent(session_name);
      return client_->ListPoints(r).status();
    });
    add("SolveSession", "name", [this, session_name] {
      v1::SolveSessionRequest r;
      r.set_name(session_name);
      return client_->SolveSession(r).status();
    });
  }
  if (!point_name.empty()) {
    add("ExcludePoint", "name",
        [this, point_name] { return client_->ExcludePoint(point_name, "hostile").status(); });
  }
  if (!calibration_name.empty()) {
    add("GetCalibration", "name",
        [this, calibration_name] { return client_->GetCalibration(calibration_name).status(); });
    add("ActivateCalibration", "name", [this, calibration_name] {
      return client_->ActivateCalibration(calibration_name, "hostile").status();
    });
    add("RejectCalibration", "name", [this, calibration_name] {
      return client_->RejectCalibration(calibration_name, "hostile").status();
    });
    add("CompareCalibrations", "name_a", [this, calibration_name] {
      v1::CompareCalibrationsRequest r;
      r.set_name_a(calibration_name);
      r.set_name_b("cells/c1/calibrations/1");
      return client_->CompareCalibrations(r).status();
    });
    add("CompareCalibrations", "name_b", [this, calibration_name] {
      v1::CompareCalibrationsRequest r;
      r.set_name_a("cells/c1/calibrations/1");
      r.set_name_b(calibration_name);
      return client_->CompareCalibrations(r).status();
    });
  }
  return cases;
}

}  // namespace handclasp::hostile
