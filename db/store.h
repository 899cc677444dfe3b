// The calibration store: cells, sessions, points, immutable calibration
// versions and the append-only activation history, behind a small interface
// so another engine can be added later without touching the service.
//
// Ids and names (resource names are built and parsed in one place,
// core/resource_names.h, by the store for its messages and audit events and
// by the server for the API):
//   cells/{cell}                         cell id chosen by the client:
//                                        [a-z]([a-z0-9-]{0,61}[a-z0-9])?
//   cells/{cell}/sessions/{session}      int64, 1, 2, 3 ... per cell
//   .../sessions/{session}/points/{pt}   int64, 1, 2, 3 ... per session
//   cells/{cell}/calibrations/{version}  int64, 1, 2, 3 ... per cell
//   activation events                    seq int64, 1, 2, 3 ... per cell
// Numbers are allocated inside the write transaction, gapless, never reused.
//
// Times are int64 microseconds since the Unix epoch, UTC ("*_time_us"),
// taken from SqliteOptions::clock_us. Per cell, calibration create times and
// activation times never decrease: if the clock steps back, the new record
// gets the previous record's time. So version order == time order, and
// activation seq order == activation time order.
//
// Calibration state is derived, never stored or updated:
//   REJECTED   a rejection record exists (rejected versions cannot be
//              activated; the active version cannot be rejected)
//   ACTIVE     it is the version of the cell's latest activation event
//   SUPERSEDED it was activated before but is no longer active
//   CANDIDATE  none of the above
// "Active at time T" is the version of the latest activation event with
// activated_time_us <= T. Rollback is activating an older version, which
// appends a new event; nothing is ever overwritten or deleted.
//
// Every change (the eight write functions) appends an audit event in the
// change's own transaction: who (the actor), what (action, resource, details), when, and
// from where (`peer`, the network address the server saw; empty for
// in-process callers). A change and its audit event land or fail together.
//
// Every function runs in exactly one SQLite transaction (writes use
// BEGIN IMMEDIATE and are durable — synchronous=FULL — once the function
// returns ok). Nothing is written when a function returns an error.
// Errors are the project's Status (core/status.h) with a canonical code and
// a message that names the resource; Status::engine_code() keeps SQLite's
// extended result code for logs and tests.
// A Store is thread-safe: call it from any number of threads.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "core/status.h"

