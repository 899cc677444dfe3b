// A GoogleTest fixture around one real handclaspd: SetUp starts it on a
// loopback port with a fresh SQLite file in a temp folder of its own and
// waits until it serves; TearDown stops it (SIGTERM, expecting exit 0) and
// removes the folder, which a failed test keeps for its logs. The CLI
// processes a test starts see HANDCLASP_ACTOR = the fixture's actor and no
// HANDCLASP_SERVER or HANDCLASP_SPOOL of the environment the tests run in.
#pragma once

#include <gtest/gtest.h>

#include <cstdlib>
#include <memory>
#include <string>
#include <utility>

#include "tests/e2e/server_process.h"

namespace handclasp::testing {

class ServerFixture : public ::testing::Test {
 protected:
  // `db` is the database path inside the temp folder.
  explicit ServerFixture(std::string actor, std::string db = "handclasp.db")
      : actor_(std::move(actor)), db_(std::move(db)) {}

  void SetUp() override {
    setenv("HANDCLASP_ACTOR", actor_.c_str(), 1);
    unsetenv("HANDCLASP_SERVER");
    unsetenv("HANDCLASP_SPOOL");
    dir_ = MakeTempDir();
    ASSERT_FALSE(dir_.empty());
    server_ = std::make_unique<ServerProcess>(dir_, dir_ + "/" + db_);
    std::string error;
    ASSERT_TRUE(server_->Start(&error)) << error;
    ASSERT_TRUE(server_->WaitServing()) << server_->stderr_text();
  }

  void TearDown() override {
    if (server_ && server_->running()) {
      EXPECT_EQ(server_->Terminate(), 0) << server_->stderr_text();
    }
    server_.reset();
    if (!HasFailure()) RemoveDir(dir_);
  }

  const std::string& actor() const { return actor_; }

  std::string dir_;
  std::unique_ptr<ServerProcess> server_;

 private:
  std::string actor_;
  std::string db_;
};

}  // namespace handclasp::testing
