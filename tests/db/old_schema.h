// A store file at an older schema version with rows in it, as an old
// binary left it: the starting point of the migration tests and of the
// power-loss test's cuts during an upgrade.
#pragma once

#include <gtest/gtest.h>
#include <sqlite3.h>

#include <string>

#include "db/migrations.h"
#include "tests/db/test_util.h"

namespace handclasp::db::testing {

// Rows valid at every schema version >= 1 (later migrations only add
// columns with defaults and indexes).
inline constexpr const char* kOldData = R"sql(
INSERT INTO cells VALUES ('old', 'Old cell', '', 'l', 'IRB', 'floor', 0, 0, 1,
  'r', 'KR', 'ceiling', 0, 0, 2, 'carol', 100);
INSERT INTO sessions (cell_id, id, state, mount1, mount2, tool1_x, tool1_y,
  tool1_z, tool2_x, tool2_y, tool2_z, opened_by, open_time)
  VALUES ('old', 1, 1, 'floor', 'ceiling', 0, 0, 1, 0, 0, 2, 'carol', 200);
INSERT INTO points VALUES
  ('old', 1, 1, 1, 2, 3, 4, 5, 6, NULL, NULL, 'req-1', 'carol', 'ipv4:10.0.0.1', 300),
  ('old', 1, 2, 7, 8, 9, 10, 11, 12, '{"convention":"abb"}', NULL, 'req-1',
   'carol', 'ipv4:10.0.0.1', 300);
INSERT INTO point_requests VALUES ('old', 1, 'req-1', 1, 2, 300);
INSERT INTO calibrations (cell_id, version, session_id, r11, r12, r13, r21,
  r22, r23, r31, r32, r33, tx, ty, tz, qw, qx, qy, qz, euler_z1_deg,
  euler_y_deg, euler_z2_deg, model, estimator, options, point_ids,
  point_count, point_set_sha256, residuals, uncertainty, diagnostics,
  solver_summary, author, create_time)
  VALUES ('old', 1, 1, 1, 0, 0, 0, -1, 0, 0, 0, -1, 10, 20, 30, 0, 1, 0, 0,
  0, 180, 0, 'floor:ceiling', 'paper', NULL, '[1,2]', 2,
  '0123456789abcdef0123456789abcdef0123456789abcdef0123456789abcdef',
  '[0.5,0.25]', NULL, NULL, 'ok', 'carol', 400);
INSERT INTO activations VALUES ('old', 1, 1, 500, 'carol', 'first', NULL);
)sql";

// A file at schema `from` (rollback journal, as an old binary left it), with
// kOldData from version 1 on. Use with ASSERT_NO_FATAL_FAILURE.
inline void MakeOldFile(const std::string& path, int from) {
  RawDb raw(path);
  ASSERT_TRUE(internal::MigrateTo(raw.get(), from).ok());
  if (from >= 1) {
    ASSERT_EQ(raw.Exec(kOldData), SQLITE_OK) << raw.Message();
  }
}

}  // namespace handclasp::db::testing
