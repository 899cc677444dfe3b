// Internal to db/: the PostgreSQL engine's SQL, its rows to records, and the
// queries several store methods share. Each runs inside the caller's
// transaction (PgTx) on the caller's leased connection; libpqxx exceptions
// propagate to the store's transaction runner (postgres_store.h), which maps
// them to a Status.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "core/status.h"
#include "db/postgres_pool.h"
#include "db/store.h"
#include "db/store_contract.h"

namespace handclasp::db::internal {

#define HC_PG_CELL_COLUMNS                                                   \
  "id, display_name, description, robot1_name, robot1_model, robot1_mount, " \
  "robot1_tool_x, robot1_tool_y, robot1_tool_z, robot2_name, robot2_model, " \
  "robot2_mount, robot2_tool_x, robot2_tool_y, robot2_tool_z, created_by, "  \
  "create_time"

// The point count is the highest point id: ids are gapless 1..n per session
// and points are never deleted (verify-store checks both), so it is one
// index seek, where count(*) read every point of the session on every
// AddPoints.
#define HC_PG_SESSION_SELECT                                             \
  "SELECT s.cell_id, s.id, s.state, s.description, s.mount1, s.mount2, " \
  "s.tool1_x, s.tool1_y, s.tool1_z, s.tool2_x, s.tool2_y, s.tool2_z, "   \
  "s.opened_by, s.open_time, s.close_time, s.closed_by, "                \
  "(SELECT coalesce(max(p.id), 0) FROM points p "                        \
  "   WHERE p.cell_id = s.cell_id AND p.session_id = s.id), "            \
  "(SELECT count(*) FROM point_exclusions e "                            \
  "   WHERE e.cell_id = s.cell_id AND e.session_id = s.id) "             \
  "FROM sessions s "

#define HC_PG_POINT_SELECT                                                  \
  "SELECT p.cell_id, p.session_id, p.id, p.p1_x, p.p1_y, p.p1_z, p.p2_x, "  \
  "p.p2_y, p.p2_z, p.raw_pose1, p.raw_pose2, p.create_time, p.request_id, " \
  "p.actor, p.source, (e.point_id IS NOT NULL)::int, e.reason, e.actor, "   \
  "e.exclusion_time "                                                       \
  "FROM points p LEFT JOIN point_exclusions e ON e.cell_id = p.cell_id "    \
  "AND e.session_id = p.session_id AND e.point_id = p.id "

#define HC_PG_ACTIVATION_COLUMNS \
  "cell_id, seq, version, activated_time, actor, reason, previous_version"

// Derived state, given an SQL expression for the cell's active version
// (NULL if none).
#define HC_PG_CALIBRATION_STATE_FOR(active)                             \
  "(CASE WHEN r.version IS NOT NULL THEN 4 WHEN c.version = " active    \
  " THEN 2 WHEN EXISTS (SELECT 1 FROM activations a WHERE a.cell_id = " \
  "c.cell_id AND a.version = c.version) THEN 3 ELSE 1 END)"
// The active version read in the same statement (so in the same snapshot)
// from the cell's latest activation: $1 = the cell.
#define HC_PG_ACTIVE_VERSION_OF_CELL                                              \
  "(SELECT la.version FROM activations la WHERE la.cell_id = $1 ORDER BY la.seq " \
  "DESC LIMIT 1)"

// The calibration columns PgReadCalibration reads, given SQL for the active
// version and for "the full view" (false leaves the long columns empty).
#define HC_PG_CALIBRATION_SELECT_FOR(active, full) \
  "SELECT c.cell_id, c.version, c.session_id, c.r11, c.r12, c.r13, c.r21, "      \
  "c.r22, c.r23, c.r31, c.r32, c.r33, c.tx, c.ty, c.tz, c.qw, c.qx, c.qy, "      \
  "c.qz, c.euler_z1_deg, c.euler_y_deg, c.euler_z2_deg, c.model, "               \
  "c.estimator, c.options, "                                                     \
  "CASE WHEN " full " THEN c.point_ids ELSE '[]' END, c.point_set_sha256, "   \
  "CASE WHEN " full " THEN c.residuals END, "                                 \
  "CASE WHEN " full " THEN c.uncertainty END, "                               \
  "CASE WHEN " full " THEN c.diagnostics END, "                               \
  "CASE WHEN " full " THEN c.solver_summary ELSE '' END, c.label, c.author, " \
  "c.create_time, r.reject_time, r.actor, r.reason, " HC_PG_CALIBRATION_STATE_FOR(active) \
  " AS state, c.tool_offsets "                                                   \
  "FROM calibrations c LEFT JOIN rejections r ON r.cell_id = c.cell_id "         \
  "AND r.version = c.version "

// $1 cell, $2 session, $3 after id, $4 limit (NULL: all).
inline constexpr PgQuery kPgPointList{
    "point_list", HC_PG_POINT_SELECT
    "WHERE p.cell_id = $1 AND p.session_id = $2 AND p.id > $3 ORDER BY p.id LIMIT $4::bigint"};

Cell PgReadCell(const pqxx::row& row);
Session PgReadSession(const pqxx::row& row);
Point PgReadPoint(const pqxx::row& row);
StatusOr<Calibration> PgReadCalibration(const pqxx::row& row);
ActivationEvent PgReadActivation(const pqxx::row& row);

// The cell's row, locked FOR UPDATE until the transaction ends: the first
// statement of every write but CreateCell. Writes to one cell therefore run
// one at a time, across every server sharing the database, so `max + 1`
// numbering and the request-log lookups cannot race.
StatusOr<Cell> PgLockCell(PgTx& tx, const std::string& cell);

StatusOr<Cell> PgSelectCell(PgTx& tx, const std::string& cell);
Status PgRequireCell(PgTx& tx, const std::string& cell);
// kNotFound names the cell when it is the cell that is missing.
StatusOr<Session> PgSelectSession(PgTx& tx, const std::string& cell, int64_t session);
StatusOr<Point> PgSelectPoint(PgTx& tx, const std::string& cell, int64_t session, int64_t point);
StatusOr<std::optional<ActivationEvent>> PgLatestActivation(PgTx& tx, const std::string& cell);
StatusOr<ActivationEvent> PgSelectActivation(PgTx& tx, const std::string& cell, int64_t seq);
StatusOr<Calibration> PgSelectCalibration(PgTx& tx, const std::string& cell, int64_t version);
// The cell's active calibration with its activation, one statement (so one
// snapshot even outside a transaction); nullopt when nothing was activated.
StatusOr<std::optional<ActiveCalibration>> PgSelectActiveCalibration(PgTx& tx,
                                                                     const std::string& cell);

// The request log (store_contract.h has the comparison and its messages).
StatusOr<std::optional<LoggedRequest>> PgFindLoggedRequest(PgTx& tx, const std::string& cell_id,
                                                           RequestMethod method,
                                                           const RequestKey& key);
void PgLogRequest(PgTx& tx, const std::string& cell_id, RequestMethod method, const RequestKey& key,
                  const std::string& resource, int64_t result_key, int64_t time_us);

void PgAppendAudit(PgTx& tx, const AuditRecord& record);

}  // namespace handclasp::db::internal
