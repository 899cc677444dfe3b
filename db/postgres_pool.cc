#include "db/postgres_pool.h"

#include <poll.h>
#include <sys/socket.h>

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cstdio>

#include "core/error_reason.h"

namespace handclasp::db::internal {
namespace {

constexpr std::chrono::milliseconds kFirstConnectBackoff{100};
constexpr std::chrono::milliseconds kMaxConnectBackoff{5000};

// libpq URI query values are percent-encoded.
std::string PercentEncode(const std::string& raw) {
  static const char kDigits[] = "0123456789ABCDEF";
  std::string out;
  for (const char ch : raw) {
    const auto c = static_cast<unsigned char>(ch);
    if (std::isalnum(c) != 0 || c == '-' || c == '.' || c == '_' || c == '~') {
      out.push_back(ch);
    } else {
      out.push_back('%');
      out.push_back(kDigits[c >> 4]);
      out.push_back(kDigits[c & 15]);
    }
  }
  return out;
}

// One line, and never the password (libpq does not echo it, but be sure).
std::string CleanMessage(std::string message, const std::string& password) {
  if (!password.empty()) {
    for (size_t at = message.find(password); at != std::string::npos;
         at = message.find(password, at)) {
      message.replace(at, password.size(), "***");
    }
  }
  std::replace(message.begin(), message.end(), '\n', ' ');
  while (!message.empty() && message.back() == ' ') message.pop_back();
  return message;
}

bool IsLostConnectionState(const std::string& state) {
  return state.compare(0, 2, "08") == 0 || state == "57P01" || state == "57P02" || state == "57P03";
}

}  // namespace

// --- parameters and fields -------------------------------------------------------

PgParam ToPgParam(const std::string& text) { return text; }
PgParam ToPgParam(const char* text) { return std::string(text); }
PgParam ToPgParam(int64_t number) { return std::to_string(number); }
PgParam ToPgParam(int number) { return std::to_string(number); }
PgParam ToPgParam(bool flag) { return std::string(flag ? "true" : "false"); }
PgParam ToPgParam(double number) {
  char buf[32];
  const std::to_chars_result r = std::to_chars(buf, buf + sizeof(buf), number);
  return std::string(buf, r.ptr);
}
PgParam ToPgParam(const std::optional<int64_t>& number) {
  if (!number.has_value()) return std::nullopt;
  return std::to_string(*number);
}
PgParam ToPgParam(PgTextOrNull text) {
  if (text.text.empty()) return std::nullopt;
  return text.text;
}

std::string PgDoubleArray(const std::vector<double>& values) {
  std::string out = "{";
  char buf[32];
  for (size_t i = 0; i < values.size(); ++i) {
    if (i > 0) out.push_back(',');
    const std::to_chars_result r = std::to_chars(buf, buf + sizeof(buf), values[i]);
    out.append(buf, r.ptr);
  }
  out.push_back('}');
  return out;
}

std::string PgTextArrayOrNulls(const std::vector<const std::string*>& values) {
  std::string out = "{";
  for (size_t i = 0; i < values.size(); ++i) {
    if (i > 0) out.push_back(',');
    if (values[i]->empty()) {
      out += "NULL";
      continue;
    }
    out.push_back('"');
    for (const char c : *values[i]) {
      if (c == '"' || c == '\\') out.push_back('\\');
      out.push_back(c);
    }
    out.push_back('"');
  }
  out.push_back('}');
  return out;
}

int64_t PgInt64(const pqxx::field& f) {
  int64_t value = 0;
  const char* text = f.c_str();
  std::from_chars(text, text + f.size(), value);
  return value;
}

double PgDouble(const pqxx::field& f) {
  double value = 0;
  const char* text = f.c_str();
  std::from_chars(text, text + f.size(), value);
  return value;
}

std::string PgText(const pqxx::field& f) {
  if (f.is_null()) return std::string();
  return std::string(f.c_str(), f.size());
}

std::optional<int64_t> PgOptionalInt64(const pqxx::field& f) {
  if (f.is_null()) return std::nullopt;
  return PgInt64(f);
}

// --- connections ---------------------------------------------------------------

void PgConnection::Prepare(const PgQuery& query) {
  if (prepared_.count(query.name) != 0) return;
  connection_->prepare(query.name, query.sql);
  prepared_.insert(query.name);
}

pqxx::result PgTx::ExecParams(const PgQuery& query, const std::vector<PgParam>& params) {
  connection_.Prepare(query);
  std::vector<const char*> values;
  values.reserve(params.size());
  for (const PgParam& p : params) values.push_back(p.has_value() ? p->c_str() : nullptr);
  return tx_.exec_prepared(query.name, pqxx::prepare::make_dynamic_params(values));
}

namespace {

// True when the URI's query (after '?') sets `key`.
bool UriSets(const std::string& uri, const std::string& key) {
  const size_t query = uri.find('?');
  if (query == std::string::npos) return false;
  for (size_t at = query + 1; at < uri.size();) {
    const size_t end = std::min(uri.find('&', at), uri.size());
    if (uri.compare(at, key.size() + 1, key + "=") == 0) return true;
    at = end + 1;
  }
  return false;
}

}  // namespace

std::string PgConnInfo(const PgConnectSettings& settings) {
  // libpq takes whole seconds; it treats less than 2 as 2.
  const int connect_timeout_s = std::max(2, (settings.connect_timeout_ms + 999) / 1000);
  std::string conninfo = settings.uri;
  conninfo += conninfo.find('?') == std::string::npos ? "?" : "&";
  conninfo += "connect_timeout=" + std::to_string(connect_timeout_s) +
              "&application_name=" + PercentEncode(settings.application_name) +
              "&client_encoding=UTF8";
  // A database host that vanishes without a reset (power, a partition)
  // leaves an idle connection open for hours: the listener would wait on it
  // for notifications that never come, a pooled connection would be handed
  // out dead. TCP keepalives end it after about 25 s of silence, and
  // tcp_user_timeout ends one whose sent data goes unacknowledged as long.
  // (libpq ignores both on a Unix socket.) A URI that sets any of them
  // keeps its own.
  for (const auto& [key, value] : kPgKeepaliveDefaults) {
    if (!UriSets(settings.uri, key)) conninfo += "&" + std::string(key) + "=" + value;
  }
  return conninfo;
}

StatusOr<std::unique_ptr<pqxx::connection>> PgConnect(const PgConnectSettings& settings) {
  std::string conninfo = PgConnInfo(settings);
  if (!settings.password.empty()) conninfo += "&password=" + PercentEncode(settings.password);
  std::unique_ptr<pqxx::connection> c;
  try {
    c = std::make_unique<pqxx::connection>(conninfo);
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wdeprecated-declarations"
    // libpqxx 6 would silently reconnect a broken connection on its next
    // use, without the settings below; the pool replaces it instead.
    c->inhibit_reactivation(true);
#pragma GCC diagnostic pop
    pqxx::nontransaction tx(*c);
    tx.exec("SET statement_timeout = " +
            std::to_string(std::max(0, settings.statement_timeout_ms)));
    tx.exec("SET synchronous_commit = on");
    const pqxx::result r = tx.exec(
        "SELECT (SELECT setting FROM pg_settings WHERE name = 'statement_timeout'), "
        "current_setting('synchronous_commit')");
    const std::string timeout = PgText(r[0][0]);
    const std::string sync = PgText(r[0][1]);
    if (timeout != std::to_string(std::max(0, settings.statement_timeout_ms)) || sync != "on") {
      return UnavailableError(
          "the PostgreSQL connection did not take its settings "
          "(statement_timeout " +
          timeout + " ms, synchronous_commit " + sync + ")");
    }
  } catch (const pqxx::broken_connection& e) {
    return UnavailableError("cannot connect to the PostgreSQL database: " +
                            CleanMessage(e.what(), settings.password))
        .set_reason(reason::kStoreUnavailable);
  } catch (const std::exception& e) {
    return PgError(e, "setting up a PostgreSQL connection", false);
  }
  return c;
}

// --- the pool -----------------------------------------------------------------

PgPool::PgPool(PgConnectSettings settings, int pool_size, int acquire_timeout_ms)
    : settings_(std::move(settings)),
      pool_size_(std::max(1, pool_size)),
      acquire_timeout_ms_(std::max(0, acquire_timeout_ms)) {
  if (settings_.statement_timeout_ms > 0) watchdog_ = std::thread([this] { Watchdog(); });
}

PgPool::~PgPool() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stopping_ = true;
    idle_.clear();
  }
  watchdog_cv_.notify_all();
  if (watchdog_.joinable()) watchdog_.join();
}

