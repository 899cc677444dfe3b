// Exactly once for the six retryable writes (CreateSession, CloseSession,
// ExcludePoint, InsertCalibration for SolveSession, Activate, Reject): a
// replay with the same request id and content returns the first result and
// writes nothing (no row in the resource's table, the request log or the
// audit log), also after the store was reopened; the same id with other
// content or for another method is refused naming the id and what differs;
// concurrent retries (threads and a second store on the same file) land
// once; the log is append-only under raw SQL.
#include <gtest/gtest.h>

#include <cstdio>
#include <functional>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "db/store.h"
#include "tests/db/store_fixture.h"

namespace handclasp::db {
namespace {

// A well-formed key: the content hash is any 64 hex digits derived from
// `content` (the server's is a SHA-256; the store only compares them), one
// digest per field.
RequestKey Key(const std::string& id,
               const std::vector<std::pair<std::string, std::string>>& fields) {
  RequestKey key;
  key.request_id = id;
  uint64_t h = 14695981039346656037ull;
  for (const auto& [field, value] : fields) {
    for (unsigned char c : field + "=" + value + ";") h = (h ^ c) * 1099511628211ull;
    char digest[24];
    std::snprintf(digest, sizeof(digest), "%016llx",
                  static_cast<unsigned long long>(std::hash<std::string>{}(value)));
    key.field_digests.emplace_back(field, digest);
  }
  char hex[24];
  std::snprintf(hex, sizeof(hex), "%016llx", static_cast<unsigned long long>(h));
  key.content_sha256 = std::string(hex) + hex + hex + hex;
  return key;
}

class RequestLogTest : public StoreTest {
 protected:
  // A cell "c1" with one open session holding 3 points and two stored
  // calibration versions.
  void SetUpCell() {
    MakeCellWithPoints("c1", 3);
    ASSERT_EQ(Insert("c1"), 1);
    ASSERT_EQ(Insert("c1"), 2);
  }
  int64_t Count(const std::string& table, const std::string& where = "1 = 1") {
    return RawInt("SELECT count(*) FROM " + table + " WHERE " + where);
  }
  int64_t Audited(const std::string& action) {
    return Count("audit_events", "action = '" + action + "'");
  }
  Session NewSession(const std::string& description) {
    Session s;
    s.cell_id = "c1";
    s.opened_by = "pc";
    s.description = description;
    return s;
  }
};

void ExpectRefused(const Status& status, const std::vector<std::string>& words) {
  EXPECT_EQ(status.code(), StatusCode::kInvalidArgument) << status.ToString();
  for (const std::string& w : words) {
    EXPECT_NE(status.message().find(w), std::string::npos) << w << " in " << status.message();
  }
}

TEST_P(RequestLogTest, CreateSessionReplayReturnsTheFirstSessionAndWritesNothing) {
  SetUpCell();
  const RequestKey key = Key("open-1", {{"session.description", "line 1"}});
  clock_.Set(2'000'000);
  StatusOr<Session> first = store_->CreateSession(NewSession("line 1"), "peer-a", key);
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  EXPECT_EQ(first->id, 2);
  const int64_t audit_before = Audited("CreateSession");
  ASSERT_TRUE(store_->CloseSession("c1", 2, "bob").ok());  // later changes show through

  clock_.Set(3'000'000);
  Open();  // as after a server restart between the commit and the answer
  StatusOr<Session> again = store_->CreateSession(NewSession("line 1"), "peer-b", key);
  ASSERT_TRUE(again.ok()) << again.status().ToString();
  EXPECT_EQ(again->id, first->id);
  EXPECT_EQ(again->open_time_us, first->open_time_us);
  EXPECT_EQ(again->state, SessionState::kClosed);  // the session as it is now
  EXPECT_EQ(Count("sessions"), 2);
  EXPECT_EQ(Count("request_log"), 1);
  EXPECT_EQ(Audited("CreateSession"), audit_before);

  // Same id, other content: refused, naming the id, the first call and the field.
  const RequestKey other = Key("open-1", {{"session.description", "line 2"}});
  ExpectRefused(
      store_->CreateSession(NewSession("line 2"), "", other).status(),
      {"'open-1'", "CreateSession", "cells/c1/sessions/2", "session.description differs"});
  EXPECT_EQ(Count("sessions"), 2);

  // Without a request id every call opens a session.
  ASSERT_TRUE(store_->CreateSession(NewSession("x")).ok());
  ASSERT_TRUE(store_->CreateSession(NewSession("x")).ok());
  EXPECT_EQ(Count("sessions"), 4);
  EXPECT_EQ(Count("request_log"), 1);
}

TEST_P(RequestLogTest, CloseSessionReplayReturnsTheClosedSession) {
  SetUpCell();
  const RequestKey key = Key("close-1", {{"name", "cells/c1/sessions/1"}});
  clock_.Set(2'000'000);
  StatusOr<Session> first = store_->CloseSession("c1", 1, "bob", "", key);
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  clock_.Set(3'000'000);
  StatusOr<Session> again = store_->CloseSession("c1", 1, "carol", "", key);
  ASSERT_TRUE(again.ok()) << again.status().ToString();
  EXPECT_EQ(again->state, SessionState::kClosed);
  EXPECT_EQ(again->close_time_us, first->close_time_us);
  EXPECT_EQ(again->closed_by, "bob");
  EXPECT_EQ(Audited("CloseSession"), 1);
  EXPECT_EQ(Count("request_log"), 1);
  // Without the id it is what it always was.
  EXPECT_EQ(store_->CloseSession("c1", 1, "bob").status().code(), StatusCode::kFailedPrecondition);
  // The id of a close used for another method is refused.
  ExpectRefused(store_->ExcludePoint("c1", 1, 1, "x", "bob", "", key).status(),
                {"'close-1'", "for CloseSession", "not for ExcludePoint"});
  EXPECT_EQ(Count("point_exclusions"), 0);
}

TEST_P(RequestLogTest, ExcludePointReplayReturnsThePointAndWritesNothing) {
  SetUpCell();
  const RequestKey key =
      Key("ex-1", {{"name", "cells/c1/sessions/1/points/2"}, {"reason", "bumped"}});
  clock_.Set(2'000'000);
  StatusOr<Point> first = store_->ExcludePoint("c1", 1, 2, "bumped", "bob", "", key);
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  clock_.Set(3'000'000);
  StatusOr<Point> again = store_->ExcludePoint("c1", 1, 2, "bumped", "bob", "", key);
  ASSERT_TRUE(again.ok()) << again.status().ToString();
  EXPECT_TRUE(again->excluded);
  EXPECT_EQ(again->exclusion_time_us, first->exclusion_time_us);
  EXPECT_EQ(Count("point_exclusions"), 1);
  EXPECT_EQ(Audited("ExcludePoint"), 1);
  EXPECT_EQ(Count("request_log"), 1);
  const RequestKey other =
      Key("ex-1", {{"name", "cells/c1/sessions/1/points/2"}, {"reason", "outlier"}});
  ExpectRefused(store_->ExcludePoint("c1", 1, 2, "outlier", "bob", "", other).status(),
                {"'ex-1'", "reason differs"});
  EXPECT_EQ(store_->ExcludePoint("c1", 1, 2, "bumped", "bob").status().code(),
            StatusCode::kAlreadyExists);
}

TEST_P(RequestLogTest, InsertCalibrationReplayReturnsTheFirstVersion) {
  SetUpCell();
  const RequestKey key = Key("solve-1", {{"name", "cells/c1/sessions/1"}, {"label", "a"}});
  Calibration record = testing::MakeCalibration("c1", 1, {1, 2, 3});
  record.label = "a";
  clock_.Set(2'000'000);
  StatusOr<Calibration> first = store_->InsertCalibration(record, "", key);
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  EXPECT_EQ(first->version, 3);
  ASSERT_TRUE(store_->Activate("c1", 3, "bob", "go").ok());

  // What SolveSession asks before solving again.
  StatusOr<std::optional<LoggedRequest>> found =
      store_->FindRequest("c1", RequestMethod::kSolveSession, key);
  ASSERT_TRUE(found.ok()) << found.status().ToString();
  ASSERT_TRUE(found->has_value());
  EXPECT_EQ((*found)->result_key, 3);
  EXPECT_EQ((*found)->resource, "cells/c1/calibrations/3");
  EXPECT_EQ((*found)->create_time_us, 2'000'000);
  EXPECT_FALSE(
      store_->FindRequest("c1", RequestMethod::kSolveSession, Key("new", {}))->has_value());
  ExpectRefused(store_->FindRequest("c1", RequestMethod::kActivateCalibration, key).status(),
                {"'solve-1'", "for SolveSession", "not for ActivateCalibration"});

  // A replay (a retry that raced the first one past FindRequest) stores nothing.
  clock_.Set(3'000'000);
  record.b1_t_b2_mm[0] += 1;  // a second solve's numbers: still the first version comes back
  StatusOr<Calibration> again = store_->InsertCalibration(record, "", key);
  ASSERT_TRUE(again.ok()) << again.status().ToString();
  EXPECT_EQ(again->version, 3);
  EXPECT_EQ(again->create_time_us, first->create_time_us);
  EXPECT_EQ(again->b1_t_b2_mm, first->b1_t_b2_mm);
  EXPECT_EQ(again->state, CalibrationState::kActive);  // as it is now
  EXPECT_EQ(Count("calibrations"), 3);
  EXPECT_EQ(Audited("CreateCalibration"), 3);
  EXPECT_EQ(Count("request_log"), 1);

  const RequestKey other = Key("solve-1", {{"name", "cells/c1/sessions/1"}, {"label", "b"}});
  ExpectRefused(store_->InsertCalibration(record, "", other).status(),
                {"'solve-1'", "cells/c1/calibrations/3", "label differs"});
  EXPECT_EQ(Count("calibrations"), 3);
}

TEST_P(RequestLogTest, ActivateReplayReturnsTheFirstEventAndAppendsNone) {
  SetUpCell();
  const RequestKey key = Key("act-1", {{"name", "cells/c1/calibrations/1"}, {"reason", "go"}});
  clock_.Set(2'000'000);
  StatusOr<ActivationEvent> first = store_->Activate("c1", 1, "bob", "go", "", key);
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  EXPECT_EQ(first->seq, 1);
  // Another activation since: a plain repeat of the first would now be a
  // rollback to version 1 (a new event); the replay is not.
  ASSERT_TRUE(store_->Activate("c1", 2, "bob", "next").ok());
  clock_.Set(3'000'000);
  Open();
  StatusOr<ActivationEvent> again = store_->Activate("c1", 1, "bob", "go", "", key);
  ASSERT_TRUE(again.ok()) << again.status().ToString();
  EXPECT_EQ(again->seq, 1);
  EXPECT_EQ(again->version, 1);
  EXPECT_EQ(again->activated_time_us, first->activated_time_us);
  EXPECT_EQ(Count("activations"), 2);
  EXPECT_EQ(Audited("ActivateCalibration"), 2);
  EXPECT_EQ(Count("request_log"), 1);
  EXPECT_EQ(StateOf("c1", 1), CalibrationState::kSuperseded);
  EXPECT_EQ(StateOf("c1", 2), CalibrationState::kActive);

  const RequestKey other = Key("act-1", {{"name", "cells/c1/calibrations/2"}, {"reason", "go"}});
  ExpectRefused(store_->Activate("c1", 2, "bob", "go", "", other).status(),
                {"'act-1'", "ActivateCalibration (cells/c1/calibrations/1)", "name differs"});
}

TEST_P(RequestLogTest, RejectReplayReturnsTheFirstRejection) {
  SetUpCell();
  const RequestKey key = Key("rej-1", {{"name", "cells/c1/calibrations/2"}, {"reason", "bad"}});
  clock_.Set(2'000'000);
  StatusOr<Rejection> first = store_->Reject("c1", 2, "bob", "bad", "", key);
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  clock_.Set(3'000'000);
  StatusOr<Rejection> again = store_->Reject("c1", 2, "carol", "bad", "", key);
  ASSERT_TRUE(again.ok()) << again.status().ToString();
  EXPECT_EQ(again->reject_time_us, first->reject_time_us);
  EXPECT_EQ(again->actor, "bob");
  EXPECT_EQ(Count("rejections"), 1);
  EXPECT_EQ(Audited("RejectCalibration"), 1);
  EXPECT_EQ(Count("request_log"), 1);
  EXPECT_EQ(store_->Reject("c1", 2, "bob", "bad").status().code(), StatusCode::kAlreadyExists);
  const RequestKey other = Key("rej-1", {{"name", "cells/c1/calibrations/2"}, {"reason", "worse"}});
  ExpectRefused(store_->Reject("c1", 2, "bob", "worse", "", other).status(), {"reason differs"});
}

TEST_P(RequestLogTest, AnIdIsPerCellAndEveryIdIsChecked) {
  SetUpCell();
  ASSERT_TRUE(store_->CreateCell(testing::MakeCell("c2")).ok());
  const RequestKey key = Key("same", {{"parent", "x"}});
  Session in_c2 = NewSession("");
  in_c2.cell_id = "c2";
  ASSERT_TRUE(store_->CreateSession(NewSession(""), "", key).ok());
  StatusOr<Session> other_cell = store_->CreateSession(in_c2, "", key);
  ASSERT_TRUE(other_cell.ok()) << other_cell.status().ToString();
  EXPECT_EQ(other_cell->id, 1);  // a new session in c2, not a replay of c1's
  EXPECT_EQ(Count("request_log"), 2);

  RequestKey too_long = Key(std::string(kMaxRequestIdLength + 1, 'r'), {});
  Status refused = store_->Activate("c1", 1, "bob", "go", "", too_long).status();
  EXPECT_EQ(refused.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(refused.message().find("request_id is longer than 128"), std::string::npos);
  RequestKey bad_hash = Key("h", {});
  bad_hash.content_sha256 = "ABC";
  EXPECT_EQ(store_->Activate("c1", 1, "bob", "go", "", bad_hash).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(Count("activations"), 0);
  EXPECT_EQ(store_->FindRequest("nope", RequestMethod::kSolveSession, key).status().code(),
            StatusCode::kNotFound);
}

TEST_P(RequestLogTest, TheLogIsAppendOnlyEvenForRawSql) {
  SetUpCell();
  ASSERT_TRUE(store_->Activate("c1", 1, "bob", "go", "", Key("a", {{"reason", "go"}})).ok());
  for (const char* sql :
       {"UPDATE request_log SET result_key = 2",
        "UPDATE request_log SET content_sha256 = content_sha256", "DELETE FROM request_log"}) {
    const RawOutcome raw = RawExec(sql);
    EXPECT_TRUE(raw.refused) << sql << " -> " << raw.message;
    EXPECT_NE(raw.message.find("append-only"), std::string::npos) << raw.message;
  }
  EXPECT_EQ(RawInt("SELECT count(*) FROM request_log"), 1);
  const RawOutcome other_method = RawExec("INSERT INTO request_log VALUES ('c1', 'x', 'Other', '" +
                                          std::string(64, 'a') + "', '{}', 'r', 1, 0)");
  EXPECT_TRUE(other_method.refused) << other_method.message;
  EXPECT_NE(other_method.lower().find("check constraint"), std::string::npos)
      << other_method.message;
}

// Threads on one store and on a second store of the same file (another
// process) retry each of the six writes at once with one id: every call
// answers the same result, and exactly one wrote.
TEST_P(RequestLogTest, ConcurrentRetriesOfEachWriteLandOnce) {
  SetUpCell();
  StatusOr<std::unique_ptr<Store>> second = OpenAnother();
  ASSERT_TRUE(second.ok()) << second.status().ToString();
  Store* stores[] = {store_.get(),  second->get(), store_.get(),
                     second->get(), store_.get(),  second->get()};
  constexpr int kThreads = 6;

  struct Write {
    const char* what;
    std::function<StatusOr<int64_t>(Store&)> call;  // the result's key
    std::string table;                              // where it writes
  };
  const RequestKey open_key = Key("c-open", {{"d", "1"}});
  const RequestKey close_key = Key("c-close", {{"name", "s1"}});
  const RequestKey exclude_key = Key("c-ex", {{"reason", "r"}});
  const RequestKey solve_key = Key("c-solve", {{"label", "l"}});
  const RequestKey activate_key = Key("c-act", {{"reason", "r"}});
  const RequestKey reject_key = Key("c-rej", {{"reason", "r"}});
  const std::vector<Write> writes = {
      {"CreateSession",
       [&](Store& s) -> StatusOr<int64_t> {
         auto r = s.CreateSession(NewSession("c"), "", open_key);
         if (!r.ok()) return r.status();
         return r->id;
       },
       "sessions"},
      {"CloseSession",
       [&](Store& s) -> StatusOr<int64_t> {
         auto r = s.CloseSession("c1", 1, "bob", "", close_key);
         if (!r.ok()) return r.status();
         return r->close_time_us.value_or(-1);
       },
       "sessions WHERE state = 2"},
      {"ExcludePoint",
       [&](Store& s) -> StatusOr<int64_t> {
         auto r = s.ExcludePoint("c1", 1, 3, "r", "bob", "", exclude_key);
         if (!r.ok()) return r.status();
         return r->exclusion_time_us;
       },
       "point_exclusions"},
      {"InsertCalibration",
       [&](Store& s) -> StatusOr<int64_t> {
         auto r = s.InsertCalibration(testing::MakeCalibration("c1", 1, {1}), "", solve_key);
         if (!r.ok()) return r.status();
         return r->version;
       },
       "calibrations WHERE version > 2"},
      {"Activate",
       [&](Store& s) -> StatusOr<int64_t> {
         auto r = s.Activate("c1", 1, "bob", "r", "", activate_key);
         if (!r.ok()) return r.status();
         return r->seq;
       },
       "activations"},
      {"Reject",
       [&](Store& s) -> StatusOr<int64_t> {
         auto r = s.Reject("c1", 2, "bob", "r", "", reject_key);
         if (!r.ok()) return r.status();
         return r->reject_time_us;
       },
       "rejections"},
  };
  int64_t tick_us = 5'000'000;
  for (const Write& w : writes) {
    SCOPED_TRACE(w.what);
    tick_us += 100'000;
    std::vector<StatusOr<int64_t>> results(kThreads, StatusOr<int64_t>(InternalError("unset")));
    std::vector<std::thread> threads;
    for (int t = 0; t < kThreads; ++t) {
      // The calls see different clocks: a second write would differ in time.
      const int64_t at_us = tick_us + 1000 * t;
      threads.emplace_back([&, t, at_us] {
        clock_.Set(at_us);
        results[t] = w.call(*stores[t]);
      });
    }
    for (std::thread& t : threads) t.join();
    for (const auto& r : results) {
      ASSERT_TRUE(r.ok()) << r.status().ToString();
      EXPECT_EQ(*r, *results[0]);
    }
    const std::string table =
        w.table.find(' ') == std::string::npos ? w.table : w.table.substr(0, w.table.find(' '));
    const std::string where = w.table.find("WHERE ") == std::string::npos
                                  ? "1 = 1"
                                  : w.table.substr(w.table.find("WHERE ") + 6);
    const int64_t expected = std::string(w.what) == "CreateSession" ? 2 : 1;
    EXPECT_EQ(Count(table, where), expected);
  }
  EXPECT_EQ(Count("request_log"), 6);
  EXPECT_EQ(Audited("CreateSession"), 2);  // the fixture's and one replayed six times
  EXPECT_EQ(Audited("CloseSession"), 1);
  EXPECT_EQ(Audited("ExcludePoint"), 1);
  EXPECT_EQ(Audited("CreateCalibration"), 3);
  EXPECT_EQ(Audited("ActivateCalibration"), 1);
  EXPECT_EQ(Audited("RejectCalibration"), 1);
}

HANDCLASP_BOTH_ENGINES(RequestLogTest);

}  // namespace
}  // namespace handclasp::db
