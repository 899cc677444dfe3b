// The audit log: one event per change, written with the change, none for a
// failed change or a replay; append-only under raw SQL; paging.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "db/store.h"
#include "tests/db/store_fixture.h"
#include "tests/db/test_util.h"

namespace handclasp::db {
namespace {

class AuditTest : public StoreTest {
 protected:
  std::vector<AuditEvent> All(const std::string& cell) {
    std::vector<AuditEvent> events;
    std::string token;
    do {
      auto page = store_->ListAuditEvents(cell, 2, token);
      EXPECT_TRUE(page.ok()) << page.status().ToString();
      if (!page.ok()) break;
      events.insert(events.end(), page->items.begin(), page->items.end());
      token = page->next_page_token;
    } while (!token.empty());
    return events;
  }
};

TEST_P(AuditTest, EveryChangeIsRecordedWithWhoWhatWhenAndWhere) {
  const std::string peer = "ipv4:10.1.2.3:40000";
  clock_.Set(1000);
  ASSERT_TRUE(store_->CreateCell(MakeCell("c1"), peer).ok());
  clock_.Set(2000);
  Session s;
  s.cell_id = "c1";
  s.opened_by = "pc-1";
  ASSERT_TRUE(store_->CreateSession(s, peer).ok());
  clock_.Set(3000);
  auto added = store_->AddPoints("c1", 1, "req-a", MakePoints(3), "pc-1", "pc-1", peer);
  ASSERT_TRUE(added.ok()) << added.status().ToString();
  clock_.Set(4000);
  ASSERT_TRUE(store_->ExcludePoint("c1", 1, 2, "bumped", "eve", peer).ok());
  clock_.Set(5000);
  ASSERT_TRUE(store_->CloseSession("c1", 1, "eve", peer).ok());
  clock_.Set(6000);
  ASSERT_TRUE(store_->InsertCalibration(MakeCalibration("c1", 1, {1, 3}), peer).ok());
  ASSERT_TRUE(store_->InsertCalibration(MakeCalibration("c1", 1, {1}), peer).ok());
  clock_.Set(7000);
  ASSERT_TRUE(store_->Activate("c1", 1, "job", "nightly", peer).ok());
  clock_.Set(8000);
  ASSERT_TRUE(store_->Reject("c1", 2, "eve", "too few points", peer).ok());

  const std::vector<AuditEvent> events = All("c1");
  ASSERT_EQ(events.size(), 9u);
  struct Expected {
    const char* action;
    const char* resource;
    const char* actor;
    int64_t time_us;
  };
  // Newest first.
  const Expected expected[] = {
      {"RejectCalibration", "cells/c1/calibrations/2", "eve", 8000},
      {"ActivateCalibration", "cells/c1/calibrations/1", "job", 7000},
      {"CreateCalibration", "cells/c1/calibrations/2", "bob", 6000},
      {"CreateCalibration", "cells/c1/calibrations/1", "bob", 6000},
      {"CloseSession", "cells/c1/sessions/1", "eve", 5000},
      {"ExcludePoint", "cells/c1/sessions/1/points/2", "eve", 4000},
      {"AddPoints", "cells/c1/sessions/1", "pc-1", 3000},
      {"CreateSession", "cells/c1/sessions/1", "pc-1", 2000},
      {"CreateCell", "cells/c1", "alice", 1000},
  };
  for (size_t i = 0; i < events.size(); ++i) {
    SCOPED_TRACE(i);
    EXPECT_EQ(events[i].action, expected[i].action);
    EXPECT_EQ(events[i].resource, expected[i].resource);
    EXPECT_EQ(events[i].actor, expected[i].actor);
    EXPECT_EQ(events[i].time_us, expected[i].time_us);
    EXPECT_EQ(events[i].peer, peer);
    EXPECT_EQ(events[i].cell_id, "c1");
    if (i > 0) {
      EXPECT_LT(events[i].seq, events[i - 1].seq);
    }
  }
  EXPECT_NE(events[1].details_json.find(R"("reason":"nightly")"), std::string::npos)
      << events[1].details_json;
  EXPECT_NE(events[1].details_json.find(R"("previous_version":null)"), std::string::npos)
      << events[1].details_json;
  EXPECT_NE(events[6].details_json.find(R"("request_id":"req-a")"), std::string::npos)
      << events[6].details_json;
  EXPECT_NE(events[6].details_json.find(R"("points":3)"), std::string::npos);
}

TEST_P(AuditTest, FailedChangesAndReplaysAddNothing) {
  ASSERT_TRUE(store_->CreateCell(MakeCell("c1")).ok());
  Session s;
  s.cell_id = "c1";
  ASSERT_TRUE(store_->CreateSession(s).ok());
  ASSERT_TRUE(store_->AddPoints("c1", 1, "r1", MakePoints(2), "a", "b").ok());
  const size_t before = All("c1").size();
  ASSERT_EQ(before, 3u);

  auto replay = store_->AddPoints("c1", 1, "r1", MakePoints(2), "a", "b");
  ASSERT_TRUE(replay.ok());
  EXPECT_TRUE(replay->replayed);
  EXPECT_EQ(store_->CreateCell(MakeCell("c1")).status().code(), StatusCode::kAlreadyExists);
  EXPECT_EQ(store_->Activate("c1", 9, "a", "r").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(store_->ExcludePoint("c1", 1, 99, "r", "a").status().code(), StatusCode::kNotFound);
  ASSERT_TRUE(store_->ExcludePoint("c1", 1, 1, "r", "a").ok());
  EXPECT_EQ(store_->ExcludePoint("c1", 1, 1, "r", "a").status().code(), StatusCode::kAlreadyExists);
  EXPECT_EQ(All("c1").size(), before + 1);  // only the one exclusion
}

TEST_P(AuditTest, TheLogIsAppendOnlyEvenForRawSql) {
  ASSERT_TRUE(store_->CreateCell(MakeCell("c1")).ok());
  const RawOutcome update = RawExec("UPDATE audit_events SET actor = 'mallory'");
  EXPECT_TRUE(update.refused) << update.message;
  EXPECT_NE(update.message.find("append-only"), std::string::npos) << update.message;
  const RawOutcome remove = RawExec("DELETE FROM audit_events");
  EXPECT_TRUE(remove.refused) << remove.message;
  EXPECT_EQ(RawInt("SELECT count(*) FROM audit_events"), 1);
  const std::vector<AuditEvent> events = All("c1");
  ASSERT_EQ(events.size(), 1u);
  EXPECT_EQ(events[0].actor, "alice");
}

TEST_P(AuditTest, UnknownCellAndForeignPageTokensAreRefused) {
  EXPECT_EQ(store_->ListAuditEvents("nope", 0, "").status().code(), StatusCode::kNotFound);
  ASSERT_TRUE(store_->CreateCell(MakeCell("c1")).ok());
  ASSERT_TRUE(store_->CreateCell(MakeCell("c2")).ok());
  auto cells = store_->ListCells(1, "");
  ASSERT_TRUE(cells.ok());
  ASSERT_FALSE(cells->next_page_token.empty());
  EXPECT_EQ(store_->ListAuditEvents("c1", 0, cells->next_page_token).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(store_->ListAuditEvents("c1", -1, "").status().code(), StatusCode::kInvalidArgument);
  // Each cell sees its own changes only.
  ASSERT_EQ(All("c2").size(), 1u);
  EXPECT_EQ(All("c2")[0].resource, "cells/c2");
}

TEST_P(AuditTest, ASessionHoldsAtMostTheLimitOfPoints) {
  ASSERT_TRUE(store_->CreateCell(MakeCell("c1")).ok());
  Session s;
  s.cell_id = "c1";
  ASSERT_TRUE(store_->CreateSession(s).ok());
  const int batches = static_cast<int>(kMaxPointsPerSession / kMaxPointsPerBatch);
  for (int i = 0; i < batches; ++i) {
    ASSERT_TRUE(store_
                    ->AddPoints("c1", 1, "b" + std::to_string(i), MakePoints(kMaxPointsPerBatch, i),
                                "a", "s")
                    .ok());
  }
  auto over = store_->AddPoints("c1", 1, "over", MakePoints(1), "a", "s");
  ASSERT_EQ(over.status().code(), StatusCode::kResourceExhausted);
  EXPECT_NE(over.status().message().find("100000 points per session"), std::string::npos)
      << over.status().message();
  auto session = store_->GetSession("c1", 1);
  ASSERT_TRUE(session.ok());
  EXPECT_EQ(session->point_count, kMaxPointsPerSession);
  // A replay of a batch that landed is still answered.
  auto replay = store_->AddPoints("c1", 1, "b0", MakePoints(kMaxPointsPerBatch, 0), "a", "s");
  ASSERT_TRUE(replay.ok()) << replay.status().ToString();
  EXPECT_TRUE(replay->replayed);
}

HANDCLASP_BOTH_ENGINES(AuditTest);

}  // namespace
}  // namespace handclasp::db
