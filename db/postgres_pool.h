// Internal to db/: the PostgreSQL engine's connections. A fixed-size pool
// of libpqxx connections, each leased to one thread for one whole
// transaction (so a connection, and the statements prepared on it, are never
// used by two threads at once), and the mapping of libpqxx's exceptions to
// the project's Status.
//
// A connection that broke (the server restarted, an administrator ended the
// backend, the network went away) is dropped when its lease ends and a new
// one is opened on demand; never more than pool_size are open. Opening
// backs off after a failure (100 ms doubling to 5 s), so a database that is
// down answers UNAVAILABLE at once instead of each call waiting for a
// connect timeout. Every new connection sets, and reads back to check,
// statement_timeout and synchronous_commit = on.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <pqxx/pqxx>
#include <string>
#include <thread>
#include <unordered_map>
#include <unordered_set>
#include <utility>
#include <vector>

#include "core/status.h"
#include "db/store.h"

namespace handclasp::db::internal {

// A named SQL text, prepared once per connection on first use.
struct PgQuery {
  const char* name;
  const char* sql;
};

// One statement parameter in PostgreSQL's text form; nullopt is NULL.
using PgParam = std::optional<std::string>;

PgParam ToPgParam(const std::string& text);
PgParam ToPgParam(const char* text);
PgParam ToPgParam(int64_t number);
PgParam ToPgParam(int number);
PgParam ToPgParam(bool flag);
// Shortest text that reads back as the same double (std::to_chars).
PgParam ToPgParam(double number);
PgParam ToPgParam(const std::optional<int64_t>& number);
// Empty text is stored as NULL (the optional JSON columns).
struct PgTextOrNull {
  const std::string& text;
};
PgParam ToPgParam(PgTextOrNull text);
inline PgParam ToPgParam(const PgParam& param) { return param; }

// Array literals for `unnest($n::float8[])` and `unnest($n::text[])`:
// one parameter carries a whole column of a batch.
std::string PgDoubleArray(const std::vector<double>& values);
// Empty strings become NULL elements.
std::string PgTextArrayOrNulls(const std::vector<const std::string*>& values);

// Field readers: doubles parsed exactly (std::from_chars), NULL text is "".
int64_t PgInt64(const pqxx::field& f);
double PgDouble(const pqxx::field& f);
std::string PgText(const pqxx::field& f);
std::optional<int64_t> PgOptionalInt64(const pqxx::field& f);

class PgConnection {
 public:
  explicit PgConnection(std::unique_ptr<pqxx::connection> connection)
      : connection_(std::move(connection)) {}
  pqxx::connection& raw() { return *connection_; }
  // Prepares `query` on this connection unless it already was.
  void Prepare(const PgQuery& query);
  bool broken() const { return broken_; }
  void MarkBroken() { broken_ = true; }
  int backend_pid() const { return connection_->backendpid(); }

 private:
  std::unique_ptr<pqxx::connection> connection_;
  std::unordered_set<std::string> prepared_;
  bool broken_ = false;
};

// Statement execution inside one transaction on a leased connection (or, on
// a pqxx::nontransaction, each statement its own autocommitted transaction).
class PgTx {
 public:
  PgTx(PgConnection& connection, pqxx::transaction_base& tx) : connection_(connection), tx_(tx) {}

  template <typename... Args>
  pqxx::result Exec(const PgQuery& query, const Args&... args) {
    return ExecParams(query, {ToPgParam(args)...});
  }
  pqxx::result ExecParams(const PgQuery& query, const std::vector<PgParam>& params);
  // An unprepared statement without parameters (DDL, SET, SHOW).
  pqxx::result ExecRaw(const std::string& sql) { return tx_.exec(sql); }
  pqxx::transaction_base& raw() { return tx_; }

 private:
  PgConnection& connection_;
  pqxx::transaction_base& tx_;
};

struct PgConnectSettings {
  std::string uri;
  std::string password;  // never logged
  int connect_timeout_ms = 5000;
  int statement_timeout_ms = 30000;
  // What pg_stat_activity shows for the connection.
  std::string application_name = "handclaspd";
};

// libpq settings PgConnInfo adds unless the URI sets them: TCP keepalives
// (first probe after 10 s idle, then every 5 s, dead after 3 unanswered)
// and the same 25 s bound on unacknowledged data.
inline constexpr std::pair<const char*, const char*> kPgKeepaliveDefaults[] = {
    {"keepalives", "1"},       {"keepalives_idle", "10"},     {"keepalives_interval", "5"},
    {"keepalives_count", "3"}, {"tcp_user_timeout", "25000"},
};

// The libpq URI PgConnect opens: settings.uri plus the connect timeout, the
// application name, the encoding and kPgKeepaliveDefaults (not the password).
std::string PgConnInfo(const PgConnectSettings& settings);

// Opens and checks one connection (kUnavailable when the server cannot be
// reached; the message never holds the password).
StatusOr<std::unique_ptr<pqxx::connection>> PgConnect(const PgConnectSettings& settings);

class PgPool {
 public:
  PgPool(PgConnectSettings settings, int pool_size, int acquire_timeout_ms);
  ~PgPool();
  PgPool(const PgPool&) = delete;
  PgPool& operator=(const PgPool&) = delete;

