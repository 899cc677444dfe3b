// Empty requests for every method; NaN, Inf, -Inf and 1e308 in coordinates, tool
// offsets, tilts and solve/compare options; out-of-range times, page sizes,
// sequences and page tokens (hostile_fixture.h).
#include <grpcpp/grpcpp.h>

#include <chrono>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "tests/e2e/hostile_fixture.h"

namespace handclasp::hostile {
namespace {

using namespace std::string_literals;  // "...\0..."s keeps the NUL bytes

// --- empty requests ------------------------------------------------------------

TEST_F(HostileTest, EmptyRequestsForEveryMethod) {
  // Written out per method: the request types differ.
  auto call = [this](auto fn) -> std::function<Status()> {
    return [this, fn] {
      grpc::ClientContext context;
      context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
      return client::FromGrpcStatus(fn(stub_.get(), &context));
    };
  };
  using Stub = v1::HandclaspService::Stub;
  using Ctx = grpc::ClientContext;
  const StatusCode kInvalid = StatusCode::kInvalidArgument;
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
       StatusCode::kOk, ""},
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
  numbers.emplace_back("100001 (past the 100 m limit)", 100001.0);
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
                         StatusCode::kInvalidArgument, field});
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
             StatusCode::kInvalidArgument, pose + ".position_mm"});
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
                         StatusCode::kInvalidArgument, pose + ".orientation_wxyz"});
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
                         StatusCode::kInvalidArgument, "cell." + r + ".tool_offset_mm"});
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
             StatusCode::kInvalidArgument, "session." + r + "_tool_offset_mm"});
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
           StatusCode::kInvalidArgument, "cell." + r + ".mount"});
      cases.push_back({"CreateSession session." + r + "_mount = '" + mount + "'",
                       [this, robot, mount] {
                         v1::Session session;
                         session.set_robot1_mount("floor");
                         session.set_robot2_mount("floor");
                         if (robot == 1) session.set_robot1_mount(mount);
                         if (robot == 2) session.set_robot2_mount(mount);
                         return client_->CreateSession("cells/c1", session).status();
                       },
                       StatusCode::kInvalidArgument, "session." + r + "_mount"});
    }
  }
  CheckAll(cases);
}

