// Hostile input through the real server: handclaspd on 127.0.0.1 with a real
// SQLite file, driven by the client library and, for bytes the library cannot
// produce (invalid UTF-8, unknown enum numbers, unknown fields, truncated or
// garbage messages), by grpc::GenericStub with hand-built wire bytes.
//
// Every case checks three things:
//   1. the specified code -- INVALID_ARGUMENT for malformed values, ids,
//      enums and strings; RESOURCE_EXHAUSTED for messages over the receive
//      limit and for the points-per-session limit; NOT_FOUND only for
//      well-formed names that do not exist -- with a message that names the
//      field (and is short: status messages travel in HTTP/2 trailers);
//   2. the store is unchanged: a snapshot through the API (cells, sessions,
//      points, calibrations with their states, the audit log, activation
//      events) taken before equals one taken after;
//   3. the server still serves: the process is alive, health says SERVING
//      and a real read works.
//
// The limits are those of the "Security and reliability" issue: 16 MiB max
// receive size, 10,000 points per AddPoints, 100,000 points per session, the
// string limits of server/service.cc, page_size < 0 refused and > 1000
// clamped. Besides: concurrent activations (and rejections) keep the
// activation log a chain, and 300 watch streams leave room for other calls.
//
// Each case prints "[hostile] <case> -> <code> <message>" on stdout, the
// record of what the server answered.
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <future>
#include <iostream>
#include <limits>
#include <map>
#include <memory>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "client/lib/client.h"
#include "core/rotation.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "tests/e2e/server_process.h"