namespace handclasp::db {

// ---------------------------------------------------------------------------
// Records. Fields marked "output only" are ignored on create and filled in by
// the store.

struct Robot {
  std::string name;   // e.g. "left"
  std::string model;  // e.g. "ABB IRB 6700"
  // "floor" | "wall" | "ceiling" | "tilted:<deg>" | "unknown". Must be
  // non-empty; the store does not parse it (the server validates it).
  std::string mount;
  std::array<double, 3> tool_offset_mm{0.0, 0.0, 0.0};  // tool tip in flange
};

struct Cell {
  std::string id;  // "c1" in cells/c1
  std::string display_name;
  std::string description;
  Robot robot1;
  Robot robot2;
  std::string created_by;
  int64_t create_time_us = 0;  // output only
};

enum class SessionState { kOpen = 1, kClosed = 2 };

struct Session {
  std::string cell_id;
  int64_t id = 0;                            // output only
  SessionState state = SessionState::kOpen;  // output only
  std::string description;
  // The installation the points were recorded with. On create, an empty
  // mount copies that robot's mount AND tool offset from the cell.
  std::string mount1;
  std::string mount2;
  std::array<double, 3> tool_offset1_mm{0.0, 0.0, 0.0};
  std::array<double, 3> tool_offset2_mm{0.0, 0.0, 0.0};
  std::string opened_by;
  int64_t open_time_us = 0;              // output only
  std::optional<int64_t> close_time_us;  // output only
  std::string closed_by;                 // output only
  int64_t point_count = 0;               // output only, incl. excluded
  int64_t excluded_count = 0;            // output only
};

// One handclasp as pushed by a client.
struct NewPoint {
  std::array<double, 3> p1_mm{0.0, 0.0, 0.0};  // tool tip in robot 1's base
  std::array<double, 3> p2_mm{0.0, 0.0, 0.0};  // same tip in robot 2's base
  // Optional raw controller poses, JSON text opaque to the store (e.g.
  // {"convention":"abb","values":[...]}); empty = not given. Must be valid
  // JSON when given.
  std::string raw_pose1_json;
  std::string raw_pose2_json;
};

struct Point {
  std::string cell_id;
  int64_t session_id = 0;
  int64_t id = 0;
  std::array<double, 3> p1_mm{0.0, 0.0, 0.0};
  std::array<double, 3> p2_mm{0.0, 0.0, 0.0};
  std::string raw_pose1_json;
  std::string raw_pose2_json;
  int64_t create_time_us = 0;
  std::string request_id;  // of the AddPoints batch that created it
  std::string actor;       // authenticated caller
  std::string source;      // where it came from: the peer address
  // Exclusion is a one-way state change recorded in an append-only table.
  bool excluded = false;
  std::string exclusion_reason;
  std::string excluded_by;
  int64_t exclusion_time_us = 0;
};

struct AddPointsResult {
  std::vector<int64_t> point_ids;  // in batch order
  bool replayed = false;           // true: this request_id had landed before; nothing
                                   // was written and the original ids are returned
};

enum class CalibrationState {
  kCandidate = 1,
  kActive = 2,
  kSuperseded = 3,
  kRejected = 4,
};
const char* CalibrationStateName(CalibrationState state);  // "CANDIDATE"...

struct Rejection {
  std::string cell_id;
  int64_t version = 0;
  int64_t reject_time_us = 0;
  std::string actor;
  std::string reason;
};

struct Calibration {
  std::string cell_id;
  int64_t version = 0;  // output only
  // The session whose points were solved; nullopt for an imported result
  // (then point_ids must be empty).
  std::optional<int64_t> session_id;
  // b1_T_b2: p1 = R * p2 + t. R row-major, t in mm.
  std::array<double, 9> b1_R_b2{1, 0, 0, 0, 1, 0, 0, 0, 1};
  std::array<double, 3> b1_t_b2_mm{0.0, 0.0, 0.0};
  std::array<double, 4> quaternion_wxyz{1.0, 0.0, 0.0, 0.0};
  std::array<double, 3> euler_zyz_deg{0.0, 0.0, 0.0};
  std::string model;         // e.g. "floor:wall"
  std::string estimator;     // "paper" | "optimal" | "robust"
  std::string options_json;  // JSON text; empty = none
  // The exact point set: ids in the session (all must exist), and the
  // server-computed SHA-256 of their content, 64 lowercase hex digits.
  std::vector<int64_t> point_ids;
  std::string point_set_sha256;
  // Opaque JSON text, empty = none.
  std::string residuals_json;
  std::string uncertainty_json;
  std::string diagnostics_json;
  // The tool offsets estimated with the base frame: a JSON array, empty = none.
  std::string tool_offsets_json;
  std::string solver_summary;  // free text
  std::string label;           // short free text, e.g. "after crash repair"
  std::string author;
  int64_t create_time_us = 0;  // output only
  // Output only; the CURRENT state (also when read via "active at T").
  CalibrationState state = CalibrationState::kCandidate;
  std::optional<Rejection> rejection;  // output only, set when kRejected
};

struct ActivationEvent {
  std::string cell_id;
  int64_t seq = 0;  // 1, 2, 3 ... per cell
  int64_t version = 0;
  int64_t activated_time_us = 0;
  std::string actor;
  std::string reason;
  std::optional<int64_t> previous_version;  // nullopt for the first event
};

struct ActiveCalibration {
  Calibration calibration;
  ActivationEvent activation;  // the event that made it active
};

// One change, as the audit log keeps it. Output only.
struct AuditEvent {
  int64_t seq = 0;  // global order of changes, 1, 2, 3 ... (gaps possible)
  std::string cell_id;
  int64_t time_us = 0;  // the change's own time (e.g. the activation time)
  std::string actor;
  // Network address of the caller ("ipv4:10.0.0.7:51234"); empty in-process;
  // "unknown (before schema 4)" for changes made before the audit log existed.
  std::string peer;
  // CreateCell | CreateSession | CloseSession | AddPoints | ExcludePoint |
  // CreateCalibration | ActivateCalibration | RejectCalibration
  std::string action;
  std::string resource;      // "cells/c1/sessions/2", ".../calibrations/7"
  std::string details_json;  // a JSON object: counts, versions, reasons
};

// kBasic leaves point_ids, residuals_json, uncertainty_json,
// diagnostics_json and solver_summary empty (cheap listings).
enum class CalibrationView { kFull, kBasic };

struct CalibrationFilter {
  std::optional<int64_t> since_us;  // create_time_us >= since
  std::optional<int64_t> until_us;  // create_time_us <  until
  std::optional<CalibrationState> state;
  CalibrationView view = CalibrationView::kFull;
};

// A page of a list. next_page_token is empty if and only if there are no
// more items. Tokens are opaque and only valid for the same list call
// (same parent and filter); otherwise kInvalidArgument.
template <typename T>
struct Page {
  std::vector<T> items;
  std::string next_page_token;
};

// page_size: 0 = default (50); larger than 1000 is clamped to 1000;
// negative = kInvalidArgument.
inline constexpr int kDefaultPageSize = 50;
inline constexpr int kMaxPageSize = 1000;
inline constexpr int kMaxPointsPerBatch = 10000;
// A session holds at most this many points (excluded ones included): it
// bounds the work of one solve. Beyond: kResourceExhausted.
inline constexpr int64_t kMaxPointsPerSession = 100000;
// A request_id (the exactly-once key of AddPoints and the writes below) is
// at most this long.
inline constexpr size_t kMaxRequestIdLength = 128;

// --- exactly once ------------------------------------------------------------
// Besides AddPoints (which keeps its own record per session, point_requests),
// six writes a job may retry take a request id. A retry with the same id in
// the same cell and the same content writes nothing and returns the FIRST
// call's resource (the same session, point, version, activation event or
// rejection, read as it is now); the same id with another method or other
// content is kInvalidArgument naming the id and what differs. An empty id
// keeps the write un-deduplicated. The id, the content hash and the result's
// key go to the request log in the transaction of the write they guard.

// The API method a logged request served.
enum class RequestMethod {
  kCreateSession = 1,
  kCloseSession = 2,
  kExcludePoint = 3,
  kSolveSession = 4,  // InsertCalibration
  kActivateCalibration = 5,
  kRejectCalibration = 6,
};
const char* RequestMethodName(RequestMethod method);  // "SolveSession"...

struct RequestKey {
  std::string request_id;  // empty: no dedup; at most kMaxRequestIdLength
  // With a request_id: SHA-256, 64 lowercase hex digits, of the request's
  // canonical content without the request_id, computed by the caller (the
  // server hashes the API fields). Equal hashes = the same request.
  std::string content_sha256;
  // The same content field by field, (API field name, a digest of its
  // value): only to name the fields that differ when an id is reused.
  std::vector<std::pair<std::string, std::string>> field_digests;
};

// A request as the log keeps it. Output only.
struct LoggedRequest {
  std::string cell_id;
  std::string request_id;
  RequestMethod method = RequestMethod::kCreateSession;
  std::string content_sha256;
  // The resource it acted on or created ("cells/c1/calibrations/7") and
  // that resource's key in the cell: the session id (CreateSession,
  // CloseSession), point id (ExcludePoint), version (SolveSession,
  // RejectCalibration) or activation seq (ActivateCalibration).
  std::string resource;
  int64_t result_key = 0;
  int64_t create_time_us = 0;
};

struct SqliteOptions {
  // Wait this long for another writer's lock before kUnavailable.
  int busy_timeout_ms = 5000;
  // Reader connections (WAL lets them run beside the single writer). A read
  // waits when all are in use.
  int max_readers = 8;
  // Create the file (and the schema) when it does not exist.
  bool create_if_missing = true;
  // Group commit (sqlite_store.h): the most writes one transaction carries;
  // 1 = a transaction (and an fsync) per write.
  int max_group_writes = 256;
  // WAL checkpoints run on a thread of their own once the WAL holds this many
  // pages (sqlite_checkpointer.h), never inside a write's COMMIT; 0: never
  // (tests only: the WAL then grows until the store is closed).
  int checkpoint_pages = 1000;
  // Microseconds since the Unix epoch, UTC. Default: the system clock.
  std::function<int64_t()> clock_us;
};

// The PostgreSQL engine (db/postgres_store.h). Several handclaspd may share
// one database: numbering, exactly-once and the history rules hold across
// them, because every write locks its cell's row first.
struct PostgresOptions {
  // Connections the store keeps open; a call waits (up to
  // acquire_timeout_ms) when all are in use.
  int pool_size = 16;
  int acquire_timeout_ms = 10000;
  // libpq connect_timeout, and the server-side statement_timeout of every
  // connection: no call waits on the database longer than this.
  int connect_timeout_ms = 5000;
  int statement_timeout_ms = 30000;
  // A write that fails with a serialization failure or a deadlock is run
  // again, up to this many times, before kAborted.
  int max_conflict_retries = 8;
  // Concurrent AddPoints to one cell share a transaction (postgres_store.h):
  // the most one transaction carries; 1 = a transaction per write. Each is a
  // statement and a round trip, all within one statement_timeout.
  int max_group_writes = 32;
  // The password (handclaspd --db-password-file); empty: libpq's own
  // (PGPASSFILE, ~/.pgpass). Never logged, never part of Describe().
  std::string password;
  // Microseconds since the Unix epoch, UTC. Default: the system clock.
  std::function<int64_t()> clock_us;
};

// How the writes were committed (group commit: sqlite_store.h), since the
// store was opened.
struct WriteStats {
  int64_t transactions = 0;         // write transactions run (committed or not)
  int64_t writes = 0;               // write calls they carried
  int64_t largest_group = 0;        // the most writes one transaction carried
  int64_t checkpoints = 0;          // WAL checkpoints run by the background thread
  int64_t checkpoint_failures = 0;  // that could not run (busy, I/O); tried again later
};

// ---------------------------------------------------------------------------

class Store {
 public:
  virtual ~Store() = default;