void PgPool::Watchdog() {
  std::unique_lock<std::mutex> lock(mu_);
  while (!stopping_) {
    watchdog_cv_.wait_for(lock, std::chrono::milliseconds(100));
    const auto now = std::chrono::steady_clock::now();
    for (auto& [connection, lease] : leases_) {
      (void)connection;
      if (lease.cut || now < lease.deadline || lease.socket < 0) continue;
      // Only the socket is shut down, not closed: the owner's libpq call
      // returns with an error and the fd stays valid until the connection
      // is dropped (after its entry left leases_, under this lock).
      ::shutdown(lease.socket, SHUT_RDWR);
      lease.cut = true;
    }
  }
}

StatusOr<PgPool::Lease> PgPool::Leased(std::unique_ptr<PgConnection> connection) {
  if (settings_.statement_timeout_ms > 0) {
    LeaseDeadline lease;
    lease.socket = connection->raw().sock();
    lease.deadline = std::chrono::steady_clock::now() +
                     std::chrono::milliseconds(settings_.statement_timeout_ms) + kStallGrace;
    std::lock_guard<std::mutex> lock(mu_);
    leases_[connection.get()] = lease;
  }
  return Lease(this, std::move(connection));
}

PgPool::Lease::~Lease() {
  if (connection_ != nullptr) pool_->Return(std::move(connection_));
}