  // A connection for one transaction; returned to the pool (or dropped, if
  // it broke) when the lease ends.
  class Lease {
   public:
    Lease(PgPool* pool, std::unique_ptr<PgConnection> connection)
        : pool_(pool), connection_(std::move(connection)) {}
    Lease(Lease&& other) noexcept = default;
    Lease& operator=(Lease&&) = delete;
    Lease(const Lease&) = delete;
    Lease& operator=(const Lease&) = delete;
    ~Lease();
    PgConnection& operator*() { return *connection_; }
    PgConnection* operator->() { return connection_.get(); }

   private:
    PgPool* pool_;
    std::unique_ptr<PgConnection> connection_;
  };

  // Waits up to acquire_timeout_ms for a connection; kUnavailable when none
  // frees up or a new one cannot be opened.
  StatusOr<Lease> Acquire();
  // Keeps an already open connection (the one OpenPostgres migrated with).
  void Adopt(std::unique_ptr<pqxx::connection> connection);

  // How long past statement_timeout a lease may go on before the watchdog
  // cuts its socket (below).
  static constexpr std::chrono::milliseconds kStallGrace{500};

 private:
  // A connection whose server stops answering (a network that swallows
  // packets, a stalled proxy: the kernel still ACKs, so TCP keepalives see
  // nothing) would block its thread in libpq forever; statement_timeout
  // cannot help, since the server's answer never arrives either. So every
  // lease is registered with a deadline of statement_timeout + kStallGrace,
  // and a watchdog thread shuts down the socket of a lease past it: the
  // blocked call then fails as a lost connection (UNAVAILABLE, or an
  // unknown outcome during COMMIT) and the connection is replaced.
  StatusOr<Lease> Leased(std::unique_ptr<PgConnection> connection);
  void Watchdog();

  void Return(std::unique_ptr<PgConnection> connection);
  // True when an idle connection is still usable: a server that ended the
  // backend has sent its goodbye and closed the socket, which shows without
  // a round trip.
  static bool StillAlive(PgConnection& connection);

  const PgConnectSettings settings_;
  const int pool_size_;
  const int acquire_timeout_ms_;

  std::mutex mu_;
  std::condition_variable cv_;
  std::vector<std::unique_ptr<PgConnection>> idle_;  // guarded by mu_
  int open_ = 0;                                     // leased + idle + opening; guarded by mu_
  // Reconnect backoff, guarded by mu_.
  std::chrono::steady_clock::time_point next_connect_at_{};
  std::chrono::milliseconds connect_backoff_{0};
  Status last_connect_error_;
  // The watchdog's view of the leases: socket and deadline, guarded by mu_.
  struct LeaseDeadline {
    int socket = -1;
    std::chrono::steady_clock::time_point deadline;
    bool cut = false;
  };
  std::unordered_map<const PgConnection*, LeaseDeadline> leases_;
  bool stopping_ = false;  // guarded by mu_
  std::condition_variable watchdog_cv_;
  std::thread watchdog_;
};

// --- errors ---------------------------------------------------------------------

// SQLSTATE as PostgreSQL packs it into an int (MAKE_SQLSTATE: six bits per
// character), for Status::engine_code(); 0 for no SQLSTATE.
int PgSqlStateCode(const std::string& sqlstate);

// True for serialization_failure (40001) and deadlock_detected (40P01): the
// store runs the whole transaction again.
bool IsPgConflict(const std::exception& e);

// Maps a libpqxx exception raised by a statement (committing = false) or by
// COMMIT (true) to a Status naming `context`. A connection lost during COMMIT
// is an unknown outcome: UNAVAILABLE saying so, and that a retry with the
// same request_id is safe.
Status PgError(const std::exception& e, const std::string& context, bool committing);

}  // namespace handclasp::db::internal
