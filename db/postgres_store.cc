// PostgresStore: opening, Ping, the activation feed and the retry pause.
#include "db/postgres_store.h"

#include "db/postgres_migrations.h"
#include "db/store_contract.h"

namespace handclasp::db::internal {

PostgresStore::PostgresStore(PgConnectSettings settings, PostgresOptions options,
                             std::string description,
                             std::unique_ptr<pqxx::connection> first_connection)
    : settings_(settings),
      options_(std::move(options)),
      description_(std::move(description)),
      pool_(std::move(settings), options_.pool_size, options_.acquire_timeout_ms),
      jitter_(std::random_device()()) {
  if (!options_.clock_us) options_.clock_us = SystemClockUs;
  pool_.Adopt(std::move(first_connection));
}

PostgresStore::~PostgresStore() {
  std::lock_guard<std::mutex> lock(listener_mu_);
  listener_.reset();  // stops its thread before the pool goes
}

Status PostgresStore::Ping() {
  StatusOr<int> one = Read<int>("ping", [](PgTx& tx) -> StatusOr<int> {
    tx.ExecRaw("SELECT 1");
    return 1;
  });
  return one.ok() ? OkStatus() : one.status();
}

bool PostgresStore::SubscribeActivations(
    std::function<void(const std::string& cell_id)> on_activation) {
  std::lock_guard<std::mutex> lock(listener_mu_);
  listener_ = std::make_unique<PgActivationListener>(settings_, std::move(on_activation));
  return true;
}

WriteStats PostgresStore::GetWriteStats() const {
  WriteStats stats;
  group_counters_.Fill(&stats);
  return stats;
}

void PostgresStore::PauseBeforeRetry(int attempt) {
  // 1, 2, 4 ... ms up to 32 ms, times a random factor in [0.5, 1.5), so
  // transactions that collided do not collide again in lockstep.
  const int base_us = 1000 << std::min(attempt, 5);
  int pause_us = 0;
  {
    std::lock_guard<std::mutex> lock(jitter_mu_);
    pause_us = base_us / 2 + static_cast<int>(jitter_() % static_cast<unsigned>(base_us));
  }
  std::this_thread::sleep_for(std::chrono::microseconds(pause_us));
}

}  // namespace handclasp::db::internal

namespace handclasp::db {

bool Store::IsPostgresUri(const std::string& db) {
  return db.rfind("postgresql://", 0) == 0 || db.rfind("postgres://", 0) == 0;
}

StatusOr<std::unique_ptr<Store>> Store::OpenPostgres(const std::string& uri,
                                                     const PostgresOptions& options) {
  if (!IsPostgresUri(uri)) {
    return InvalidArgumentError("a PostgreSQL database is given as postgresql://... ");
  }
  if (options.pool_size < 1 || options.acquire_timeout_ms < 0 || options.connect_timeout_ms < 0 ||
      options.statement_timeout_ms < 0 || options.max_conflict_retries < 0 ||
      options.max_group_writes < 1) {
    return InvalidArgumentError(
        "PostgresOptions: pool_size and max_group_writes must be at least 1 and the timeouts and "
        "retries not negative");
  }
  internal::PgConnectSettings settings;
  settings.uri = uri;
  settings.password = options.password;
  settings.connect_timeout_ms = options.connect_timeout_ms;
  settings.statement_timeout_ms = options.statement_timeout_ms;
  StatusOr<std::unique_ptr<pqxx::connection>> c = internal::PgConnect(settings);
  if (!c.ok()) return c.status();
  pqxx::connection& conn = **c;
  // user@host:port/dbname: where, without the password.
  auto text = [](const char* s) { return s == nullptr ? std::string() : std::string(s); };
  const std::string where = text(conn.username()) + "@" + text(conn.hostname()) + ":" +
                            text(conn.port()) + "/" + text(conn.dbname());
  Status migrated = internal::PgMigrate(conn);
  if (!migrated.ok()) return migrated.Annotated(where);
  const int v = conn.server_version();  // e.g. 150018
  const std::string version = std::to_string(v / 10000) + "." + std::to_string(v % 10000);
  std::string description = "postgresql " + version + ", schema " +
                            std::to_string(internal::kLatestPgSchemaVersion) + ", " + where;
  return std::unique_ptr<Store>(new internal::PostgresStore(std::move(settings), options,
                                                            std::move(description), std::move(*c)));
}

}  // namespace handclasp::db