namespace handclasp {
namespace {

using client::Client;
using client::ConnectionOptions;
using grpc::StatusCode;
using testing::ServerProcess;
using namespace std::string_literals;  // "...\0..."s keeps the NUL bytes

constexpr size_t kMaxReceive_bytes = 16u << 20;
constexpr int kMaxPointsPerRequest = 10000;
constexpr int kMaxPointsPerSession = 100000;
constexpr size_t kOneMiB = 1u << 20;
// Longer status messages are a bug of their own: they travel in HTTP/2
// trailers (a few KiB at most), so an echoed 1 MB input would turn the answer
// into a transport error.
constexpr size_t kMaxMessage_bytes = 1024;
constexpr const char* kService = "/handclasp.v1.HandclaspService/";
const std::string kSnapshotFailed = "SNAPSHOT FAILED: ";
// Sessions up to this size have their points listed in a snapshot.
constexpr int64_t kListPointsUpTo = 20000;

const double kNaN = std::numeric_limits<double>::quiet_NaN();
const double kInf = std::numeric_limits<double>::infinity();
const std::vector<std::pair<std::string, double>> kBadNumbers = {
    {"NaN", kNaN}, {"Inf", kInf}, {"-Inf", -kInf}, {"1e308", 1e308}};

// Printable and short: the first 160 bytes, non-printable bytes as \xNN.
std::string Printable(const std::string& s, size_t max = 160) {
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

// --- wire format, for the bytes the client library cannot produce ------------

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
// Enums are int32 on the wire: negative numbers take 10 bytes.
std::string EnumField(int field, int32_t value) {
  return Tag(field, 0) + Varint(static_cast<uint64_t>(static_cast<int64_t>(value)));
}

// --- points from a known pose -----------------------------------------------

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

v1::AddPointsRequest PointsRequest(const std::string& session, int n, int salt,
                                   const std::string& request_id = {}) {
  v1::AddPointsRequest request;
  request.set_parent(session);
  request.set_request_id(request_id);
  AddC1Points(n, salt, &request);
  return request;
}

// One hostile call and what it must get back.
struct Case {
  std::string what;
  std::function<grpc::Status()> call;
  StatusCode code = StatusCode::INVALID_ARGUMENT;
  // The message must contain this (the field's name; for RESOURCE_EXHAUSTED
  // from gRPC itself, its wording).
  std::string names;
};

class HostileTest : public ::testing::Test {
 protected:
  void SetUp() override {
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

  void TearDown() override {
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

  static std::string Tail(const std::string& text, int lines) {
    size_t at = text.size();
    for (int i = 0; i <= lines && at != std::string::npos && at > 0; ++i) {
      at = text.rfind('\n', at - 1);
    }
    return at == std::string::npos ? text : text.substr(at + 1);
  }

  // --- the seeded store ------------------------------------------------------
  //
  // c1 (floor:wall): session s1 OPEN with 12 points (the last one excluded),
  //   calibrations v1 SUPERSEDED, v2 ACTIVE, v3 CANDIDATE, v4 REJECTED
  //   (activation log: v1, then v2); session s2 CLOSED with 6 points.
  // c2 (floor:floor): session s3 OPEN with 8 points, no calibration.
  void Seed() {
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
    ASSERT_TRUE(s1.ok()) << s1.status().error_message();
    s1_ = s1->name();
    auto added = client_->AddPoints(PointsRequest(s1_, 12, 1, "seed-1"));
    ASSERT_TRUE(added.ok()) << added.status().error_message();
    point_ = added->points(0).name();
    for (int v = 1; v <= 4; ++v) {
      if (v == 2) {
        ASSERT_TRUE(client_->ExcludePoint(added->points(11).name(), "bumped").ok());
      }
      v1::SolveSessionRequest solve;
      solve.set_name(s1_);
      solve.set_label("seed v" + std::to_string(v));
      auto c = client_->SolveSession(solve);
      ASSERT_TRUE(c.ok()) << c.status().error_message();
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

  // --- snapshot through the API ----------------------------------------------

  // Every cell, session, point, calibration (FULL view), audit event and
  // activation event, one resource a line. With mask_states the
  // calibrations' states, rejections, audit and activation events are left
  // out (for the tests that activate and reject).
  // `extra_events_wait`: how long to wait for events beyond events_'s count.
  std::string Snapshot(bool mask_states = false,
                       std::chrono::milliseconds extra_events_wait = std::chrono::milliseconds(0)) {
    std::ostringstream out;
    v1::ListCellsRequest cells;
    cells.set_page_size(1000);
    std::vector<std::string> names;
    while (true) {
      auto page = client_->ListCells(cells);
      if (!page.ok()) return kSnapshotFailed + "ListCells: " + page.status().error_message();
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
        if (!page.ok()) return kSnapshotFailed + "ListSessions: " + page.status().error_message();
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
        if (!page.ok())
          return kSnapshotFailed + "ListCalibrations: " + page.status().error_message();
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
        if (!page.ok())
          return kSnapshotFailed + "ListAuditEvents: " + page.status().error_message();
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

  void AppendPoints(const std::string& session, std::ostringstream* out) {
    v1::ListPointsRequest points;
    points.set_parent(session);
    points.set_page_size(1000);
    while (true) {
      auto page = client_->ListPoints(points);
      if (!page.ok()) {
        *out << kSnapshotFailed << "ListPoints: " << page.status().error_message() << "\n";
        return;
      }
      for (const auto& p : page->points()) *out << p.ShortDebugString() << "\n";
      if (page->next_page_token().empty()) return;
      points.set_page_token(page->next_page_token());
    }
  }

  // The first `expected` events of the cell's log, then whatever else arrives
  // within `extra_wait` (a watch cannot say "that was all").
  std::vector<v1::ActivationEvent> ReadEvents(const std::string& cell, int expected,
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

  // How many of the cell's audit events have this action.
  int CountAudit(const std::string& cell, const std::string& action) {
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

  static std::string FirstDifference(const std::string& a, const std::string& b) {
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

  // --- the three checks --------------------------------------------------------

  // False when the server is gone (the caller stops: every later case would
  // only time out).
  bool ExpectServing(const std::string& what) {
    if (!server_->Alive()) {
      ADD_FAILURE() << what << ": handclaspd died; stderr:\n" << Tail(server_->stderr_text(), 40);
      return false;
    }
    const grpc::Status health = Health(health_.get());
    if (!health.ok()) {
      // Tell a dead server from a broken connection of this caller.
      auto fresh = grpc::health::v1::Health::NewStub(grpc::CreateCustomChannel(
          server_->target(), grpc::InsecureChannelCredentials(), FreshChannelArgs()));
      const grpc::Status again = Health(fresh.get());
      ADD_FAILURE() << what << ": health on the caller's connection: "
                    << client::StatusCodeName(health.error_code()) << " \""
                    << health.error_message()
                    << "\"; on a new connection: " << client::StatusCodeName(again.error_code())
                    << " \"" << again.error_message() << "\"";
    }
    auto cell = client_->GetCell("cells/c1");
    if (!cell.ok() || cell->display_name() != "hostile c1") {
      ADD_FAILURE() << what << ": a real read (GetCell cells/c1) failed: "
                    << client::StatusCodeName(cell.code()) << " \"" << cell.status().error_message()
                    << "\"";
    }
    return true;
  }

  // OK when health says SERVING.
  static grpc::Status Health(grpc::health::v1::Health::Stub* stub) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    grpc::health::v1::HealthCheckRequest request;
    grpc::health::v1::HealthCheckResponse response;
    grpc::Status status = stub->Check(&context, request, &response);
    if (status.ok() && response.status() != grpc::health::v1::HealthCheckResponse::SERVING) {
      status = grpc::Status(StatusCode::UNAVAILABLE, "health says NOT_SERVING");
    }
    return status;
  }

  // A channel of its own connection (gRPC shares connections between
  // channels with equal arguments).
  static grpc::ChannelArguments FreshChannelArgs() {
    grpc::ChannelArguments args;
    args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
    return args;
  }

  void ExpectUnchanged(const std::string& what) {
    const std::string now = Snapshot();
    if (now.find(kSnapshotFailed) != std::string::npos) {
      ADD_FAILURE() << what << ": cannot read the store back: "
                    << Printable(now.substr(now.find(kSnapshotFailed)), 300);
    } else if (now != before_) {
      ADD_FAILURE() << what << ": the store changed: " << FirstDifference(before_, now);
      before_ = now;  // report each change once
    }
  }

  // Runs one case and checks code, message, store and server. False when the
  // server is gone.
  bool Check(const Case& c) {
    const grpc::Status status = c.call();
    const std::string& message = status.error_message();
    // The observed outcome of every case, for the record.
    std::cout << "[hostile] " << c.what << " -> " << client::StatusCodeName(status.error_code())
              << (message.empty() ? "" : " \"" + Printable(message, 100) + "\"") << "\n";
    // One line per broken expectation, so that the list of failures reads as
    // the list of fixes.
    if (status.error_code() != c.code) {
      ADD_FAILURE() << c.what << ": want " << client::StatusCodeName(c.code) << ", got "
                    << client::StatusCodeName(status.error_code()) << " \"" << Printable(message)
                    << "\"";
    } else if (c.code != StatusCode::OK) {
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

  void CheckAll(const std::vector<Case>& cases) {
    for (const Case& c : cases) {
      if (!Check(c)) return;
    }
  }

  // --- calls -------------------------------------------------------------------

  // A unary call with hand-built request bytes.
  grpc::Status Raw(const std::string& method, const std::string& bytes,
                   std::string* response = nullptr) {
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
    grpc::Status status = done.get_future().get();
    if (response != nullptr && status.ok()) {
      std::vector<grpc::Slice> slices;
      (void)reply.Dump(&slices);
      response->clear();
      for (const auto& s : slices) {
        response->append(reinterpret_cast<const char*>(s.begin()), s.size());
      }
    }
    return status;
  }

  Case RawCase(std::string what, std::string method, std::string bytes, StatusCode code,
               std::string names) {
    return Case{
        std::move(what),
        [this, method = std::move(method), bytes = std::move(bytes)] { return Raw(method, bytes); },
        code, std::move(names)};
  }

  grpc::Status Watch(const v1::WatchCalibrationsRequest& request) {
    auto watch = client_->WatchCalibrations(request, std::chrono::seconds(5));
    v1::ActivationEvent e;
    while (watch->Next(&e)) {
    }
    return watch->Finish();
  }

  // One case per method that takes a resource name, with `name` in it (and
  // everything else valid), plus CreateCell with `cell_id` as the id.
  std::vector<Case> NameCases(const std::string& label, const std::string& cell_id,
                              const std::string& cell_name, const std::string& session_name,
                              const std::string& point_name, const std::string& calibration_name,
                              StatusCode code) {
    std::vector<Case> cases;
    auto add = [&](const std::string& method, const std::string& field,
                   std::function<grpc::Status()> call) {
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

  std::string dir_;
  std::unique_ptr<ServerProcess> server_;
  std::unique_ptr<Client> client_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::HandclaspService::Stub> stub_;
  std::unique_ptr<grpc::health::v1::Health::Stub> health_;
  std::string s1_, s2_, s3_;           // session names (see Seed)
  std::string point_;                  // the first point of s1
  std::map<std::string, int> events_;  // activation events per cell
  std::string before_;                 // the snapshot every case compares with
};

// --- empty requests ------------------------------------------------------------

TEST_F(HostileTest, EmptyRequestsForEveryMethod) {
  // Written out per method: the request types differ.
  auto call = [this](auto fn) -> std::function<grpc::Status()> {
    return [this, fn] {
      grpc::ClientContext context;
      context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
      return fn(stub_.get(), &context);
    };
  };
  using Stub = v1::HandclaspService::Stub;
  using Ctx = grpc::ClientContext;
  const StatusCode kInvalid = StatusCode::INVALID_ARGUMENT;
  std::vector<Case> cases = {
      {"CreateCell({})", call([](Stub* s, Ctx* c) {
         v1::Cell r;
         return s->CreateCell(c, v1::CreateCellRequest(), &r);
       }),
       kInvalid, "cell_id"},
      {"GetCell({})", call([](Stub* s, Ctx* c) {
         v1::Cell r;
         return s->GetCell(c, v1::GetCellRequest(), &r);
       }),
       kInvalid, "name"},
      // An empty ListCells is a valid request: the first page.
      {"ListCells({})", call([](Stub* s, Ctx* c) {
         v1::ListCellsResponse r;
         return s->ListCells(c, v1::ListCellsRequest(), &r);
       }),
       StatusCode::OK, ""},
      {"CreateSession({})", call([](Stub* s, Ctx* c) {
         v1::Session r;
         return s->CreateSession(c, v1::CreateSessionRequest(), &r);
       }),
       kInvalid, "parent"},
      {"GetSession({})", call([](Stub* s, Ctx* c) {
         v1::Session r;
         return s->GetSession(c, v1::GetSessionRequest(), &r);
       }),
       kInvalid, "name"},
      {"ListSessions({})", call([](Stub* s, Ctx* c) {
         v1::ListSessionsResponse r;
         return s->ListSessions(c, v1::ListSessionsRequest(), &r);
       }),
       kInvalid, "parent"},
      {"CloseSession({})", call([](Stub* s, Ctx* c) {
         v1::Session r;
         return s->CloseSession(c, v1::CloseSessionRequest(), &r);
       }),
       kInvalid, "name"},
      {"AddPoints({})", call([](Stub* s, Ctx* c) {
         v1::AddPointsResponse r;
         return s->AddPoints(c, v1::AddPointsRequest(), &r);
       }),
       kInvalid, "parent"},
      {"ListPoints({})", call([](Stub* s, Ctx* c) {
         v1::ListPointsResponse r;
         return s->ListPoints(c, v1::ListPointsRequest(), &r);
       }),
       kInvalid, "parent"},
      {"ExcludePoint({})", call([](Stub* s, Ctx* c) {
         v1::Point r;
         return s->ExcludePoint(c, v1::ExcludePointRequest(), &r);
       }),
       kInvalid, "name"},
      {"SolveSession({})", call([](Stub* s, Ctx* c) {
         v1::Calibration r;
         return s->SolveSession(c, v1::SolveSessionRequest(), &r);
       }),
       kInvalid, "name"},
      {"ListCalibrations({})", call([](Stub* s, Ctx* c) {
         v1::ListCalibrationsResponse r;
         return s->ListCalibrations(c, v1::ListCalibrationsRequest(), &r);
       }),
       kInvalid, "parent"},
      {"GetCalibration({})", call([](Stub* s, Ctx* c) {
         v1::Calibration r;
         return s->GetCalibration(c, v1::GetCalibrationRequest(), &r);
       }),
       kInvalid, "name"},
      {"ActivateCalibration({})", call([](Stub* s, Ctx* c) {
         v1::Calibration r;
         return s->ActivateCalibration(c, v1::ActivateCalibrationRequest(), &r);
       }),
       kInvalid, "name"},
      {"RejectCalibration({})", call([](Stub* s, Ctx* c) {
         v1::Calibration r;
         return s->RejectCalibration(c, v1::RejectCalibrationRequest(), &r);
       }),
       kInvalid, "name"},
      {"CompareCalibrations({})", call([](Stub* s, Ctx* c) {
         v1::CompareCalibrationsResponse r;
         return s->CompareCalibrations(c, v1::CompareCalibrationsRequest(), &r);
       }),
       kInvalid, "name_a"},
      {"ListAuditEvents({})", call([](Stub* s, Ctx* c) {
         v1::ListAuditEventsResponse r;
         return s->ListAuditEvents(c, v1::ListAuditEventsRequest(), &r);
       }),
       kInvalid, "parent"},
      {"WatchCalibrations({})", call([](Stub* s, Ctx* c) {
         auto reader = s->WatchCalibrations(c, v1::WatchCalibrationsRequest());
         v1::ActivationEvent e;
         while (reader->Read(&e)) {
         }
         return reader->Finish();
       }),
       kInvalid, "parent"},
      // Empty parts of otherwise valid requests.
      {"AddPoints(no points)",
       [this] {
         v1::AddPointsRequest r;
         r.set_parent(s1_);
         return client_->AddPoints(r).status();
       },
       kInvalid, "points"},
      {"AddPoints(a default Point)",
       [this] {
         v1::AddPointsRequest r = PointsRequest(s1_, 2, 60);
         r.add_points();
         return client_->AddPoints(r).status();
       },
       kInvalid, "b1_p_mm"},
      {"ActivateCalibration(no reason)",
       [this] { return client_->ActivateCalibration("cells/c1/calibrations/3", "").status(); },
       kInvalid, "reason"},
      {"RejectCalibration(no reason)",
       [this] { return client_->RejectCalibration("cells/c1/calibrations/3", "").status(); },
       kInvalid, "reason"},
  };
  CheckAll(cases);
}

// --- NaN, Inf, -Inf, 1e308 ------------------------------------------------------

void SetAxis(v1::Vector3* v, int axis, double value) {
  if (axis == 0) v->set_x(value);
  if (axis == 1) v->set_y(value);
  if (axis == 2) v->set_z(value);
}

TEST_F(HostileTest, NonFiniteAndHugeCoordinatesInPoints) {
  std::vector<Case> cases;
  const std::string axes = "xyz";
  auto numbers = kBadNumbers;
  numbers.push_back({"100001 (past the 100 m limit)", 100001.0});
  for (const auto& [label, value] : numbers) {
    for (int frame = 1; frame <= 2; ++frame) {
      const std::string field = "b" + std::to_string(frame) + "_p_mm";
      for (int axis = 0; axis < 3; ++axis) {
        cases.push_back({"AddPoints points[1]." + field + "." + axes[axis] + " = " + label,
                         [this, frame, axis, value = value] {
                           auto r = PointsRequest(s1_, 3, 70);
                           v1::Point* p = r.mutable_points(1);
                           SetAxis(frame == 1 ? p->mutable_b1_p_mm() : p->mutable_b2_p_mm(), axis,
                                   value);
                           return client_->AddPoints(r).status();
                         },
                         StatusCode::INVALID_ARGUMENT, field});
      }
    }
  }
  // The raw controller poses kept with a point.
  for (const auto& [label, value] : kBadNumbers) {
    for (int robot = 1; robot <= 2; ++robot) {
      const std::string pose = "robot" + std::to_string(robot) + "_pose";
      for (int axis = 0; axis < 3; ++axis) {
        cases.push_back(
            {"AddPoints points[0]." + pose + ".position_mm." + axes[axis] + " = " + label,
             [this, robot, axis, value = value] {
               auto r = PointsRequest(s1_, 2, 71);
               v1::Point* p = r.mutable_points(0);
               v1::Pose* q = robot == 1 ? p->mutable_robot1_pose() : p->mutable_robot2_pose();
               q->mutable_orientation_wxyz()->set_w(1.0);
               SetAxis(q->mutable_position_mm(), axis, value);
               return client_->AddPoints(r).status();
             },
             StatusCode::INVALID_ARGUMENT, pose + ".position_mm"});
      }
      for (int component = 0; component < 4; ++component) {
        cases.push_back({"AddPoints points[0]." + pose + ".orientation_wxyz." +
                             std::string(1, "wxyz"[component]) + " = " + label,
                         [this, robot, component, value = value] {
                           auto r = PointsRequest(s1_, 2, 72);
                           v1::Point* p = r.mutable_points(0);
                           v1::Pose* q =
                               robot == 1 ? p->mutable_robot1_pose() : p->mutable_robot2_pose();
                           v1::QuaternionWxyz* o = q->mutable_orientation_wxyz();
                           o->set_w(1.0);
                           if (component == 0) o->set_w(value);
                           if (component == 1) o->set_x(value);
                           if (component == 2) o->set_y(value);
                           if (component == 3) o->set_z(value);
                           return client_->AddPoints(r).status();
                         },
                         StatusCode::INVALID_ARGUMENT, pose + ".orientation_wxyz"});
      }
    }
  }
  CheckAll(cases);
}

TEST_F(HostileTest, NonFiniteAndHugeToolOffsetsAndTilts) {
  std::vector<Case> cases;
  const std::string axes = "xyz";
  for (const auto& [label, value] : kBadNumbers) {
    for (int robot = 1; robot <= 2; ++robot) {
      const std::string r = "robot" + std::to_string(robot);
      for (int axis = 0; axis < 3; ++axis) {
        cases.push_back({"CreateCell cell." + r + ".tool_offset_mm." + axes[axis] + " = " + label,
                         [this, robot, axis, value = value] {
                           v1::Cell cell;
                           v1::Robot* rb =
                               robot == 1 ? cell.mutable_robot1() : cell.mutable_robot2();
                           rb->set_mount("floor");
                           SetAxis(rb->mutable_tool_offset_mm(), axis, value);
                           return client_->CreateCell("c9", cell).status();
                         },
                         StatusCode::INVALID_ARGUMENT, "cell." + r + ".tool_offset_mm"});
        cases.push_back(
            {"CreateSession session." + r + "_tool_offset_mm." + axes[axis] + " = " + label,
             [this, robot, axis, value = value] {
               v1::Session session;
               session.set_robot1_mount("floor");
               session.set_robot2_mount("wall");
               SetAxis(robot == 1 ? session.mutable_robot1_tool_offset_mm()
                                  : session.mutable_robot2_tool_offset_mm(),
                       axis, value);
               return client_->CreateSession("cells/c1", session).status();
             },
             StatusCode::INVALID_ARGUMENT, "session." + r + "_tool_offset_mm"});
      }
    }
  }
  // Tilts are part of the mount text.
  for (const std::string tilt :
       {"nan", "NaN", "inf", "-inf", "infinity", "1e308", "-1", "180.001", "", "90 ", "0x5a"}) {
    const std::string mount = "tilted:" + tilt;
    for (int robot = 1; robot <= 2; ++robot) {
      const std::string r = "robot" + std::to_string(robot);
      cases.push_back(
          {"CreateCell cell." + r + ".mount = '" + mount + "'",
           [this, robot, mount] {
             v1::Cell cell;
             (robot == 1 ? cell.mutable_robot1() : cell.mutable_robot2())->set_mount(mount);
             return client_->CreateCell("c9", cell).status();
           },
           StatusCode::INVALID_ARGUMENT, "cell." + r + ".mount"});
      cases.push_back({"CreateSession session." + r + "_mount = '" + mount + "'",
                       [this, robot, mount] {
                         v1::Session session;
                         session.set_robot1_mount("floor");
                         session.set_robot2_mount("floor");
                         if (robot == 1) session.set_robot1_mount(mount);
                         if (robot == 2) session.set_robot2_mount(mount);
                         return client_->CreateSession("cells/c1", session).status();
                       },
                       StatusCode::INVALID_ARGUMENT, "session." + r + "_mount"});
    }
  }
  CheckAll(cases);
}

TEST_F(HostileTest, NonFiniteAndHugeSolveAndCompareOptions) {
  std::vector<Case> cases;
  auto numbers = kBadNumbers;
  numbers.push_back({"-1", -1.0});
  for (const auto& [label, value] : numbers) {
    // Stored solves (not validate_only): a wrongly accepted option would
    // show up as a new calibration.
    auto solve = [this](std::function<void(v1::SolveOptions*)> set) {
      return [this, set] {
        v1::SolveSessionRequest r;
        r.set_name(s1_);
        set(r.mutable_options());
        return client_->SolveSession(r).status();
      };
    };
    cases.push_back(
        {"SolveSession options.tilt_deg_override = " + label,
         solve([value = value](v1::SolveOptions* o) { o->set_tilt_deg_override(value); }),
         StatusCode::INVALID_ARGUMENT, "tilt_deg_override"});
    cases.push_back({"SolveSession options.prior_sigma_mm = " + label,
                     solve([value = value](v1::SolveOptions* o) { o->set_prior_sigma_mm(value); }),
                     StatusCode::INVALID_ARGUMENT, "prior_sigma_mm"});
    cases.push_back({"SolveSession options.tilt_sigma_deg = " + label,
                     solve([value = value](v1::SolveOptions* o) { o->set_tilt_sigma_deg(value); }),
                     StatusCode::INVALID_ARGUMENT, "tilt_sigma_deg"});
    cases.push_back({"CompareCalibrations workspace_radius_mm = " + label,
                     [this, value = value] {
                       v1::CompareCalibrationsRequest r;
                       r.set_name_a("cells/c1/calibrations/1");
                       r.set_name_b("cells/c1/calibrations/2");
                       r.set_workspace_radius_mm(value);
                       return client_->CompareCalibrations(r).status();
                     },
                     StatusCode::INVALID_ARGUMENT, "workspace_radius_mm"});
  }
  CheckAll(cases);
}

TEST_F(HostileTest, OutOfRangeTimesPageSizesSequencesAndTokens) {
  std::vector<Case> cases;
  struct BadTime {
    std::string label;
    int64_t seconds;
    int32_t nanos;
  };
  const std::vector<BadTime> times = {
      {"seconds = INT64_MAX", std::numeric_limits<int64_t>::max(), 0},
      {"seconds = INT64_MIN", std::numeric_limits<int64_t>::min(), 0},
      {"before year 1", -62135596801, 0},
      {"after year 9999", 253402300800, 0},
      {"nanos = -1", 0, -1},
      {"nanos = 1e9", 0, 1000000000}};
  for (const BadTime& t : times) {
    cases.push_back({"ListCalibrations since_time " + t.label,
                     [this, t] {
                       v1::ListCalibrationsRequest r;
                       r.set_parent("cells/c1");
                       r.mutable_since_time()->set_seconds(t.seconds);
                       r.mutable_since_time()->set_nanos(t.nanos);
                       return client_->ListCalibrations(r).status();
                     },
                     StatusCode::INVALID_ARGUMENT, "since_time"});
    cases.push_back({"ListCalibrations until_time " + t.label,
                     [this, t] {
                       v1::ListCalibrationsRequest r;
                       r.set_parent("cells/c1");
                       r.mutable_until_time()->set_seconds(t.seconds);
                       r.mutable_until_time()->set_nanos(t.nanos);
                       return client_->ListCalibrations(r).status();
                     },
                     StatusCode::INVALID_ARGUMENT, "until_time"});
    cases.push_back({"GetCalibration active_time " + t.label,
                     [this, t] {
                       v1::GetCalibrationRequest r;
                       r.set_name("cells/c1/calibrations/active");
                       r.mutable_active_time()->set_seconds(t.seconds);
                       r.mutable_active_time()->set_nanos(t.nanos);
                       return client_->GetCalibration(r).status();
                     },
                     StatusCode::INVALID_ARGUMENT, "active_time"});
  }
  // page_size < 0 is refused, > 1000 clamped (OK).
  for (const int32_t size :
       {-1, std::numeric_limits<int32_t>::min(), 1001, std::numeric_limits<int32_t>::max()}) {
    const StatusCode code = size < 0 ? StatusCode::INVALID_ARGUMENT : StatusCode::OK;
    const std::string label = " page_size = " + std::to_string(size);
    cases.push_back({"ListCells" + label,
                     [this, size] {
                       v1::ListCellsRequest r;
                       r.set_page_size(size);
                       return client_->ListCells(r).status();
                     },
                     code, "page_size"});
    cases.push_back({"ListSessions" + label,
                     [this, size] {
                       v1::ListSessionsRequest r;
                       r.set_parent("cells/c1");
                       r.set_page_size(size);
                       return client_->ListSessions(r).status();
                     },
                     code, "page_size"});
    cases.push_back({"ListPoints" + label,
                     [this, size] {
                       v1::ListPointsRequest r;
                       r.set_parent(s1_);
                       r.set_page_size(size);
                       return client_->ListPoints(r).status();
                     },
                     code, "page_size"});
    cases.push_back({"ListCalibrations" + label,
                     [this, size] {
                       v1::ListCalibrationsRequest r;
                       r.set_parent("cells/c1");
                       r.set_page_size(size);
                       return client_->ListCalibrations(r).status();
                     },
                     code, "page_size"});
    cases.push_back({"ListAuditEvents" + label,
                     [this, size] {
                       v1::ListAuditEventsRequest r;
                       r.set_parent("cells/c1");
                       r.set_page_size(size);
                       return client_->ListAuditEvents(r).status();
                     },
                     code, "page_size"});
  }
  for (const int64_t sequence : {int64_t{-1}, std::numeric_limits<int64_t>::min()}) {
    cases.push_back({"WatchCalibrations after_sequence = " + std::to_string(sequence),
                     [this, sequence] {
                       v1::WatchCalibrationsRequest r;
                       r.set_parent("cells/c1");
                       r.set_after_sequence(sequence);
                       return Watch(r);
                     },
                     StatusCode::INVALID_ARGUMENT, "after_sequence"});
  }
  // Page tokens: garbage, and real tokens replayed on another list.
  v1::ListSessionsRequest c1_sessions;
  c1_sessions.set_parent("cells/c1");
  c1_sessions.set_page_size(1);
  auto first_page = client_->ListSessions(c1_sessions);
  ASSERT_TRUE(first_page.ok());
  const std::string c1_token = first_page->next_page_token();
  ASSERT_FALSE(c1_token.empty());
  for (const std::string& token : {"zz"s, "0"s, "00"s, "\0"s, "../.."s, c1_token + "0"}) {
    cases.push_back({"ListSessions page_token = '" + Printable(token) + "'",
                     [this, token] {
                       v1::ListSessionsRequest r;
                       r.set_parent("cells/c1");
                       r.set_page_token(token);
                       return client_->ListSessions(r).status();
                     },
                     StatusCode::INVALID_ARGUMENT, "page_token"});
  }
  cases.push_back({"ListSessions of c2 with a page_token of c1's list",
                   [this, c1_token] {
                     v1::ListSessionsRequest r;
                     r.set_parent("cells/c2");
                     r.set_page_token(c1_token);
                     return client_->ListSessions(r).status();
                   },
                   StatusCode::INVALID_ARGUMENT, "page_token"});
  cases.push_back({"ListCalibrations with a ListSessions page_token",
                   [this, c1_token] {
                     v1::ListCalibrationsRequest r;
                     r.set_parent("cells/c1");
                     r.set_page_token(c1_token);
                     return client_->ListCalibrations(r).status();
                   },
                   StatusCode::INVALID_ARGUMENT, "page_token"});
  CheckAll(cases);
}

// --- bytes the client library cannot produce -------------------------------------

TEST_F(HostileTest, UnknownEnumValues) {
  std::vector<Case> cases;
  v1::SolveSessionRequest solve;
  solve.set_name(s1_);
  v1::ListCalibrationsRequest list;
  list.set_parent("cells/c1");
  for (const int32_t value :
       {5, 99, -1, std::numeric_limits<int32_t>::max(), std::numeric_limits<int32_t>::min()}) {
    const std::string v = std::to_string(value);
    // A second occurrence of a message field merges into the first.
    cases.push_back(RawCase("SolveSession options.estimator = " + v, "SolveSession",
                            solve.SerializeAsString() + LenField(2, EnumField(1, value)),
                            StatusCode::INVALID_ARGUMENT, "estimator"));
    cases.push_back(RawCase("ListCalibrations state = " + v, "ListCalibrations",
                            list.SerializeAsString() + EnumField(6, value),
                            StatusCode::INVALID_ARGUMENT, "state"));
    cases.push_back(RawCase("ListCalibrations view = " + v, "ListCalibrations",
                            list.SerializeAsString() + EnumField(7, value),
                            StatusCode::INVALID_ARGUMENT, "view"));
  }
  CheckAll(cases);
}

TEST_F(HostileTest, UnknownFieldsAreIgnored) {
  auto reference = client_->GetCell("cells/c1");
  ASSERT_TRUE(reference.ok());
  v1::GetCellRequest get;
  get.set_name("cells/c1");
  const std::string base = get.SerializeAsString();
  // Unknown fields are skipped (forward compatibility): same answer as without.
  auto same_cell = [this, reference = *reference](const std::string& bytes) {
    return [this, reference, bytes] {
      std::string reply;
      grpc::Status status = Raw("GetCell", bytes, &reply);
      v1::Cell cell;
      if (status.ok()) {
        EXPECT_TRUE(cell.ParseFromString(reply));
        EXPECT_EQ(cell.ShortDebugString(), reference.ShortDebugString());
      }
      return status;
    };
  };
  std::vector<Case> cases = {
      {"GetCell + unknown varint field 1000", same_cell(base + Tag(1000, 0) + Varint(1)),
       StatusCode::OK, ""},
      {"GetCell + unknown fixed64 and fixed32 fields",
       same_cell(base + Tag(77, 1) + std::string(8, '\x01') + Tag(78, 5) + std::string(4, '\x02')),
       StatusCode::OK, ""},
      {"GetCell + unknown 1 MB length-delimited field",
       same_cell(base + LenField(4242, std::string(kOneMiB, 'u'))), StatusCode::OK, ""},
      {"GetCell + unknown field before the name", same_cell(Tag(9, 0) + Varint(7) + base),
       StatusCode::OK, ""},
      // A string field with the wrong wire type is an unknown field too; the
      // name that counts is the valid one.
      {"GetCell + field 1 as a varint", same_cell(base + Tag(1, 0) + Varint(5)), StatusCode::OK,
       ""},
      // proto3: the last occurrence of a field wins, so a proxy that checks
      // the first one is fooled -- the server must check the one it uses.
      {"GetCell name twice, the valid one last", same_cell(LenField(1, "cells/../../etc") + base),
       StatusCode::OK, ""},
      RawCase("GetCell name twice, the bad one last", "GetCell", base + LenField(1, "cells/../c2"),
              StatusCode::INVALID_ARGUMENT, "name"),
  };
  // Inside nested messages, and validate_only still stores nothing.
  v1::SolveSessionRequest solve;
  solve.set_name(s1_);
  solve.set_validate_only(true);
  cases.push_back(RawCase("SolveSession validate_only + unknown fields in options", "SolveSession",
                          solve.SerializeAsString() + LenField(2, Tag(99, 0) + Varint(1)),
                          StatusCode::OK, ""));
  v1::ListCalibrationsRequest list;
  list.set_parent("cells/c1");
  list.set_view(v1::FULL);
  cases.push_back(RawCase("ListCalibrations + unknown field 15", "ListCalibrations",
                          list.SerializeAsString() + Tag(15, 0) + Varint(3), StatusCode::OK, ""));
  CheckAll(cases);
}

TEST_F(HostileTest, TruncatedAndGarbageMessages) {
  v1::GetCellRequest get;
  get.set_name("cells/c1");
  const std::string valid_get = get.SerializeAsString();
  const std::string valid_add = PointsRequest(s1_, 2, 80, "garbage-1").SerializeAsString();
  v1::ActivateCalibrationRequest activate;
  activate.set_name("cells/c1/calibrations/3");
  activate.set_reason("garbage");
  const std::string valid_activate = activate.SerializeAsString();
  const std::vector<std::pair<std::string, std::string>> garbage = {
      {"a string cut short", Tag(1, 2) + Varint(50) + "cells/c1"},
      {"wire type 7", "\x0f"},
      {"wire type 6", "\x0e\x01"},
      {"an end-group with no start", "\x0c"},
      {"a group never ended", "\x0b\x08\x01"},
      {"an 11-byte varint", Tag(1, 0) + std::string(10, '\xff') + "\x01"},
      {"field number 0", "\x02\x01x"},
      {"a length over 2 GiB", Tag(1, 2) + Varint(0xffffffffu) + "x"},
      {"64 bytes of 0xff", std::string(64, '\xff')},
      {"0xdeadbeef", "\xde\xad\xbe\xef"},
  };
  std::vector<Case> cases;
  for (const auto& [label, bytes] : garbage) {
    for (const std::string method : {"GetCell", "CreateCell", "AddPoints", "SolveSession",
                                     "ActivateCalibration", "WatchCalibrations"}) {
      // A parse failure cannot name a field; it must say the request is bad.
      cases.push_back(
          RawCase(method + " " + label, method, bytes, StatusCode::INVALID_ARGUMENT, "request"));
    }
  }
  // Valid messages with a bad tail or a cut-short nested message.
  cases.push_back(RawCase("GetCell valid + 0xff", "GetCell", valid_get + "\xff",
                          StatusCode::INVALID_ARGUMENT, "request"));
  cases.push_back(RawCase("AddPoints valid, cut in the middle of a point", "AddPoints",
                          valid_add.substr(0, valid_add.size() - 5), StatusCode::INVALID_ARGUMENT,
                          "request"));
  cases.push_back(RawCase("AddPoints valid + a point whose length runs past the end", "AddPoints",
                          valid_add + Tag(2, 2) + Varint(40) + std::string(10, '\x09'),
                          StatusCode::INVALID_ARGUMENT, "request"));
  cases.push_back(
      RawCase("ActivateCalibration valid, last byte cut", "ActivateCalibration",
              valid_activate.substr(0, valid_activate.size() - 1) + Tag(2, 2) + Varint(9),
              StatusCode::INVALID_ARGUMENT, "request"));
  CheckAll(cases);
}

TEST_F(HostileTest, InvalidUtf8InEveryStringField) {
  // Overlong '/' (C0 AF), a lone continuation byte, a UTF-16 surrogate, 0xFF.
  const std::vector<std::pair<std::string, std::string>> bad = {
      {"overlong '/'", "\xc0\xaf..\xc0\xaf"},
      {"lone continuation byte", "\x80"},
      {"surrogate", "\xed\xa0\x80"},
      {"0xff", "\xff"},
  };
  struct Field {
    std::string method;
    std::string base;                                     // a valid request
    std::function<std::string(const std::string&)> wrap;  // the field, set to a value
    std::string prefix;                                   // valid start of the value
    std::string names;
  };
  v1::CreateCellRequest create;
  create.set_cell_id("c9");
  create.mutable_cell()->mutable_robot1()->set_mount("floor");
  create.mutable_cell()->mutable_robot2()->set_mount("wall");
  auto in_cell = [](int field) {
    return [field](const std::string& v) { return LenField(2, LenField(field, v)); };
  };
  auto in_robot = [](int robot, int field) {
    return [robot, field](const std::string& v) {
      return LenField(2, LenField(robot == 1 ? 3 : 4, LenField(field, v)));
    };
  };
  auto top = [](int field) { return [field](const std::string& v) { return LenField(field, v); }; };
  auto in_session = [](int field) {
    return [field](const std::string& v) { return LenField(2, LenField(field, v)); };
  };
  v1::CreateSessionRequest create_session;
  create_session.set_parent("cells/c1");
  v1::GetCellRequest get_cell;
  get_cell.set_name("cells/c1");
  v1::ListSessionsRequest list_sessions;
  list_sessions.set_parent("cells/c1");
  const std::string add = PointsRequest(s1_, 2, 90, "utf8-1").SerializeAsString();
  v1::ListPointsRequest list_points;
  list_points.set_parent(s1_);
  v1::ExcludePointRequest exclude;
  exclude.set_name(point_);
  exclude.set_reason("utf8");
  v1::SolveSessionRequest solve;
  solve.set_name(s1_);
  v1::ListCalibrationsRequest list_calibrations;
  list_calibrations.set_parent("cells/c1");
  v1::ListAuditEventsRequest audit;
  audit.set_parent("cells/c1");
  v1::ActivateCalibrationRequest activate;
  activate.set_name("cells/c1/calibrations/3");
  activate.set_reason("utf8");
  v1::CompareCalibrationsRequest compare;
  compare.set_name_a("cells/c1/calibrations/1");
  compare.set_name_b("cells/c1/calibrations/2");
  v1::WatchCalibrationsRequest watch;
  watch.set_parent("cells/c1");
  watch.set_after_sequence(0);
  const std::vector<Field> fields = {
      {"CreateCell", create.SerializeAsString(), top(1), "c9", "cell_id"},
      {"CreateCell", create.SerializeAsString(), in_cell(2), "cell ", "cell.display_name"},
      {"CreateCell", create.SerializeAsString(), in_cell(6), "notes ", "cell.description"},
      {"CreateCell", create.SerializeAsString(), in_robot(1, 1), "R1 ", "cell.robot1.display_name"},
      {"CreateCell", create.SerializeAsString(), in_robot(1, 2), "IRB ", "cell.robot1.model"},
      {"CreateCell", create.SerializeAsString(), in_robot(2, 3), "wall", "cell.robot2.mount"},
      {"GetCell", get_cell.SerializeAsString(), top(1), "cells/c1", "name"},
      {"ListCells", "", top(2), "", "page_token"},
      {"CreateSession", create_session.SerializeAsString(), top(1), "cells/c1", "parent"},
      {"CreateSession", create_session.SerializeAsString(), in_session(3), "floor",
       "session.robot1_mount"},
      {"CreateSession", create_session.SerializeAsString(), in_session(8), "notes ",
       "session.description"},
      {"GetSession", "", top(1), s1_, "name"},
      {"ListSessions", list_sessions.SerializeAsString(), top(1), "cells/c1", "parent"},
      {"ListSessions", list_sessions.SerializeAsString(), top(3), "", "page_token"},
      {"CloseSession", "", top(1), s1_, "name"},
      {"AddPoints", add, top(1), s1_, "parent"},
      {"AddPoints", add, top(3), "id-", "request_id"},
      {"AddPoints", add, top(4), "pc ", "source"},
      {"ListPoints", list_points.SerializeAsString(), top(1), s1_, "parent"},
      {"ListPoints", list_points.SerializeAsString(), top(3), "", "page_token"},
      {"ExcludePoint", exclude.SerializeAsString(), top(1), point_, "name"},
      {"ExcludePoint", exclude.SerializeAsString(), top(2), "why ", "reason"},
      {"SolveSession", solve.SerializeAsString(), top(1), s1_, "name"},
      {"SolveSession", solve.SerializeAsString(), top(4), "label ", "label"},
      {"ListCalibrations", list_calibrations.SerializeAsString(), top(1), "cells/c1", "parent"},
      {"ListCalibrations", list_calibrations.SerializeAsString(), top(3), "", "page_token"},
      {"ListAuditEvents", audit.SerializeAsString(), top(1), "cells/c1", "parent"},
      {"ListAuditEvents", audit.SerializeAsString(), top(3), "", "page_token"},
      {"GetCalibration", "", top(1), "cells/c1/calibrations/1", "name"},
      {"ActivateCalibration", activate.SerializeAsString(), top(1), "cells/c1/calibrations/3",
       "name"},
      {"ActivateCalibration", activate.SerializeAsString(), top(2), "why ", "reason"},
      {"RejectCalibration", activate.SerializeAsString(), top(1), "cells/c1/calibrations/3",
       "name"},
      {"RejectCalibration", activate.SerializeAsString(), top(2), "why ", "reason"},
      {"CompareCalibrations", compare.SerializeAsString(), top(1), "cells/c1/calibrations/1",
       "name_a"},
      {"CompareCalibrations", compare.SerializeAsString(), top(2), "cells/c1/calibrations/2",
       "name_b"},
      {"WatchCalibrations", watch.SerializeAsString(), top(1), "cells/c1", "parent"},
  };
  std::vector<Case> cases;
  for (const Field& f : fields) {
    for (const auto& [label, bytes] : bad) {
      // Appended after the valid request: the last occurrence wins. Protobuf
      // refuses the whole message before any handler runs, so the message
      // names the cause (UTF-8) and the method, not the field.
      cases.push_back(RawCase(f.method + " " + f.names + " with " + label, f.method,
                              f.base + f.wrap(f.prefix + bytes), StatusCode::INVALID_ARGUMENT,
                              "not valid UTF-8"));
    }
  }
  CheckAll(cases);
}

// --- 1 MB strings -----------------------------------------------------------------

TEST_F(HostileTest, OneMegabyteStringsInEveryStringField) {
  const std::string big(kOneMiB, 'a');
  const std::string digits(kOneMiB, '1');
  std::vector<Case> cases;
  auto cell_with = [this](std::function<void(v1::Cell*)> set) {
    return [this, set] {
      v1::Cell cell;
      cell.mutable_robot1()->set_mount("floor");
      cell.mutable_robot2()->set_mount("wall");
      set(&cell);
      return client_->CreateCell("c9", cell).status();
    };
  };
  cases.push_back({"CreateCell cell_id = 1 MB",
                   [this, big] { return client_->CreateCell(big, v1::Cell()).status(); },
                   StatusCode::INVALID_ARGUMENT, "cell_id"});
  cases.push_back({"CreateCell cell.display_name = 1 MB",
                   cell_with([big](v1::Cell* c) { c->set_display_name(big); }),
                   StatusCode::INVALID_ARGUMENT, "cell.display_name"});
  cases.push_back({"CreateCell cell.description = 1 MB",
                   cell_with([big](v1::Cell* c) { c->set_description(big); }),
                   StatusCode::INVALID_ARGUMENT, "cell.description"});
  for (int robot = 1; robot <= 2; ++robot) {
    const std::string r = "cell.robot" + std::to_string(robot);
    auto robot_of = [robot](v1::Cell* c) {
      return robot == 1 ? c->mutable_robot1() : c->mutable_robot2();
    };
    cases.push_back(
        {"CreateCell " + r + ".display_name = 1 MB",
         cell_with([big, robot_of](v1::Cell* c) { robot_of(c)->set_display_name(big); }),
         StatusCode::INVALID_ARGUMENT, r + ".display_name"});
    cases.push_back({"CreateCell " + r + ".model = 1 MB",
                     cell_with([big, robot_of](v1::Cell* c) { robot_of(c)->set_model(big); }),
                     StatusCode::INVALID_ARGUMENT, r + ".model"});
    cases.push_back({"CreateCell " + r + ".mount = 1 MB",
                     cell_with([big, robot_of](v1::Cell* c) { robot_of(c)->set_mount(big); }),
                     StatusCode::INVALID_ARGUMENT, r + ".mount"});
    cases.push_back(
        {"CreateCell " + r + ".mount = tilted:<1 MB of digits>",
         cell_with([digits, robot_of](v1::Cell* c) { robot_of(c)->set_mount("tilted:" + digits); }),
         StatusCode::INVALID_ARGUMENT, r + ".mount"});
  }
  cases.push_back({"ListCells page_token = 1 MB",
                   [this, big] {
                     v1::ListCellsRequest r;
                     r.set_page_token(big);
                     return client_->ListCells(r).status();
                   },
                   StatusCode::INVALID_ARGUMENT, "page_token"});
  auto session_with = [this](std::function<void(v1::Session*)> set) {
    return [this, set] {
      v1::Session session;
      set(&session);
      return client_->CreateSession("cells/c1", session).status();
    };
  };
  cases.push_back({"CreateSession session.robot1_mount = 1 MB",
                   session_with([big](v1::Session* s) { s->set_robot1_mount(big); }),
                   StatusCode::INVALID_ARGUMENT, "session.robot1_mount"});
  cases.push_back({"CreateSession session.robot2_mount = 1 MB",
                   session_with([big](v1::Session* s) { s->set_robot2_mount(big); }),
                   StatusCode::INVALID_ARGUMENT, "session.robot2_mount"});
  cases.push_back({"CreateSession session.description = 1 MB",
                   session_with([big](v1::Session* s) { s->set_description(big); }),
                   StatusCode::INVALID_ARGUMENT, "session.description"});
  cases.push_back({"ListSessions page_token = 1 MB",
                   [this, big] {
                     v1::ListSessionsRequest r;
                     r.set_parent("cells/c1");
                     r.set_page_token(big);
                     return client_->ListSessions(r).status();
                   },
                   StatusCode::INVALID_ARGUMENT, "page_token"});
  cases.push_back(
      {"AddPoints request_id = 1 MB",
       [this, big] { return client_->AddPoints(PointsRequest(s1_, 2, 100, big)).status(); },
       StatusCode::INVALID_ARGUMENT, "request_id"});
  cases.push_back({"AddPoints source = 1 MB",
                   [this, big] {
                     auto r = PointsRequest(s1_, 2, 101);
                     r.set_source(big);
                     return client_->AddPoints(r).status();
                   },
                   StatusCode::INVALID_ARGUMENT, "source"});
  cases.push_back({"ListPoints page_token = 1 MB",
                   [this, big] {
                     v1::ListPointsRequest r;
                     r.set_parent(s1_);
                     r.set_page_token(big);
                     return client_->ListPoints(r).status();
                   },
                   StatusCode::INVALID_ARGUMENT, "page_token"});
  cases.push_back({"ExcludePoint reason = 1 MB",
                   [this, big] { return client_->ExcludePoint(point_, big).status(); },
                   StatusCode::INVALID_ARGUMENT, "reason"});
  cases.push_back({"SolveSession label = 1 MB",
                   [this, big] {
                     v1::SolveSessionRequest r;
                     r.set_name(s1_);
                     r.set_label(big);
                     return client_->SolveSession(r).status();
                   },
                   StatusCode::INVALID_ARGUMENT, "label"});
  cases.push_back({"ListAuditEvents page_token = 1 MB",
                   [this, big] {
                     v1::ListAuditEventsRequest r;
                     r.set_parent("cells/c1");
                     r.set_page_token(big);
                     return client_->ListAuditEvents(r).status();
                   },
                   StatusCode::INVALID_ARGUMENT, "page_token"});
  cases.push_back({"ListCalibrations page_token = 1 MB",
                   [this, big] {
                     v1::ListCalibrationsRequest r;
                     r.set_parent("cells/c1");
                     r.set_page_token(big);
                     return client_->ListCalibrations(r).status();
                   },
                   StatusCode::INVALID_ARGUMENT, "page_token"});
  cases.push_back({"ActivateCalibration reason = 1 MB",
                   [this, big] {
                     return client_->ActivateCalibration("cells/c1/calibrations/3", big).status();
                   },
                   StatusCode::INVALID_ARGUMENT, "reason"});
  cases.push_back(
      {"RejectCalibration reason = 1 MB",
       [this, big] { return client_->RejectCalibration("cells/c1/calibrations/3", big).status(); },
       StatusCode::INVALID_ARGUMENT, "reason"});
  // Names: 1 MB in the place of each id.
  const std::string session_id = s1_.substr(s1_.rfind('/') + 1);
  for (const Case& c : NameCases("1 MB", "", "cells/" + big, "cells/c1/sessions/" + digits,
                                 s1_ + "/points/" + digits, "cells/c1/calibrations/" + digits,
                                 StatusCode::INVALID_ARGUMENT)) {
    cases.push_back(c);
  }
  for (const Case& c :
       NameCases("1 MB cell id", "", "", "cells/" + big + "/sessions/" + session_id,
                 "cells/" + big + "/sessions/" + session_id + "/points/1",
                 "cells/" + big + "/calibrations/1", StatusCode::INVALID_ARGUMENT)) {
    cases.push_back(c);
  }
  CheckAll(cases);
}

// Output-only fields of request messages are ignored: not refused, but never
// stored either (1 MB of "name" or "actor" must not land in the database).
TEST_F(HostileTest, OneMegabyteOutputOnlyFieldsAreIgnoredNotStored) {
  const std::string big(kOneMiB, 'o');
  v1::Cell cell;
  cell.set_name(big);
  cell.set_created_by(big);
  cell.mutable_create_time()->set_seconds(1);
  cell.mutable_robot1()->set_mount("floor");
  cell.mutable_robot2()->set_mount("wall");
  auto created = client_->CreateCell("c9", cell);
  ASSERT_TRUE(created.ok()) << created.status().error_message();
  EXPECT_EQ(created->name(), "cells/c9");
  EXPECT_EQ(created->created_by(), "hostile-test");

  v1::Session session;
  session.set_name(big);
  session.set_opened_by(big);
  session.set_closed_by(big);
  session.set_state(v1::Session::CLOSED);
  session.set_point_count(1'000'000);
  auto opened = client_->CreateSession("cells/c9", session);
  ASSERT_TRUE(opened.ok()) << opened.status().error_message();
  EXPECT_EQ(opened->state(), v1::Session::OPEN);
  EXPECT_EQ(opened->opened_by(), "hostile-test");
  EXPECT_EQ(opened->point_count(), 0);

  // One output-only field a batch, to stay far below the receive limit.
  const std::vector<std::function<void(v1::Point*)>> fields = {
      [&big](v1::Point* p) { p->set_name(big); },
      [&big](v1::Point* p) { p->set_source(big); },
      [&big](v1::Point* p) { p->set_request_id(big); },
      [&big](v1::Point* p) { p->set_actor(big); },
      [&big](v1::Point* p) {
        p->set_excluded(true);
        p->set_exclude_reason(big);
      },
      [&big](v1::Point* p) { p->set_excluded_by(big); },
  };
  for (size_t i = 0; i < fields.size(); ++i) {
    const std::string id = "output-only-" + std::to_string(i);
    auto request = PointsRequest(opened->name(), 1, 110 + static_cast<int>(i), id);
    fields[i](request.mutable_points(0));
    auto added = client_->AddPoints(request);
    ASSERT_TRUE(added.ok()) << id << ": " << added.status().error_message();
    EXPECT_FALSE(added->points(0).excluded()) << id;
    EXPECT_EQ(added->points(0).request_id(), id);
  }

  // The new cell, session and points, and no 1 MB value anywhere.
  const std::string after = Snapshot();
  EXPECT_LT(after.size(), before_.size() + 10000) << "ignored output-only fields were stored";
  EXPECT_EQ(after.find(std::string(1000, 'o')), std::string::npos);
  ExpectServing("output-only fields");
  before_ = after;
}

// --- path-like, odd and non-existent ids -----------------------------------------------

TEST_F(HostileTest, PathLikeIdsAreInvalid) {
  const std::string sid = s1_.substr(s1_.rfind('/') + 1);
  const std::string pid = point_.substr(point_.rfind('/') + 1);
  std::vector<Case> cases;
  // As the {cell} part of every name, and as CreateCell's cell_id.
  const std::vector<std::string> cell_ids = {"../..",
                                             "..",
                                             ".",
                                             "c1/../c2",
                                             "/etc/passwd",
                                             "c1/sessions/1",
                                             "%2e%2e",
                                             "c%31",
                                             "c1\0"s,
                                             "\0"s,
                                             "c1\0/../c2"s,
                                             "C1",
                                             "c1 ",
                                             " c1",
                                             "c1/",
                                             "c1\n",
                                             "\xef\xbd\x83"
                                             "1",
                                             "c1;",
                                             "*",
                                             "c1%00",
                                             "-c1",
                                             "c1-"};
  for (const std::string& id : cell_ids) {
    const std::string cell = "cells/" + id;
    for (const Case& c :
         NameCases("'" + Printable(id) + "' as {cell}", id, cell, cell + "/sessions/" + sid,
                   cell + "/sessions/" + sid + "/points/" + pid, cell + "/calibrations/1",
                   StatusCode::INVALID_ARGUMENT)) {
      cases.push_back(c);
    }
  }
  // Whole names that are not names of the kind the field takes.
  const std::vector<std::string> names = {"../..",
                                          "/etc/passwd",
                                          "c1/sessions/1",
                                          "cells/c1/../c2",
                                          "cells/../cells/c1",
                                          "/cells/c1",
                                          "cells//c1",
                                          "cells/c1/",
                                          "cells/%63%31",
                                          "cells/c1\0"s,
                                          "CELLS/c1",
                                          "cells\\c1",
                                          "file:///etc/passwd",
                                          "cells/c1?x=1",
                                          "cells/c1#x",
                                          "cells/c1/sessions/" + sid + "/../../../c2"};
  for (const std::string& name : names) {
    for (const Case& c : NameCases("'" + Printable(name) + "'", "", name, name, name, name,
                                   StatusCode::INVALID_ARGUMENT)) {
      cases.push_back(c);
    }
  }
  // A name of another kind: a session where a cell is expected, and so on.
  for (const Case& c : NameCases("a name of another kind", "", s1_, "cells/c1", s1_, point_,
                                 StatusCode::INVALID_ARGUMENT)) {
    cases.push_back(c);
  }
  // Odd {session}, {point} and {version} parts.
  for (const std::string& id :
       {"../" + sid, sid + "/..", "%31"s, sid + "\0"s, "0"s, "-1"s, "0" + sid, "+" + sid, "1e3"s,
        " " + sid, "0x1"s, "9223372036854775808"s, sid + ".0", "\xd9\xa1"s}) {
    const std::string label = "'" + Printable(id) + "' as id";
    for (const Case& c : NameCases(label + " (session)", "", "", "cells/c1/sessions/" + id, "", "",
                                   StatusCode::INVALID_ARGUMENT)) {
      cases.push_back(c);
    }
    for (const Case& c : NameCases(label + " (point)", "", "", "", s1_ + "/points/" + id, "",
                                   StatusCode::INVALID_ARGUMENT)) {
      cases.push_back(c);
    }
  }
  for (const std::string& version :
       {"../1"s, "%31"s, "1\0"s, "0"s, "-1"s, "active/.."s, "ACTIVE"s, "active\0"s, "1/../2"s,
        "+1"s, "1 "s, "99999999999999999999"s}) {
    for (const Case& c :
         NameCases("'" + Printable(version) + "' as {version}", "", "", "", "",
                   "cells/c1/calibrations/" + version, StatusCode::INVALID_ARGUMENT)) {
      cases.push_back(c);
    }
  }
  CheckAll(cases);
}

TEST_F(HostileTest, WellFormedNamesThatDoNotExistAreNotFound) {
  const std::string s2_id = s2_.substr(s2_.rfind('/') + 1);
  std::vector<Case> cases;
  auto add_all = [&cases](std::vector<Case> more, const std::string& names) {
    for (Case& c : more) {
      c.names = names;
      cases.push_back(std::move(c));
    }
  };
  const std::string long_id = "a" + std::string(61, 'b') + "c";  // 63 characters
  for (const std::string& cell : {"cells/nope"s, "cells/" + long_id}) {
    add_all(NameCases("missing " + cell, "", cell, "", "", "", StatusCode::NOT_FOUND), cell);
  }
  // Ids are per parent: ids that exist under one cell or session must not
  // resolve under another (c1 has sessions 1 and 2, c2 only 1; s1 has 12
  // points, s2 6 and s3 8).
  for (const std::string& session :
       {"cells/c1/sessions/999999999999999999"s, "cells/c2/sessions/" + s2_id}) {
    add_all(NameCases("missing " + session, "", "", session, "", "", StatusCode::NOT_FOUND),
            session);
  }
  for (const std::string& point :
       {s1_ + "/points/999999999999999999", s2_ + "/points/12", s3_ + "/points/12"}) {
    add_all(NameCases("missing " + point, "", "", "", point, "", StatusCode::NOT_FOUND), point);
  }
  // Under a missing session the message names the session.
  add_all(NameCases("missing", "", "", "", "cells/c2/sessions/" + s2_id + "/points/1", "",
                    StatusCode::NOT_FOUND),
          "cells/c2/sessions/" + s2_id);
  add_all(NameCases("missing cells/c1/calibrations/999999999999999999", "", "", "", "",
                    "cells/c1/calibrations/999999999999999999", StatusCode::NOT_FOUND),
          "cells/c1/calibrations/999999999999999999");
  add_all(NameCases("missing cells/c2/calibrations/1", "", "", "", "", "cells/c2/calibrations/1",
                    StatusCode::NOT_FOUND),
          "cells/c2/calibrations/1");
  // Under a missing cell the message names the cell.
  add_all(NameCases("under a missing cell", "", "", "cells/nope/sessions/1",
                    "cells/nope/sessions/1/points/1", "cells/nope/calibrations/1",
                    StatusCode::NOT_FOUND),
          "cells/nope");
  // No active calibration (c2 never had one): GetCalibration and Compare.
  for (const std::string& active :
       {"cells/c2/calibrations/active"s, "cells/nope/calibrations/active"s}) {
    const std::string cell = active.substr(0, active.find("/calibrations"));
    cases.push_back({"GetCalibration.name = " + active,
                     [this, active] { return client_->GetCalibration(active).status(); },
                     StatusCode::NOT_FOUND, cell});
    cases.push_back({"CompareCalibrations.name_a = " + active,
                     [this, active] {
                       v1::CompareCalibrationsRequest r;
                       r.set_name_a(active);
                       r.set_name_b("cells/c1/calibrations/1");
                       return client_->CompareCalibrations(r).status();
                     },
                     StatusCode::NOT_FOUND, cell});
  }
  CheckAll(cases);
}

// --- size limits -------------------------------------------------------------------------

TEST_F(HostileTest, MessagesOverTheReceiveLimitAreResourceExhausted) {
  std::vector<Case> cases;
  // gRPC refuses these before any handler runs.
  cases.push_back({"CreateCell with a description of 16 MiB + 1 KiB",
                   [this] {
                     v1::Cell cell;
                     cell.set_description(std::string(kMaxReceive_bytes + 1024, 'd'));
                     return client_->CreateCell("c9", cell).status();
                   },
                   StatusCode::RESOURCE_EXHAUSTED, "larger than max"});
  cases.push_back(
      {"GetCell with a 17 MiB name",
       [this] { return client_->GetCell("cells/" + std::string(17u << 20, 'n')).status(); },
       StatusCode::RESOURCE_EXHAUSTED, "larger than max"});
  cases.push_back({"AddPoints of 40 MiB (unknown field)",
                   [this] {
                     return Raw("AddPoints", PointsRequest(s1_, 2, 120).SerializeAsString() +
                                                 LenField(99, std::string(40u << 20, 'p')));
                   },
                   StatusCode::RESOURCE_EXHAUSTED, "larger than max"});
  // Under 16 MiB the server reads the request and refuses it itself (this
  // pins the limit: gRPC's default is 4 MiB).
  cases.push_back({"CreateCell with a description of 15 MiB",
                   [this] {
                     v1::Cell cell;
                     cell.set_description(std::string(15u << 20, 'd'));
                     return client_->CreateCell("c9", cell).status();
                   },
                   StatusCode::INVALID_ARGUMENT, "cell.description"});
  cases.push_back({"ListCells with a page_token of 8 MiB",
                   [this] {
                     v1::ListCellsRequest r;
                     r.set_page_token(std::string(8u << 20, 'a'));
                     return client_->ListCells(r).status();
                   },
                   StatusCode::INVALID_ARGUMENT, "page_token"});
  CheckAll(cases);
}

TEST_F(HostileTest, AMillionPoints) {
  // One request of a million points (~60 MB): over the receive limit.
  {
    v1::Point point;
    point.mutable_b1_p_mm()->set_x(1000.5);
    point.mutable_b1_p_mm()->set_y(-200.25);
    point.mutable_b1_p_mm()->set_z(800.125);
    point.mutable_b2_p_mm()->set_x(-300.5);
    point.mutable_b2_p_mm()->set_y(400.75);
    point.mutable_b2_p_mm()->set_z(1200.0);
    const std::string one = LenField(2, point.SerializeAsString());
    std::string bytes = LenField(1, s1_) + LenField(3, "a-million");
    bytes.reserve(bytes.size() + one.size() * 1'000'000);
    for (int i = 0; i < 1'000'000; ++i) bytes += one;
    ASSERT_TRUE(
        Check(RawCase("AddPoints with 1,000,000 points in one request", "AddPoints",
                      std::move(bytes), StatusCode::RESOURCE_EXHAUSTED, "larger than max")));
  }
  ASSERT_TRUE(Check(
      {"AddPoints with 10,001 points in one request",
       [this] {
         return client_->AddPoints(PointsRequest(s1_, kMaxPointsPerRequest + 1, 130)).status();
       },
       StatusCode::INVALID_ARGUMENT, "points"}));

  // As many 10,000-point batches into one session: up to the limit, then over.
  auto session = client_->CreateSession("cells/c1", v1::Session());
  ASSERT_TRUE(session.ok());
  const std::string big = session->name();
  auto add = [&](int n, const std::string& id) {
    return client_->AddPoints(
        PointsRequest(big, n, 1000 + static_cast<int>(std::hash<std::string>()(id) % 100000), id));
  };
  int stored = 0;
  for (int b = 1; stored + kMaxPointsPerRequest <= kMaxPointsPerSession - 5000; ++b) {
    auto r = add(kMaxPointsPerRequest, "batch-" + std::to_string(b));
    ASSERT_TRUE(r.ok()) << "batch " << b << ": " << r.status().error_message();
    stored += kMaxPointsPerRequest;
  }
  ASSERT_TRUE(add(5000, "batch-half").ok());
  stored += 5000;
  ASSERT_EQ(stored, kMaxPointsPerSession - 5000);
  before_ = Snapshot();

  // 95,000 + 10,000 would exceed: refused whole, not cut at the limit.
  std::string limit = std::to_string(kMaxPointsPerSession);
  ASSERT_TRUE(Check({"AddPoints of 10,000 into a session of 95,000",
                     [&] { return add(kMaxPointsPerRequest, "batch-over").status(); },
                     StatusCode::RESOURCE_EXHAUSTED, limit}));
  auto last = add(5000, "batch-last");
  ASSERT_TRUE(last.ok()) << "filling the session up to the limit exactly: "
                         << last.status().error_message();
  before_ = Snapshot();
  ASSERT_TRUE(Check({"AddPoints of 1 into a full session",
                     [&] { return add(1, "batch-one-more").status(); },
                     StatusCode::RESOURCE_EXHAUSTED, limit}));
  // A retry of the batch that filled the session stores nothing: it is
  // replayed (exactly-once), not refused for the limit.
  ASSERT_TRUE(Check({"AddPoints retry of the last accepted batch",
                     [&] {
                       auto r = add(5000, "batch-last");
                       if (r.ok()) {
                         EXPECT_TRUE(r->replayed());
                       }
                       return r.status();
                     },
                     StatusCode::OK, ""}));
  EXPECT_EQ(client_->GetSession(big)->point_count(), kMaxPointsPerSession);
  // page_size above 1000 is clamped.
  v1::ListPointsRequest list;
  list.set_parent(big);
  list.set_page_size(std::numeric_limits<int32_t>::max());
  auto page = client_->ListPoints(list);
  ASSERT_TRUE(page.ok()) << page.status().error_message();
  EXPECT_EQ(page->points_size(), 1000);
  EXPECT_FALSE(page->next_page_token().empty());
}

// --- concurrent activations ----------------------------------------------------------------

struct Outcome {
  int64_t version = 0;
  bool activate = true;
  StatusCode code = StatusCode::OK;
  std::string message;
  std::string reason;
};

// Checks the cell's activation log as a chain and returns it: sequences 1..n,
// each event's previous_version the version of the event before.
std::vector<v1::ActivationEvent> ExpectChain(const std::vector<v1::ActivationEvent>& events) {
  for (size_t i = 0; i < events.size(); ++i) {
    EXPECT_EQ(events[i].sequence(), static_cast<int64_t>(i) + 1);
    EXPECT_EQ(events[i].previous_version(), i == 0 ? 0 : events[i - 1].version())
        << "event " << i + 1 << " (version " << events[i].version() << ")";
    EXPECT_NE(events[i].version(), events[i].previous_version()) << "event " << i + 1;
  }
  return events;
}

TEST_F(HostileTest, ConcurrentActivationsKeepTheLogAChain) {
  // v5..v8 besides the seeded v1..v4 (v2 ACTIVE, v4 REJECTED).
  for (int i = 0; i < 4; ++i) {
    v1::SolveSessionRequest r;
    r.set_name(s1_);
    ASSERT_TRUE(client_->SolveSession(r).ok());
  }
  const std::string masked_before = Snapshot(/*mask_states=*/true);
  constexpr int kThreads = 8;
  constexpr int kRounds = 3;
  std::vector<std::vector<Outcome>> outcomes(kThreads);
  std::atomic<int> ready{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      ConnectionOptions options = client_->options();
      options.actor = "thread-" + std::to_string(t);
      Client client(options);
      std::vector<int64_t> versions = {1, 2, 3, 4, 5, 6, 7, 8};
      std::mt19937 rng(t);
      // All threads start together, for as much overlap as possible.
      ++ready;
      while (ready.load() < kThreads) std::this_thread::yield();
      for (int round = 0; round < kRounds; ++round) {
        std::shuffle(versions.begin(), versions.end(), rng);
        for (int64_t v : versions) {
          Outcome o;
          o.version = v;
          o.reason =
              "t" + std::to_string(t) + " r" + std::to_string(round) + " v" + std::to_string(v);
          auto r =
              client.ActivateCalibration("cells/c1/calibrations/" + std::to_string(v), o.reason);
          o.code = r.code();
          o.message = r.status().error_message();
          outcomes[t].push_back(o);
        }
      }
    });
  }
  for (auto& t : threads) t.join();

  std::multiset<std::string> ok_reasons;
  for (const auto& per_thread : outcomes) {
    for (const Outcome& o : per_thread) {
      if (o.version == 4) {
        EXPECT_EQ(client::StatusCodeName(o.code), std::string("FAILED_PRECONDITION"))
            << o.reason << ": " << o.message;
      } else {
        EXPECT_TRUE(o.code == StatusCode::OK || o.code == StatusCode::ALREADY_EXISTS)
            << o.reason << ": " << client::StatusCodeName(o.code) << " " << o.message;
      }
      if (o.code == StatusCode::OK) ok_reasons.insert(o.reason);
    }
  }
  const int expected_events = 2 + static_cast<int>(ok_reasons.size());
  const auto events =
      ExpectChain(ReadEvents("cells/c1", expected_events, std::chrono::milliseconds(500)));
  ASSERT_EQ(static_cast<int>(events.size()), expected_events)
      << "one event per OK activation, and no other";
  std::multiset<std::string> logged_reasons;
  std::set<int64_t> activated;
  for (size_t i = 0; i < events.size(); ++i) {
    if (i >= 2) logged_reasons.insert(events[i].reason());
    activated.insert(events[i].version());
    EXPECT_NE(events[i].version(), 4) << "a REJECTED version was activated";
  }
  EXPECT_EQ(logged_reasons, ok_reasons);
  // One audit event per activation that happened, none for the refused ones.
  EXPECT_EQ(CountAudit("cells/c1", "ActivateCalibration"), expected_events);
  auto active = client_->GetCalibration("cells/c1/calibrations/active");
  ASSERT_TRUE(active.ok());
  EXPECT_EQ(active->version(), events.back().version());
  v1::ListCalibrationsRequest list;
  list.set_parent("cells/c1");
  auto all = client_->ListCalibrations(list);
  ASSERT_TRUE(all.ok());
  for (const auto& c : all->calibrations()) {
    const v1::CalibrationState want = c.version() == events.back().version() ? v1::ACTIVE
                                      : c.version() == 4                     ? v1::REJECTED
                                      : activated.count(c.version())         ? v1::SUPERSEDED
                                                                             : v1::CANDIDATE;
    EXPECT_EQ(c.state(), want) << c.name();
  }
  // Nothing but the states changed.
  const std::string masked_after = Snapshot(/*mask_states=*/true);
  EXPECT_TRUE(masked_after == masked_before) << FirstDifference(masked_before, masked_after);
  ExpectServing("after concurrent activations");
  events_["cells/c1"] = expected_events;
  before_ = Snapshot();
}

TEST_F(HostileTest, ConcurrentActivateAndRejectNeverLeaveARejectedVersionActive) {
  // Eight new candidates, v5..v12, fought over by activators and rejecters.
  for (int i = 0; i < 8; ++i) {
    v1::SolveSessionRequest r;
    r.set_name(s1_);
    ASSERT_TRUE(client_->SolveSession(r).ok());
  }
  const std::string masked_before = Snapshot(/*mask_states=*/true);
  constexpr int kThreads = 8;
  std::vector<std::vector<Outcome>> outcomes(kThreads);
  std::atomic<int> ready{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      Client client(client_->options());
      std::vector<int64_t> versions = {5, 6, 7, 8, 9, 10, 11, 12};
      std::mt19937 rng(100 + t);
      ++ready;
      while (ready.load() < kThreads) std::this_thread::yield();
      for (int round = 0; round < 2; ++round) {
        std::shuffle(versions.begin(), versions.end(), rng);
        for (int64_t v : versions) {
          Outcome o;
          o.version = v;
          o.activate = t % 2 == 0;
          o.reason =
              "t" + std::to_string(t) + " r" + std::to_string(round) + " v" + std::to_string(v);
          const std::string name = "cells/c1/calibrations/" + std::to_string(v);
          auto r = o.activate ? client.ActivateCalibration(name, o.reason)
                              : client.RejectCalibration(name, o.reason);
          o.code = r.code();
          o.message = r.status().error_message();
          outcomes[t].push_back(o);
        }
      }
    });
  }
  for (auto& t : threads) t.join();

  int activations = 0;
  std::map<int64_t, int> rejections;
  for (const auto& per_thread : outcomes) {
    for (const Outcome& o : per_thread) {
      // Activate: OK, already ACTIVE, or REJECTED. Reject: OK, already
      // REJECTED, or it is the ACTIVE one.
      EXPECT_TRUE(o.code == StatusCode::OK || o.code == StatusCode::ALREADY_EXISTS ||
                  o.code == StatusCode::FAILED_PRECONDITION)
          << (o.activate ? "activate " : "reject ") << o.reason << ": "
          << client::StatusCodeName(o.code) << " " << o.message;
      if (o.code != StatusCode::OK) continue;
      if (o.activate) ++activations;
      if (!o.activate) ++rejections[o.version];
    }
  }
  for (const auto& [version, n] : rejections)
    EXPECT_EQ(n, 1) << "v" << version << " rejected twice";

  const int expected_events = 2 + activations;
  EXPECT_EQ(CountAudit("cells/c1", "ActivateCalibration"), expected_events);
  EXPECT_EQ(CountAudit("cells/c1", "RejectCalibration"), 1 + static_cast<int>(rejections.size()));
  const auto events =
      ExpectChain(ReadEvents("cells/c1", expected_events, std::chrono::milliseconds(500)));
  ASSERT_EQ(static_cast<int>(events.size()), expected_events);
  v1::ListCalibrationsRequest list;
  list.set_parent("cells/c1");
  auto all = client_->ListCalibrations(list);
  ASSERT_TRUE(all.ok());
  std::map<int64_t, v1::Calibration> by_version;
  for (const auto& c : all->calibrations()) by_version[c.version()] = c;
  for (int64_t v = 5; v <= 12; ++v) {
    EXPECT_EQ(by_version[v].state() == v1::REJECTED, rejections.count(v) == 1) << "v" << v;
  }
  // No activation after a rejection, and the active version is not rejected.
  for (const auto& e : events) {
    const v1::Calibration& c = by_version[e.version()];
    if (c.state() != v1::REJECTED) continue;
    const auto& at = c.rejection().reject_time();
    EXPECT_TRUE(e.event_time().seconds() < at.seconds() ||
                (e.event_time().seconds() == at.seconds() && e.event_time().nanos() <= at.nanos()))
        << "v" << e.version() << " was activated after it was rejected";
  }
  const int64_t active_version = events.back().version();
  EXPECT_EQ(by_version[active_version].state(), v1::ACTIVE);
  auto active = client_->GetCalibration("cells/c1/calibrations/active");
  ASSERT_TRUE(active.ok());
  EXPECT_EQ(active->version(), active_version);
  const std::string masked_after = Snapshot(/*mask_states=*/true);
  EXPECT_TRUE(masked_after == masked_before) << FirstDifference(masked_before, masked_after);
  ExpectServing("after concurrent activations and rejections");
  events_["cells/c1"] = expected_events;
  before_ = Snapshot();
}

// --- many streams ------------------------------------------------------------------------

// Each watch stream holds one of the server's threads for its whole life
// (--max-threads, default 256). One client opening more watches than that
// must not take the service away from everyone else: the extra watches may
// be refused (RESOURCE_EXHAUSTED), but health and ordinary calls on other
// connections must keep working -- and health must not say SERVING while
// ordinary calls are refused.
TEST_F(HostileTest, ManyWatchStreamsLeaveRoomForOtherCalls) {
  constexpr int kWatches = 300;
  auto channel = grpc::CreateCustomChannel(server_->target(), grpc::InsecureChannelCredentials(),
                                           FreshChannelArgs());
  auto stub = v1::HandclaspService::NewStub(channel);
  struct Stream {
    grpc::ClientContext context;
    std::unique_ptr<grpc::ClientReader<v1::ActivationEvent>> reader;
  };
  std::vector<std::unique_ptr<Stream>> streams;
  v1::WatchCalibrationsRequest request;
  request.set_parent("cells/c1");
  for (int i = 0; i < kWatches; ++i) {
    auto s = std::make_unique<Stream>();
    s->context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    s->reader = stub->WatchCalibrations(&s->context, request);
    streams.push_back(std::move(s));
  }
  // Every stream is either established (its initial metadata arrives) or
  // refused; wait for that before probing.
  for (auto& s : streams) s->reader->WaitForInitialMetadata();
  int refused = 0;
  const grpc::Status health = Health(health_.get());
  EXPECT_TRUE(health.ok()) << "health with " << kWatches
                           << " watch streams open: " << client::StatusCodeName(health.error_code())
                           << " \"" << health.error_message() << "\"";
  auto cell = client_->GetCell("cells/c1");
  EXPECT_TRUE(cell.ok()) << "GetCell with " << kWatches
                         << " watch streams open: " << client::StatusCodeName(cell.code()) << " \""
                         << cell.status().error_message() << "\"";
  std::cout << "[hostile] with " << kWatches << " watches open: health -> "
            << client::StatusCodeName(health.error_code()) << ", GetCell -> "
            << client::StatusCodeName(cell.code()) << "\n";
  for (auto& s : streams) s->context.TryCancel();
  for (auto& s : streams) {
    v1::ActivationEvent e;
    while (s->reader->Read(&e)) {
    }
    const grpc::Status status = s->reader->Finish();
    if (status.error_code() == StatusCode::RESOURCE_EXHAUSTED) ++refused;
    EXPECT_TRUE(status.error_code() == StatusCode::CANCELLED ||
                status.error_code() == StatusCode::RESOURCE_EXHAUSTED)
        << client::StatusCodeName(status.error_code()) << " " << status.error_message();
  }
  std::cout << "[hostile] " << refused << " of " << kWatches << " watches refused\n";
  // The server notices a cancelled watch within its poll interval (150 ms),
  // and holds the slot until then: wait until a new watch is taken again
  // (the snapshot at the end reads the log through one).
  bool accepted = false;
  for (int attempt = 0; attempt < 100 && !accepted; ++attempt) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(300));
    auto reader = stub->WatchCalibrations(&context, request);
    v1::ActivationEvent e;
    while (reader->Read(&e)) {
    }
    accepted = reader->Finish().error_code() != StatusCode::RESOURCE_EXHAUSTED;
    if (!accepted) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_TRUE(accepted) << "watch slots were not released after the streams were cancelled";
  EXPECT_TRUE(ExpectServing("after " + std::to_string(kWatches) + " watch streams"));
}
}  // namespace
}  // namespace handclasp
