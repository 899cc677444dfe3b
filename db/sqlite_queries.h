// Internal to db/: the SQL of the store's queries. The hot ones are named
// constants so that tests can check their query plans (index lookups, no
// full scans, no sorting) on exactly the text the store runs.
#pragma once

namespace handclasp::db::internal {

#define HC_CELL_COLUMNS                                                      \
  "id, display_name, description, robot1_name, robot1_model, robot1_mount, " \
  "robot1_tool_x, robot1_tool_y, robot1_tool_z, robot2_name, robot2_model, " \
  "robot2_mount, robot2_tool_x, robot2_tool_y, robot2_tool_z, created_by, "  \
  "create_time"

// The point count is the highest point id: ids are gapless 1..n per session
// and points are never deleted (verify-store checks both), so it is one
// index seek, where count(*) read every point of the session on every
// AddPoints.
#define HC_SESSION_SELECT                                                \
  "SELECT s.cell_id, s.id, s.state, s.description, s.mount1, s.mount2, " \
  "s.tool1_x, s.tool1_y, s.tool1_z, s.tool2_x, s.tool2_y, s.tool2_z, "   \
  "s.opened_by, s.open_time, s.close_time, s.closed_by, "                \
  "(SELECT coalesce(max(p.id), 0) FROM points p "                        \
  "   WHERE p.cell_id = s.cell_id AND p.session_id = s.id), "            \
  "(SELECT count(*) FROM point_exclusions e "                            \
  "   WHERE e.cell_id = s.cell_id AND e.session_id = s.id) "             \
  "FROM sessions s "

#define HC_POINT_SELECT                                                     \
  "SELECT p.cell_id, p.session_id, p.id, p.p1_x, p.p1_y, p.p1_z, p.p2_x, "  \
  "p.p2_y, p.p2_z, p.raw_pose1, p.raw_pose2, p.create_time, p.request_id, " \
  "p.actor, p.source, e.point_id IS NOT NULL, e.reason, e.actor, "          \
  "e.exclusion_time "                                                       \
  "FROM points p LEFT JOIN point_exclusions e ON e.cell_id = p.cell_id "    \
  "AND e.session_id = p.session_id AND e.point_id = p.id "

// ?2 = the cell's active version (NULL if none), ?3 = 1 for the full view.
#define HC_CALIBRATION_STATE                                              \
  "(CASE WHEN r.version IS NOT NULL THEN 4 WHEN c.version = ?2 THEN 2 "   \
  "WHEN EXISTS (SELECT 1 FROM activations a WHERE a.cell_id = c.cell_id " \
  "AND a.version = c.version) THEN 3 ELSE 1 END)"

#define HC_CALIBRATION_SELECT                                                \
  "SELECT c.cell_id, c.version, c.session_id, c.r11, c.r12, c.r13, c.r21, "  \
  "c.r22, c.r23, c.r31, c.r32, c.r33, c.tx, c.ty, c.tz, c.qw, c.qx, c.qy, "  \
  "c.qz, c.euler_z1_deg, c.euler_y_deg, c.euler_z2_deg, c.model, "           \
  "c.estimator, c.options, "                                                 \
  "CASE WHEN ?3 THEN c.point_ids ELSE '[]' END, c.point_set_sha256, "        \
  "CASE WHEN ?3 THEN c.residuals END, CASE WHEN ?3 THEN c.uncertainty END, " \
  "CASE WHEN ?3 THEN c.diagnostics END, "                                    \
  "CASE WHEN ?3 THEN c.solver_summary ELSE '' END, c.label, c.author, "      \
  "c.create_time, r.reject_time, r.actor, r.reason, " HC_CALIBRATION_STATE   \
  ", c.tool_offsets "                                                        \
  "FROM calibrations c LEFT JOIN rejections r ON r.cell_id = c.cell_id "     \
  "AND r.version = c.version "

#define HC_ACTIVATION_COLUMNS \
  "cell_id, seq, version, activated_time, actor, reason, previous_version"

// One session: ?1 cell, ?2 session.
inline constexpr char kSelectSessionSql[] = HC_SESSION_SELECT "WHERE s.cell_id = ?1 AND s.id = ?2";

// Parameters: ?1 cell, ?2 active version (NULL if none), ?3 1 = full view,
// ?4 version.
inline constexpr char kSelectCalibrationSql[] =
    HC_CALIBRATION_SELECT "WHERE c.cell_id = ?1 AND c.version = ?4";

// History, newest first: ?1 cell, ?2 active version, ?3 full view,
// ?4..?5 version range, ?6 state (0 = any), ?7 limit.
inline constexpr char kListCalibrationsSql[] = HC_CALIBRATION_SELECT
    "WHERE c.cell_id = ?1 AND c.version BETWEEN ?4 AND ?5 "
    "AND (?6 = 0 OR " HC_CALIBRATION_STATE
    " = ?6) "
    "ORDER BY c.version DESC LIMIT ?7";

// Time window -> version range (create times never decrease with version).
inline constexpr char kFirstVersionAtOrAfterSql[] =
    "SELECT version FROM calibrations WHERE cell_id = ?1 AND "
    "create_time >= ?2 ORDER BY create_time, version LIMIT 1";
inline constexpr char kLastVersionBeforeSql[] =
    "SELECT version FROM calibrations WHERE cell_id = ?1 AND "
    "create_time < ?2 ORDER BY create_time DESC, version DESC LIMIT 1";
inline constexpr char kLastCalibrationSql[] =
    "SELECT version, create_time FROM calibrations WHERE cell_id = ?1 "
    "ORDER BY version DESC LIMIT 1";

inline constexpr char kLatestActivationSql[] =
    "SELECT " HC_ACTIVATION_COLUMNS
    " FROM activations WHERE cell_id = ?1 ORDER BY seq DESC LIMIT 1";

// "Active at T": ?1 cell, ?2 T.
inline constexpr char kActiveAtSql[] =
    "SELECT " HC_ACTIVATION_COLUMNS
    " FROM activations WHERE cell_id = ?1 AND activated_time <= ?2 "
    "ORDER BY activated_time DESC, seq DESC LIMIT 1";

}  // namespace handclasp::db::internal