  // Opens (creating if allowed) a SQLite file, applies pending migrations
  // and refuses a file whose schema is newer than this binary
  // (kFailedPrecondition) or that is not a handclasp database.
  // `path` must name a file (":memory:" is not supported).
  static StatusOr<std::unique_ptr<Store>> OpenSqlite(const std::string& path,
                                                     const SqliteOptions& options = {});

  // Connects to a PostgreSQL database given as a libpq URI
  // ("postgresql://user@host:5432/handclasp"), applies pending migrations
  // under an advisory lock (two servers starting together apply each step
  // once) and refuses a schema newer than this binary (kFailedPrecondition).
  // An unreachable database is kUnavailable.
  static StatusOr<std::unique_ptr<Store>> OpenPostgres(const std::string& uri,
                                                       const PostgresOptions& options = {});
  // True for "postgresql://..." and "postgres://...": what --db tells apart
  // from a file path.
  static bool IsPostgresUri(const std::string& db);

  // "sqlite 3.40.1, schema 5, /var/lib/handclasp/handclasp.db"
  virtual std::string Describe() const = 0;
  // A trivial read; for the health service.
  virtual Status Ping() = 0;
  // Counters of the write path (for metrics and tests); zeros when the
  // engine does not count.
  virtual WriteStats GetWriteStats() const { return {}; }
  // Calls `on_activation(cell_id)`, from a thread of the store, after an
  // activation event was appended to a cell, whichever server appended it
  // (an engine shared by several servers tells each of them). Returns false
  // when the engine has no such feed: then only the activations made through
  // this process are known at once and watchers poll. Call at most once,
  // before serving; the callback must be cheap and must not call the store.
  // NOLINTNEXTLINE(performance-unnecessary-value-param): engines keep it
  virtual bool SubscribeActivations(std::function<void(const std::string& cell_id)> on_activation) {
    (void)on_activation;
    return false;
  }

