// Invalid UTF-8 and 1 MB strings in every string field, and 1 MB output-only
// fields (hostile_fixture.h).
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "tests/e2e/hostile_fixture.h"

namespace handclasp::hostile {
namespace {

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
                              f.base + f.wrap(f.prefix + bytes), StatusCode::kInvalidArgument,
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
  auto cell_with = [this](const std::function<void(v1::Cell*)>& set) {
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
                   StatusCode::kInvalidArgument, "cell_id"});
  cases.push_back({"CreateCell cell.display_name = 1 MB",
                   cell_with([big](v1::Cell* c) { c->set_display_name(big); }),
                   StatusCode::kInvalidArgument, "cell.display_name"});
  cases.push_back({"CreateCell cell.description = 1 MB",
                   cell_with([big](v1::Cell* c) { c->set_description(big); }),
                   StatusCode::kInvalidArgument, "cell.description"});
  for (int robot = 1; robot <= 2; ++robot) {
    const std::string r = "cell.robot" + std::to_string(robot);
    auto robot_of = [robot](v1::Cell* c) {
      return robot == 1 ? c->mutable_robot1() : c->mutable_robot2();
    };
    cases.push_back(
        {"CreateCell " + r + ".display_name = 1 MB",
         cell_with([big, robot_of](v1::Cell* c) { robot_of(c)->set_display_name(big); }),
         StatusCode::kInvalidArgument, r + ".display_name"});
    cases.push_back({"CreateCell " + r + ".model = 1 MB",
                     cell_with([big, robot_of](v1::Cell* c) { robot_of(c)->set_model(big); }),
                     StatusCode::kInvalidArgument, r + ".model"});
    cases.push_back({"CreateCell " + r + ".mount = 1 MB",
                     cell_with([big, robot_of](v1::Cell* c) { robot_of(c)->set_mount(big); }),
                     StatusCode::kInvalidArgument, r + ".mount"});
    cases.push_back(
        {"CreateCell " + r + ".mount = tilted:<1 MB of digits>",
         cell_with([digits, robot_of](v1::Cell* c) { robot_of(c)->set_mount("tilted:" + digits); }),
         StatusCode::kInvalidArgument, r + ".mount"});
  }
  cases.push_back({"ListCells page_token = 1 MB",
                   [this, big] {
                     v1::ListCellsRequest r;
                     r.set_page_token(big);
                     return client_->ListCells(r).status();
                   },
                   StatusCode::kInvalidArgument, "page_token"});
  auto session_with = [this](const std::function<void(v1::Session*)>& set) {
    return [this, set] {
      v1::Session session;
      set(&session);
      return client_->CreateSession("cells/c1", session).status();
    };
  };
  cases.push_back({"CreateSession session.robot1_mount = 1 MB",
                   session_with([big](v1::Session* s) { s->set_robot1_mount(big); }),
                   StatusCode::kInvalidArgument, "session.robot1_mount"});
  cases.push_back({"CreateSession session.robot2_mount = 1 MB",
                   session_with([big](v1::Session* s) { s->set_robot2_mount(big); }),
                   StatusCode::kInvalidArgument, "session.robot2_mount"});
  cases.push_back({"CreateSession session.description = 1 MB",
                   session_with([big](v1::Session* s) { s->set_description(big); }),
                   StatusCode::kInvalidArgument, "session.description"});
  cases.push_back({"ListSessions page_token = 1 MB",
                   [this, big] {
                     v1::ListSessionsRequest r;
                     r.set_parent("cells/c1");
                     r.set_page_token(big);
                     return client_->ListSessions(r).status();
                   },
                   StatusCode::kInvalidArgument, "page_token"});
  cases.push_back(
      {"AddPoints request_id = 1 MB",
       [this, big] { return client_->AddPoints(PointsRequest(s1_, 2, 100, big)).status(); },
       StatusCode::kInvalidArgument, "request_id"});
  cases.push_back({"AddPoints source = 1 MB",
                   [this, big] {
                     auto r = PointsRequest(s1_, 2, 101);
                     r.set_source(big);
                     return client_->AddPoints(r).status();
                   },
                   StatusCode::kInvalidArgument, "source"});
  cases.push_back({"ListPoints page_token = 1 MB",
                   [this, big] {
                     v1::ListPointsRequest r;
                     r.set_parent(s1_);
                     r.set_page_token(big);
                     return client_->ListPoints(r).status();
                   },
                   StatusCode::kInvalidArgument, "page_token"});
  cases.push_back({"ExcludePoint reason = 1 MB",
                   [this, big] { return client_->ExcludePoint(point_, big).status(); },
                   StatusCode::kInvalidArgument, "reason"});
  cases.push_back({"SolveSession label = 1 MB",
                   [this, big] {
                     v1::SolveSessionRequest r;
                     r.set_name(s1_);
                     r.set_label(big);
                     return client_->SolveSession(r).status();
                   },
                   StatusCode::kInvalidArgument, "label"});
  cases.push_back({"ListAuditEvents page_token = 1 MB",
                   [this, big] {
                     v1::ListAuditEventsRequest r;
                     r.set_parent("cells/c1");
                     r.set_page_token(big);
                     return client_->ListAuditEvents(r).status();
                   },
                   StatusCode::kInvalidArgument, "page_token"});
  cases.push_back({"ListCalibrations page_token = 1 MB",
                   [this, big] {
                     v1::ListCalibrationsRequest r;
                     r.set_parent("cells/c1");
                     r.set_page_token(big);
                     return client_->ListCalibrations(r).status();
                   },
                   StatusCode::kInvalidArgument, "page_token"});
  cases.push_back({"ActivateCalibration reason = 1 MB",
                   [this, big] {
                     return client_->ActivateCalibration("cells/c1/calibrations/3", big).status();
                   },
                   StatusCode::kInvalidArgument, "reason"});
  cases.push_back(
      {"RejectCalibration reason = 1 MB",
       [this, big] { return client_->RejectCalibration("cells/c1/calibrations/3", big).status(); },
       StatusCode::kInvalidArgument, "reason"});
  // Names: 1 MB in the place of each id.
  const std::string session_id = s1_.substr(s1_.rfind('/') + 1);
  for (const Case& c : NameCases("1 MB", "", "cells/" + big, "cells/c1/sessions/" + digits,
                                 s1_ + "/points/" + digits, "cells/c1/calibrations/" + digits,
                                 StatusCode::kInvalidArgument)) {
    cases.push_back(c);
  }
  for (const Case& c :
       NameCases("1 MB cell id", "", "", "cells/" + big + "/sessions/" + session_id,
                 "cells/" + big + "/sessions/" + session_id + "/points/1",
                 "cells/" + big + "/calibrations/1", StatusCode::kInvalidArgument)) {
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
  ASSERT_TRUE(created.ok()) << created.status().message();
  EXPECT_EQ(created->name(), "cells/c9");
  EXPECT_EQ(created->created_by(), "hostile-test");

  v1::Session session;
  session.set_name(big);
  session.set_opened_by(big);
  session.set_closed_by(big);
  session.set_state(v1::Session::CLOSED);
  session.set_point_count(1'000'000);
  auto opened = client_->CreateSession("cells/c9", session);
  ASSERT_TRUE(opened.ok()) << opened.status().message();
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
    ASSERT_TRUE(added.ok()) << id << ": " << added.status().message();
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

}  // namespace
}  // namespace handclasp::hostile