TEST_F(HostileTest, NonFiniteAndHugeSolveAndCompareOptions) {
  std::vector<Case> cases;
  auto numbers = kBadNumbers;
  numbers.emplace_back("-1", -1.0);
  // Stored solves (not validate_only): a wrongly accepted option would show
  // up as a new calibration.
  auto solve = [this](const std::function<void(v1::SolveOptions*)>& set) {
    return [this, set] {
      v1::SolveSessionRequest r;
      r.set_name(s1_);
      set(r.mutable_options());
      return client_->SolveSession(r).status();
    };
  };
  for (const auto& [label, value] : numbers) {
    cases.push_back(
        {"SolveSession options.tilt_deg_override = " + label,
         solve([value = value](v1::SolveOptions* o) { o->set_tilt_deg_override(value); }),
         StatusCode::kInvalidArgument, "tilt_deg_override"});
    cases.push_back({"SolveSession options.prior_sigma_mm = " + label,
                     solve([value = value](v1::SolveOptions* o) { o->set_prior_sigma_mm(value); }),
                     StatusCode::kInvalidArgument, "prior_sigma_mm"});
    cases.push_back({"SolveSession options.tilt_sigma_deg = " + label,
                     solve([value = value](v1::SolveOptions* o) { o->set_tilt_sigma_deg(value); }),
                     StatusCode::kInvalidArgument, "tilt_sigma_deg"});
    cases.push_back({"SolveSession options.robot1_tool.prior_sigma_mm = " + label,
                     solve([value = value](v1::SolveOptions* o) {
                       o->mutable_robot1_tool()->set_estimate(true);
                       o->mutable_robot1_tool()->set_prior_sigma_mm(value);
                     }),
                     StatusCode::kInvalidArgument, "options.robot1_tool.prior_sigma_mm"});
    cases.push_back({"CompareCalibrations workspace_radius_mm = " + label,
                     [this, value = value] {
                       v1::CompareCalibrationsRequest r;
                       r.set_name_a("cells/c1/calibrations/1");
                       r.set_name_b("cells/c1/calibrations/2");
                       r.set_workspace_radius_mm(value);
                       return client_->CompareCalibrations(r).status();
                     },
                     StatusCode::kInvalidArgument, "workspace_radius_mm"});
  }
  // Positive but below any physical meaning: 1 / sigma^2 overflowed the
  // information matrix (fuzz_solve_request found 3e-126 mm: NaN intervals).
  for (const double tiny : {3e-126, 1e-9}) {
    const std::string label = std::to_string(tiny);
    cases.push_back({"SolveSession options.prior_sigma_mm = " + label,
                     [this, tiny] {
                       v1::SolveSessionRequest r;
                       r.set_name(s1_);
                       r.mutable_options()->set_prior_sigma_mm(tiny);
                       return client_->SolveSession(r).status();
                     },
                     StatusCode::kInvalidArgument, "prior_sigma_mm"});
    cases.push_back({"SolveSession options.tilt_sigma_deg = " + label,
                     [this, tiny] {
                       v1::SolveSessionRequest r;
                       r.set_name(s1_);
                       r.mutable_options()->set_tilt_sigma_deg(tiny);
                       return client_->SolveSession(r).status();
                     },
                     StatusCode::kInvalidArgument, "tilt_sigma_deg"});
  }
  // Tool estimation that cannot be combined, or lacks what it needs: the
  // error names the field and changes nothing.
  cases.push_back({"SolveSession robot2_tool.estimate with PAPER", solve([](v1::SolveOptions* o) {
                     o->set_estimator(v1::PAPER);
                     o->mutable_robot2_tool()->set_estimate(true);
                   }),
                   StatusCode::kInvalidArgument, "options.robot2_tool.estimate"});
  cases.push_back({"SolveSession robot1_tool.estimate with tilt_sigma_deg",
                   solve([](v1::SolveOptions* o) {
                     o->set_tilt_sigma_deg(2);
                     o->mutable_robot1_tool()->set_estimate(true);
                   }),
                   StatusCode::kInvalidArgument, "options.tilt_sigma_deg"});
  cases.push_back(
      {"SolveSession robot1_tool.prior_sigma_mm without estimate",
       solve([](v1::SolveOptions* o) { o->mutable_robot1_tool()->set_prior_sigma_mm(2); }),
       StatusCode::kInvalidArgument, "options.robot1_tool.estimate"});
  cases.push_back({"SolveSession robot1_tool.estimate on points without poses",
                   solve([](v1::SolveOptions* o) { o->mutable_robot1_tool()->set_estimate(true); }),
                   StatusCode::kFailedPrecondition, "robot1_pose"});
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
                     StatusCode::kInvalidArgument, "since_time"});
    cases.push_back({"ListCalibrations until_time " + t.label,
                     [this, t] {
                       v1::ListCalibrationsRequest r;
                       r.set_parent("cells/c1");
                       r.mutable_until_time()->set_seconds(t.seconds);
                       r.mutable_until_time()->set_nanos(t.nanos);
                       return client_->ListCalibrations(r).status();
                     },
                     StatusCode::kInvalidArgument, "until_time"});
    cases.push_back({"GetCalibration active_time " + t.label,
                     [this, t] {
                       v1::GetCalibrationRequest r;
                       r.set_name("cells/c1/calibrations/active");
                       r.mutable_active_time()->set_seconds(t.seconds);
                       r.mutable_active_time()->set_nanos(t.nanos);
                       return client_->GetCalibration(r).status();
                     },
                     StatusCode::kInvalidArgument, "active_time"});
  }
  // page_size < 0 is refused, > 1000 clamped (OK).
  for (const int32_t size :
       {-1, std::numeric_limits<int32_t>::min(), 1001, std::numeric_limits<int32_t>::max()}) {
    const StatusCode code = size < 0 ? StatusCode::kInvalidArgument : StatusCode::kOk;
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
                     StatusCode::kInvalidArgument, "after_sequence"});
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
                     StatusCode::kInvalidArgument, "page_token"});
  }
  cases.push_back({"ListSessions of c2 with a page_token of c1's list",
                   [this, c1_token] {
                     v1::ListSessionsRequest r;
                     r.set_parent("cells/c2");
                     r.set_page_token(c1_token);
                     return client_->ListSessions(r).status();
                   },
                   StatusCode::kInvalidArgument, "page_token"});
  cases.push_back({"ListCalibrations with a ListSessions page_token",
                   [this, c1_token] {
                     v1::ListCalibrationsRequest r;
                     r.set_parent("cells/c1");
                     r.set_page_token(c1_token);
                     return client_->ListCalibrations(r).status();
                   },
                   StatusCode::kInvalidArgument, "page_token"});
  CheckAll(cases);
}

}  // namespace
}  // namespace handclasp::hostile