  // --- cells -------------------------------------------------------------
  // kInvalidArgument: bad id or empty mount. kAlreadyExists: id taken.
  // `peer` (every write function has one): where the change came from, for
  // the audit log.
  virtual StatusOr<Cell> CreateCell(const Cell& cell, const std::string& peer = {}) = 0;
  virtual StatusOr<Cell> GetCell(const std::string& cell_id) = 0;
  // Ordered by id.
  virtual StatusOr<Page<Cell>> ListCells(int page_size, const std::string& page_token) = 0;

  // --- sessions ----------------------------------------------------------
  // kNotFound: no such cell. Returns the session with its new id; a replay
  // of `request` returns the first call's session as it is now.
  virtual StatusOr<Session> CreateSession(const Session& session, const std::string& peer = {},
                                          const RequestKey& request = {}) = 0;
  virtual StatusOr<Session> GetSession(const std::string& cell_id, int64_t session_id) = 0;
  // Newest first.
  virtual StatusOr<Page<Session>> ListSessions(const std::string& cell_id, int page_size,
                                               const std::string& page_token) = 0;
  // kFailedPrecondition: already closed (but a replay of `request` returns
  // the session it closed).
  virtual StatusOr<Session> CloseSession(const std::string& cell_id, int64_t session_id,
                                         const std::string& actor, const std::string& peer = {},
                                         const RequestKey& request = {}) = 0;

