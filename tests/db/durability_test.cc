// "An acknowledged write survives a crash of the server": a child process
// writes through the store, acknowledges each write on a pipe only after the
// call returned, and is then killed with SIGKILL (no destructors, no
// checkpoint, no close). Everything it acknowledged must be in the file.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <string>
#include <vector>

#include "db/store.h"
#include "tests/db/test_util.h"

namespace handclasp::db {
namespace {

using testing::MakeCalibration;
using testing::MakeCell;
using testing::MakePoints;
using testing::TempDir;

TEST(Durability, AcknowledgedWritesSurviveAKilledServer) {
  TempDir dir;
  const std::string path = dir.File("h.db");
  int fds[2];
  ASSERT_EQ(pipe(fds), 0);
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    close(fds[0]);
    StatusOr<std::unique_ptr<Store>> opened = Store::OpenSqlite(path);
    if (!opened.ok()) _exit(2);
    Store& store = **opened;
    if (!store.CreateCell(MakeCell("c1")).ok()) _exit(3);
    Session s;
    s.cell_id = "c1";
    if (!store.CreateSession(s).ok()) _exit(4);
    for (int i = 0;; ++i) {
      const std::string request = "req-" + std::to_string(i);
      if (!store.AddPoints("c1", 1, request, MakePoints(2, i), "pc", "p").ok()) {
        _exit(5);
      }
      StatusOr<Calibration> c = store.InsertCalibration(MakeCalibration("c1", 1, {1}));
      if (!c.ok()) _exit(6);
      if (i % 3 == 0 && !store.Activate("c1", c->version, "job", "").ok()) {
        _exit(7);
      }
      const int32_t ack = static_cast<int32_t>(c->version);
      if (write(fds[1], &ack, sizeof ack) != sizeof ack) _exit(8);
    }
  }
  close(fds[1]);
  int32_t last_ack = 0;
  int32_t ack = 0;
  while (last_ack < 40 && read(fds[0], &ack, sizeof ack) == sizeof ack) {
    last_ack = ack;
  }
  ASSERT_EQ(kill(child, SIGKILL), 0);
  int status = 0;
  ASSERT_EQ(waitpid(child, &status, 0), child);
  // Drain acks written between our last read and the kill.
  while (read(fds[0], &ack, sizeof ack) == sizeof ack) last_ack = ack;
  close(fds[0]);
  ASSERT_TRUE(WIFSIGNALED(status)) << "child exited with " << status;
  ASSERT_GE(last_ack, 40);

  StatusOr<std::unique_ptr<Store>> reopened = Store::OpenSqlite(path);
  ASSERT_TRUE(reopened.ok()) << reopened.status().ToString();
  Store& store = **reopened;
  for (int v = 1; v <= last_ack; ++v) {
    StatusOr<Calibration> c = store.GetCalibration("c1", v);
    ASSERT_TRUE(c.ok()) << "acknowledged version " << v << " lost: " << c.status().ToString();
  }
  StatusOr<Session> session = store.GetSession("c1", 1);
  ASSERT_TRUE(session.ok());
  EXPECT_GE(session->point_count, 2 * last_ack);
  StatusOr<ActiveCalibration> active = store.GetActiveCalibration("c1", {});
  ASSERT_TRUE(active.ok());
  EXPECT_GE(active->activation.seq, (last_ack - 1) / 3 + 1);
}

}  // namespace
}  // namespace handclasp::db