void PgPool::Adopt(std::unique_ptr<pqxx::connection> connection) {
  std::lock_guard<std::mutex> lock(mu_);
  ++open_;
  idle_.push_back(std::make_unique<PgConnection>(std::move(connection)));
  cv_.notify_one();
}

void PgPool::Return(std::unique_ptr<PgConnection> connection) {
  bool cut = false;
  {
    // Before the connection may close: the watchdog never touches a
    // socket that is no longer this lease's.
    std::lock_guard<std::mutex> lock(mu_);
    auto it = leases_.find(connection.get());
    if (it != leases_.end()) {
      cut = it->second.cut;
      leases_.erase(it);
    }
  }
  const bool keep = !cut && !connection->broken() && connection->raw().is_open();
  if (!keep) connection.reset();  // closed outside the lock
  std::lock_guard<std::mutex> lock(mu_);
  if (keep) {
    idle_.push_back(std::move(connection));
  } else {
    --open_;
  }
  cv_.notify_one();
}

bool PgPool::StillAlive(PgConnection& connection) {
  pqxx::connection& c = connection.raw();
  if (!c.is_open()) return false;
  // An idle pool connection is sent nothing unasked (it LISTENs to
  // nothing); anything readable is the server's goodbye (an ended backend,
  // a restart) or EOF. Dropping it on a false alarm only costs a reconnect.
  pollfd fd{c.sock(), POLLIN, 0};
  return ::poll(&fd, 1, 0) == 0;
}

StatusOr<PgPool::Lease> PgPool::Acquire() {
  const auto deadline =
      std::chrono::steady_clock::now() + std::chrono::milliseconds(acquire_timeout_ms_);
  std::unique_lock<std::mutex> lock(mu_);
  while (true) {
    while (!idle_.empty()) {
      std::unique_ptr<PgConnection> c = std::move(idle_.back());
      idle_.pop_back();
      lock.unlock();
      if (StillAlive(*c)) return Leased(std::move(c));
      c.reset();
      lock.lock();
      --open_;
    }
    if (open_ < pool_size_) {
      const auto now = std::chrono::steady_clock::now();
      if (now < next_connect_at_) return last_connect_error_;
      ++open_;
      lock.unlock();
      StatusOr<std::unique_ptr<pqxx::connection>> opened = PgConnect(settings_);
      lock.lock();
      if (!opened.ok()) {
        --open_;
        connect_backoff_ = connect_backoff_.count() == 0
                               ? kFirstConnectBackoff
                               : std::min(connect_backoff_ * 2, kMaxConnectBackoff);
        next_connect_at_ = std::chrono::steady_clock::now() + connect_backoff_;
        last_connect_error_ = opened.status();
        cv_.notify_one();
        return opened.status();
      }
      connect_backoff_ = std::chrono::milliseconds(0);
      lock.unlock();  // Leased takes mu_ itself
      return Leased(std::make_unique<PgConnection>(std::move(*opened)));
    }
    if (cv_.wait_until(lock, deadline) == std::cv_status::timeout && idle_.empty() &&
        open_ >= pool_size_) {
      return UnavailableError("all " + std::to_string(pool_size_) +
                              " database connections stayed in use for " +
                              std::to_string(acquire_timeout_ms_) + " ms; retry")
          .set_reason(reason::kStoreUnavailable);
    }
  }
}