  // --- points ------------------------------------------------------------
  // Exactly once per (cell, session, request_id): a repeat with the same
  // request_id and identical points returns the original ids with
  // replayed=true (also after the session was closed); with different
  // points it is kInvalidArgument. An empty request_id disables that.
  // kFailedPrecondition: session closed. kInvalidArgument: empty batch,
  // more than kMaxPointsPerBatch, non-finite coordinate, bad JSON,
  // request_id longer than kMaxRequestIdLength. kResourceExhausted: the session
  // would hold more than kMaxPointsPerSession points. `source` is stored
  // with each point (the client may name its cell PC there); `peer` goes to
  // the audit log. A replay writes nothing, so it is not audited.
  virtual StatusOr<AddPointsResult> AddPoints(const std::string& cell_id, int64_t session_id,
                                              const std::string& request_id,
                                              const std::vector<NewPoint>& points,
                                              const std::string& actor, const std::string& source,
                                              const std::string& peer = {}) = 0;
  // Ordered by id.
  virtual StatusOr<Page<Point>> ListPoints(const std::string& cell_id, int64_t session_id,
                                           int page_size, const std::string& page_token) = 0;
  // All points of a session (excluded ones included, flagged) from one
  // consistent snapshot: what SolveSession reads.
  virtual StatusOr<std::vector<Point>> GetAllPoints(const std::string& cell_id,
                                                    int64_t session_id) = 0;
  // One-way. Allowed in open and closed sessions. kAlreadyExists: already
  // excluded (a replay of `request` returns the point instead). Returns the
  // point with its exclusion.
  virtual StatusOr<Point> ExcludePoint(const std::string& cell_id, int64_t session_id,
                                       int64_t point_id, const std::string& reason,
                                       const std::string& actor, const std::string& peer = {},
                                       const RequestKey& request = {}) = 0;

  // --- calibrations (immutable) ------------------------------------------
  // Stores a new CANDIDATE version (the next number for the cell) and
  // returns it as stored. kNotFound: no such cell or session.
  // kFailedPrecondition: a point id not in the session. kInvalidArgument:
  // non-finite numbers, bad hash, bad JSON, duplicate point ids.
  // There is deliberately no update and no delete. A replay of `request`
  // (a SolveSession) stores nothing and returns the version the first call
  // stored, as it is now.
  virtual StatusOr<Calibration> InsertCalibration(const Calibration& record,
                                                  const std::string& peer = {},
                                                  const RequestKey& request = {}) = 0;
  virtual StatusOr<Calibration> GetCalibration(const std::string& cell_id, int64_t version) = 0;
  // at_time_us = nullopt: the active one now. kNotFound when no version was
  // active at that time (before the first activation) or no such cell.
  virtual StatusOr<ActiveCalibration> GetActiveCalibration(const std::string& cell_id,
                                                           std::optional<int64_t> at_time_us) = 0;
  // Newest (highest version) first.
  virtual StatusOr<Page<Calibration>> ListCalibrations(const std::string& cell_id,
                                                       const CalibrationFilter& filter,
                                                       int page_size,
                                                       const std::string& page_token) = 0;

  // Appends an activation event making `version` active (also an older
  // one: rollback). kNotFound: no such version. kFailedPrecondition: the
  // version is REJECTED. kAlreadyExists: it is already the active one. A
  // replay of `request` appends nothing and returns the first call's event.
  virtual StatusOr<ActivationEvent> Activate(const std::string& cell_id, int64_t version,
                                             const std::string& actor, const std::string& reason,
                                             const std::string& peer = {},
                                             const RequestKey& request = {}) = 0;
  // Records a rejection. kNotFound: no such version. kFailedPrecondition:
  // it is the active one. kAlreadyExists: already rejected (a replay of
  // `request` returns the first call's rejection instead).
  virtual StatusOr<Rejection> Reject(const std::string& cell_id, int64_t version,
                                     const std::string& actor, const std::string& reason,
                                     const std::string& peer = {},
                                     const RequestKey& request = {}) = 0;
  // Events with seq > after_seq, oldest first, at most `limit` (0 = 1000).
  // For WatchCalibrations: poll with the last seq seen.
  virtual StatusOr<std::vector<ActivationEvent>> ListActivations(const std::string& cell_id,
                                                                 int64_t after_seq, int limit) = 0;

  // --- audit ---------------------------------------------------------------
  // The cell's audit events, newest first. kNotFound: no such cell.
  virtual StatusOr<Page<AuditEvent>> ListAuditEvents(const std::string& cell_id, int page_size,
                                                     const std::string& page_token) = 0;

  // --- request log -----------------------------------------------------------
  // The earlier request under request.request_id in the cell, nullopt when
  // the id is new (or empty). kInvalidArgument when it served another method
  // or other content, as in the writes. For SolveSession, which checks the
  // log before the expensive solve (InsertCalibration checks again inside
  // its transaction). A read: it writes nothing.
  virtual StatusOr<std::optional<LoggedRequest>> FindRequest(const std::string& cell_id,
                                                             RequestMethod method,
                                                             const RequestKey& request) = 0;
};

}  // namespace handclasp::db