// --- errors ---------------------------------------------------------------------

int PgSqlStateCode(const std::string& sqlstate) {
  if (sqlstate.size() != 5) return 0;
  int code = 0;
  for (int i = 0; i < 5; ++i) code |= ((sqlstate[i] - '0') & 0x3F) << (6 * i);
  return code;
}

namespace {

// The SQLSTATE of a libpqxx exception, "" when it has none.
std::string PgSqlState(const std::exception& e) {
  if (const auto* sql = dynamic_cast<const pqxx::sql_error*>(&e)) return sql->sqlstate();
  // libpqxx 6 raises class 40 (transaction rollback) as its own exception
  // family, beside sql_error and without the SQLSTATE: it is in the type.
  if (dynamic_cast<const pqxx::serialization_failure*>(&e) != nullptr) return "40001";
  if (dynamic_cast<const pqxx::deadlock_detected*>(&e) != nullptr) return "40P01";
  if (dynamic_cast<const pqxx::statement_completion_unknown*>(&e) != nullptr) return "40003";
  if (dynamic_cast<const pqxx::transaction_rollback*>(&e) != nullptr) return "40000";
  return std::string();
}

}  // namespace

bool IsPgConflict(const std::exception& e) {
  const std::string state = PgSqlState(e);
  return state == "40001" || state == "40P01";
}

Status PgError(const std::exception& e, const std::string& context, bool committing) {
  const std::string state = PgSqlState(e);
  const std::string what = CleanMessage(e.what(), std::string());
  // statement_completion_unknown: the server itself cannot say whether the
  // statement's effects stayed.
  const bool in_doubt =
      dynamic_cast<const pqxx::in_doubt_error*>(&e) != nullptr || state == "40003";
  const bool lost = in_doubt || dynamic_cast<const pqxx::broken_connection*>(&e) != nullptr ||
                    IsLostConnectionState(state);
  const int engine_code = PgSqlStateCode(state);
  if (lost && (committing || in_doubt)) {
    return UnavailableError(
               "the database connection was lost while committing (" + context +
               "): the outcome of the commit is unknown, the change may or may not have been "
               "stored; a retry with the same request_id is safe (" +
               what + ")")
        .set_engine_code(engine_code)
        .set_reason(reason::kStoreUnavailable);
  }
  if (lost) {
    return UnavailableError("the database connection was lost; nothing was written (" + context +
                            ": " + what + "); retry the call")
        .set_engine_code(engine_code)
        .set_reason(reason::kStoreUnavailable);
  }
  const std::string message = context + ": " + what;
  auto make = [&](StatusCode code) { return Status(code, message).set_engine_code(engine_code); };
  if (state.empty()) return make(StatusCode::kInternal);
  if (state.compare(0, 2, "40") == 0) return make(StatusCode::kAborted);
  if (state == "57014") {
    return Status(StatusCode::kDeadlineExceeded,
                  context + ": the database cancelled the statement (statement_timeout): " + what)
        .set_engine_code(engine_code);
  }
  if (state == "23505") return make(StatusCode::kAlreadyExists);
  if (state == "23502" || state == "23514") return make(StatusCode::kInvalidArgument);
  const std::string cls = state.substr(0, 2);
  if (cls == "23") return make(StatusCode::kFailedPrecondition);  // FK, history triggers
  if (cls == "22") return make(StatusCode::kInvalidArgument);     // bad JSON, out of range
  if (state == "53100") {
    return Status(StatusCode::kResourceExhausted,
                  context + ": the database server's disk is full; free space on its volume (" +
                      what + ")")
        .set_engine_code(engine_code)
        .set_reason(reason::kDiskFull);
  }
  if (cls == "53" || cls == "55" || state == "25006" || state == "57000") {
    return make(StatusCode::kUnavailable).set_reason(reason::kStoreUnavailable);
  }
  if (cls == "28" || cls == "3D" || state == "42501") return make(StatusCode::kFailedPrecondition);
  if (cls == "XX" && (state == "XX001" || state == "XX002")) return make(StatusCode::kDataLoss);
  return make(StatusCode::kInternal);
}

}  // namespace handclasp::db::internal
