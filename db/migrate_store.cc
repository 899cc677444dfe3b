// handclasp::db::MigrateSqliteToPostgres (db/migrate_store.h): a SQLite
// store copied into an empty PostgreSQL database in one transaction, and
// verified inside that transaction before it commits.
#include "db/migrate_store.h"

#include <sqlite3.h>

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <pqxx/pqxx>
#include <string>
#include <string_view>
#include <system_error>
#include <utility>
#include <vector>

#include "core/resource_names.h"
#include "db/migrations.h"
#include "db/postgres_migrations.h"
#include "db/postgres_pool.h"
#include "db/sqlite_connection.h"
#include "db/store.h"
#include "db/store_contract.h"

namespace handclasp::db {
namespace {

using internal::Connection;

// The tables in an order the target's keys and triggers accept: parents
// before children; calibrations by version and activations by seq within a
// cell (the triggers require max + 1 and non-decreasing times); activations
// before rejections (a version activated once and rejected later could not
// be activated any more if its rejection came first, and the latest
// activation is never of a rejected version, so no rejection is refused).
// `sqlite_order` and `pg_order` sort the same way: text compared byte for
// byte (SQLite's BINARY, PostgreSQL's "C"), so the verification can walk
// both sides in step.
struct TableSpec {
  const char* name;
  const char* sqlite_order;
  const char* pg_order;
};
constexpr TableSpec kTables[] = {
    {"cells", "id", "id COLLATE \"C\""},
    {"sessions", "cell_id, id", "cell_id COLLATE \"C\", id"},
    {"points", "cell_id, session_id, id", "cell_id COLLATE \"C\", session_id, id"},
    {"point_requests", "cell_id, session_id, request_id",
     "cell_id COLLATE \"C\", session_id, request_id COLLATE \"C\""},
    {"point_exclusions", "cell_id, session_id, point_id",
     "cell_id COLLATE \"C\", session_id, point_id"},
    {"calibrations", "cell_id, version", "cell_id COLLATE \"C\", version"},
    {"activations", "cell_id, seq", "cell_id COLLATE \"C\", seq"},
    {"rejections", "cell_id, version", "cell_id COLLATE \"C\", version"},
    {"audit_events", "seq", "seq"},
    {"request_log", "cell_id, request_id", "cell_id COLLATE \"C\", request_id COLLATE \"C\""},
};

// Rows per multi-row INSERT: large enough that round trips do not matter
// (the per-row triggers dominate), small enough to keep a statement's text
// and parameters at a few MiB.
constexpr size_t kMaxRowsPerInsert = 1000;
// PostgreSQL's protocol limit on the parameters of one statement.
constexpr size_t kMaxParamsPerStatement = 65535;
// Rows compared per FETCH of the verification's cursors.
constexpr int kVerifyFetchRows = 5000;
// Findings reported per table before the rest are only counted.
constexpr int kMaxFindingsPerTable = 10;
// Calibrations read per query while their point sets are verified.
constexpr int kVerifyCalibrationsPerQuery = 200;

enum class ColumnKind { kInteger, kReal, kText };

struct Column {
  std::string name;
  ColumnKind kind = ColumnKind::kText;
};

struct SqliteStmtDeleter {
  void operator()(sqlite3_stmt* stmt) const { (void)sqlite3_finalize(stmt); }
};
using SqliteStmt = std::unique_ptr<sqlite3_stmt, SqliteStmtDeleter>;

StatusOr<SqliteStmt> PrepareSqlite(sqlite3* db, const std::string& sql) {
  sqlite3_stmt* raw = nullptr;
  const int rc = sqlite3_prepare_v2(db, sql.c_str(), -1, &raw, nullptr);
  SqliteStmt stmt(raw);
  if (rc != SQLITE_OK) return internal::SqliteError(db, rc, sql);
  return stmt;
}

// true: a row; false: done.
StatusOr<bool> StepSqlite(sqlite3* db, sqlite3_stmt* stmt, std::string_view context) {
  const int rc = sqlite3_step(stmt);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  return internal::SqliteError(db, rc, context);
}

std::string_view SqliteText(sqlite3_stmt* stmt, int column) {
  const unsigned char* text = sqlite3_column_text(stmt, column);
  if (text == nullptr) return {};
  return {reinterpret_cast<const char*>(text),
          static_cast<size_t>(sqlite3_column_bytes(stmt, column))};
}

// The columns of a source table, in the file's order, with their STRICT
// types (so each value's type is known: INTEGER, REAL or TEXT, or NULL).
StatusOr<std::vector<Column>> SourceColumns(sqlite3* db, const std::string& table) {
  StatusOr<SqliteStmt> st = PrepareSqlite(db, "PRAGMA table_info(" + table + ")");
  if (!st.ok()) return st.status();
  std::vector<Column> columns;
  while (true) {
    StatusOr<bool> has = StepSqlite(db, st->get(), "columns of " + table);
    if (!has.ok()) return has.status();
    if (!*has) break;
    Column column;
    column.name = std::string(SqliteText(st->get(), 1));
    const std::string_view type = SqliteText(st->get(), 2);
    if (type == "INTEGER") {
      column.kind = ColumnKind::kInteger;
    } else if (type == "REAL") {
      column.kind = ColumnKind::kReal;
    } else if (type == "TEXT") {
      column.kind = ColumnKind::kText;
    } else {
      return FailedPreconditionError("source table " + table + " column " + column.name +
                                     " has the unexpected type '" + std::string(type) + "'");
    }
    columns.push_back(std::move(column));
  }
  if (columns.empty()) {
    return FailedPreconditionError("the source has no table " + table +
                                   ": not a handclasp store of a known schema");
  }
  return columns;
}

std::string ColumnList(const std::vector<Column>& columns) {
  std::string out;
  for (const Column& c : columns) {
    if (!out.empty()) out += ", ";
    out += c.name;
  }
  return out;
}

// Shortest text that reads back as the very same double (std::to_chars
// round-trips exactly; PostgreSQL's float8in is correctly rounded).
void AppendDouble(std::string* out, double value) {
  char buf[32];
  const std::to_chars_result r = std::to_chars(buf, buf + sizeof(buf), value);
  out->append(buf, r.ptr);
}

// One source row as statement parameters in PostgreSQL's text form
// (nullopt: NULL), appended to `params`.
void AppendRowParams(sqlite3_stmt* stmt, const std::vector<Column>& columns,
                     std::vector<std::optional<std::string>>* params) {
  for (size_t i = 0; i < columns.size(); ++i) {
    const int column = static_cast<int>(i);
    if (sqlite3_column_type(stmt, column) == SQLITE_NULL) {
      params->emplace_back(std::nullopt);
      continue;
    }
    switch (columns[i].kind) {
      case ColumnKind::kInteger:
        params->emplace_back(std::to_string(sqlite3_column_int64(stmt, column)));
        break;
      case ColumnKind::kReal: {
        std::string text;
        AppendDouble(&text, sqlite3_column_double(stmt, column));
        params->emplace_back(std::move(text));
        break;
      }
      case ColumnKind::kText:
        params->emplace_back(std::string(SqliteText(stmt, column)));
        break;
    }
  }
}

// INSERT INTO table (columns) VALUES ($1, ...), (...): `rows` rows. OVERRIDING
// SYSTEM VALUE: an identity column (audit_events.seq, GENERATED ALWAYS)
// takes the copied number instead of a new one (a no-op for the other tables).
std::string MultiRowInsert(const std::string& table, const std::vector<Column>& columns,
                           size_t rows) {
  std::string sql =
      "INSERT INTO " + table + " (" + ColumnList(columns) + ") OVERRIDING SYSTEM VALUE VALUES ";
  size_t param = 0;
  for (size_t r = 0; r < rows; ++r) {
    sql += r == 0 ? "(" : ", (";
    for (size_t c = 0; c < columns.size(); ++c) {
      sql += (c == 0 ? "$" : ", $") + std::to_string(++param);
    }
    sql += ")";
  }
  return sql;
}

// "cells/c1 (id=c1)"-style key of a row for findings: the ORDER BY columns.
std::string RowKey(sqlite3_stmt* stmt, const std::vector<Column>& columns, const TableSpec& t) {
  std::string key;
  std::string order = t.sqlite_order;
  size_t start = 0;
  while (start < order.size()) {
    size_t end = order.find(',', start);
    if (end == std::string::npos) end = order.size();
    std::string name = order.substr(start, end - start);
    name.erase(0, name.find_first_not_of(' '));
    for (size_t i = 0; i < columns.size(); ++i) {
      if (columns[i].name != name) continue;
      if (!key.empty()) key += ", ";
      key += name + "=" + std::string(SqliteText(stmt, static_cast<int>(i)));
    }
    start = end + 1;
  }
  return std::string(t.name) + " (" + key + ")";
}

// The bit pattern of a double: equal bits is what "copied exactly" means
// (it tells 0.0 from -0.0 and one NaN from another, which == does not).
uint64_t DoubleBits(double value) {
  uint64_t bits = 0;
  std::memcpy(&bits, &value, sizeof(bits));
  return bits;
}

// Whether the target's field holds exactly the source's value: the same
// NULL, integer, text bytes, or double bits.
bool SameValue(sqlite3_stmt* stmt, int column, ColumnKind kind, const pqxx::field& f) {
  const bool source_null = sqlite3_column_type(stmt, column) == SQLITE_NULL;
  if (source_null || f.is_null()) return source_null && f.is_null();
  const char* text = f.c_str();
  const char* end = text + f.size();
  switch (kind) {
    case ColumnKind::kInteger: {
      int64_t value = 0;
      const std::from_chars_result r = std::from_chars(text, end, value);
      return r.ec == std::errc() && r.ptr == end && value == sqlite3_column_int64(stmt, column);
    }
    case ColumnKind::kReal: {
      double value = 0;
      const std::from_chars_result r = std::from_chars(text, end, value);
      const double source = sqlite3_column_double(stmt, column);
      return r.ec == std::errc() && r.ptr == end && DoubleBits(value) == DoubleBits(source);
    }
    case ColumnKind::kText:
      return SqliteText(stmt, column) == std::string_view(text, f.size());
  }
  return false;
}

class Migration {
 public:
  Migration(std::string sqlite_path, std::string postgres_uri, const PointSetHasher& hasher,
            const MigrateOptions& options)
      : sqlite_path_(std::move(sqlite_path)),
        postgres_uri_(std::move(postgres_uri)),
        hasher_(hasher),
        options_(options) {}

  StatusOr<MigrateReport> Run() {
    const auto start = std::chrono::steady_clock::now();
    if (Status s = OpenSource(); !s.ok()) return s;
    if (Status s = PrepareTarget(); !s.ok()) return s;
    try {
      if (Status s = CopyAndVerify(); !s.ok()) return s;
    } catch (const std::exception& e) {
      return internal::PgError(e, step_, false);
    }
    report_.seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return std::move(report_);
  }

 private:
  // --- the source ------------------------------------------------------------

  StatusOr<int64_t> SourceSchema() {
    StatusOr<int64_t> app_id = source_->QueryInt("PRAGMA application_id");
    if (!app_id.ok()) {
      return FailedPreconditionError(
          "--from " + sqlite_path_ +
          " is not a handclasp SQLite file: " + app_id.status().message());
    }
    StatusOr<int64_t> schema = source_->QueryInt("PRAGMA user_version");
    if (!schema.ok()) return schema.status().Annotated("--from " + sqlite_path_);
    if (*app_id != internal::kApplicationId || *schema < 1) {
      return FailedPreconditionError(
          "--from " + sqlite_path_ + " is not a handclasp SQLite file (application_id " +
          std::to_string(*app_id) + ", schema version " + std::to_string(*schema) + ")");
    }
    if (*schema > internal::kLatestSchemaVersion) {
      return FailedPreconditionError("--from " + sqlite_path_ + " has schema " +
                                     std::to_string(*schema) + ", newer than this handclaspd (" +
                                     std::to_string(internal::kLatestSchemaVersion) +
                                     "): use a newer handclaspd");
    }
    return *schema;
  }

  Status OpenReader() {
    internal::ConnectionOptions options;
    options.reader = true;
    options.create_if_missing = false;
    StatusOr<std::unique_ptr<Connection>> c = Connection::Open(sqlite_path_, options);
    if (!c.ok()) {
      return FailedPreconditionError("--from " + sqlite_path_ +
                                     " is not a handclasp SQLite file: " + c.status().message());
    }
    source_ = std::move(*c);
    return OkStatus();
  }

  Status OpenSource() {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(sqlite_path_, ec)) {
      return NotFoundError("--from " + sqlite_path_ + ": no such file");
    }
    if (Status s = OpenReader(); !s.ok()) return s;
    StatusOr<int64_t> schema = SourceSchema();
    if (!schema.ok()) return schema.status();
    report_.source_schema_before = *schema;
    if (*schema < internal::kLatestSchemaVersion) {
      // Exactly what handclaspd's start does with an older file: the
      // numbered migrations, each in its own transaction.
      source_.reset();
      SqliteOptions options;
      options.create_if_missing = false;
      StatusOr<std::unique_ptr<Store>> store = Store::OpenSqlite(sqlite_path_, options);
      if (!store.ok()) {
        return store.status().Annotated("--from " + sqlite_path_ + ": migrating to schema " +
                                        std::to_string(internal::kLatestSchemaVersion));
      }
      store->reset();
      if (Status s = OpenReader(); !s.ok()) return s;
      schema = SourceSchema();
      if (!schema.ok()) return schema.status();
    }
    report_.source_schema_after = *schema;
    // One snapshot for the counts, the copy and the verification.
    StatusOr<internal::Transaction> tx =
        internal::Transaction::Begin(*source_, internal::Transaction::Mode::kRead);
    if (!tx.ok()) return tx.status().Annotated("--from " + sqlite_path_);
    source_tx_.emplace(std::move(*tx));
    for (const TableSpec& t : kTables) {
      StatusOr<std::vector<Column>> columns = SourceColumns(source_->raw(), t.name);
      if (!columns.ok()) return columns.status();
      columns_.push_back(std::move(*columns));
      // Not Connection::QueryInt: it caches statements by the address of
      // their text, which must be a literal.
      StatusOr<SqliteStmt> count =
          PrepareSqlite(source_->raw(), std::string("SELECT COUNT(*) FROM ") + t.name);
      if (!count.ok()) return count.status();
      StatusOr<bool> has = StepSqlite(source_->raw(), count->get(), "counting the source's rows");
      if (!has.ok()) return has.status().Annotated("--from " + sqlite_path_);
      MigratedTable table;
      table.table = t.name;
      table.source_rows = *has ? sqlite3_column_int64(count->get(), 0) : 0;
      report_.tables.push_back(std::move(table));
    }
    return OkStatus();
  }

  // --- the target ------------------------------------------------------------

  // "" when every handclasp table of the target is empty; otherwise which
  // ones hold rows.
  std::string TargetRows(pqxx::transaction_base& tx) {
    std::string sql = "SELECT (SELECT count(*) FROM cells)";
    for (const TableSpec& t : kTables) {
      sql += std::string(", EXISTS (SELECT 1 FROM ") + t.name + ")";
    }
    const pqxx::row row = tx.exec1(sql);
    std::string found;
    for (size_t i = 0; i < std::size(kTables); ++i) {
      if (!row[static_cast<int>(i) + 1].as<bool>()) continue;
      found += found.empty() ? "" : ", ";
      found += kTables[i].name;
    }
    if (found.empty()) return "";
    return row[0].as<std::string>() + " cell(s); rows in " + found;
  }

  Status NotEmpty(const std::string& rows) const {
    return FailedPreconditionError(
        "--to " + target_for_log_ + " is not empty (" + rows +
        "): migrate-store copies into an empty database only; nothing was changed. Give a new "
        "database (createdb), or drop this one if its contents are not needed");
  }

  Status PrepareTarget() {
    target_for_log_ = postgres_uri_.substr(0, postgres_uri_.find('?'));
    internal::PgConnectSettings settings;
    settings.uri = postgres_uri_;
    settings.password = options_.password;
    settings.connect_timeout_ms = options_.connect_timeout_ms;
    settings.statement_timeout_ms = 0;  // a large copy takes minutes
    StatusOr<std::unique_ptr<pqxx::connection>> c = internal::PgConnect(settings);
    if (!c.ok()) return c.status().Annotated("--to " + target_for_log_);
    target_ = std::move(*c);
    try {
      step_ = "reading the target's schema version";
      StatusOr<int64_t> version = internal::PgSchemaVersion(*target_);
      if (!version.ok()) return version.status().Annotated("--to " + target_for_log_);
      if (*version > internal::kLatestPgSchemaVersion) {
        return FailedPreconditionError("--to " + target_for_log_ + " has PostgreSQL schema " +
                                       std::to_string(*version) + ", newer than this handclaspd (" +
                                       std::to_string(internal::kLatestPgSchemaVersion) +
                                       "): use a newer handclaspd");
      }
      if (*version > 0) {
        // Checked before the schema is touched, so a full database is left
        // exactly as it was.
        step_ = "checking that the target is empty";
        pqxx::read_transaction tx(*target_);
        const std::string rows = TargetRows(tx);
        if (!rows.empty()) return NotEmpty(rows);
      }
      step_ = "creating the target's schema";
      if (Status s = internal::PgMigrate(*target_); !s.ok()) {
        return s.Annotated("--to " + target_for_log_);
      }
    } catch (const std::exception& e) {
      return internal::PgError(e, step_ + " of " + target_for_log_, false);
    }
    return OkStatus();
  }

  // Fails unless every source column exists in the target table.
  Status CheckTargetColumns(pqxx::transaction_base& tx) {
    for (size_t i = 0; i < std::size(kTables); ++i) {
      const pqxx::result rows = tx.exec_params(
          "SELECT column_name FROM information_schema.columns "
          "WHERE table_schema = current_schema() AND table_name = $1",
          kTables[i].name);
      std::vector<std::string> target;
      for (const pqxx::row& row : rows) target.push_back(row[0].as<std::string>());
      for (const Column& column : columns_[i]) {
        if (std::find(target.begin(), target.end(), column.name) == target.end()) {
          return FailedPreconditionError("--to " + target_for_log_ + ": table " + kTables[i].name +
                                         " has no column " + column.name +
                                         ", which the source has; nothing was copied");
        }
      }
    }
    return OkStatus();
  }

  // Sends one batch of rows as one multi-row INSERT.
  static void InsertBatch(pqxx::transaction_base& tx, const std::string& table,
                          const std::vector<Column>& columns,
                          const std::vector<std::optional<std::string>>& params) {
    if (params.empty()) return;
    std::vector<const char*> values;
    values.reserve(params.size());
    for (const std::optional<std::string>& p : params) {
      values.push_back(p.has_value() ? p->c_str() : nullptr);
    }
    tx.exec_params(MultiRowInsert(table, columns, params.size() / columns.size()),
                   pqxx::prepare::make_dynamic_params(values));
  }

  Status CopyTable(pqxx::transaction_base& tx, size_t index) {
    const TableSpec& t = kTables[index];
    const std::vector<Column>& columns = columns_[index];
    step_ = std::string("copying ") + t.name;
    StatusOr<SqliteStmt> st =
        PrepareSqlite(source_->raw(), "SELECT " + ColumnList(columns) + " FROM " + t.name +
                                          " ORDER BY " + t.sqlite_order);
    if (!st.ok()) return st.status();
    // As many rows per statement as fit in kMaxRowsPerInsert and in
    // PostgreSQL's limit of 65535 parameters per statement.
    const size_t rows_per_insert =
        std::min<size_t>(kMaxRowsPerInsert, kMaxParamsPerStatement / columns.size());
    std::vector<std::optional<std::string>> params;
    params.reserve(rows_per_insert * columns.size());
    int64_t rows = 0;
    while (true) {
      StatusOr<bool> has = StepSqlite(source_->raw(), st->get(), step_);
      if (!has.ok()) return has.status();
      if (!*has) break;
      AppendRowParams(st->get(), columns, &params);
      ++rows;
      if (params.size() >= rows_per_insert * columns.size()) {
        InsertBatch(tx, t.name, columns, params);
        params.clear();
      }
    }
    InsertBatch(tx, t.name, columns, params);
    if (options_.progress) options_.progress(t.name, rows);
    return OkStatus();
  }

  // Every serial / identity column of the handclasp tables continues after
  // the largest copied value, so new writes keep the numbering.
  void AdvanceSequences(pqxx::transaction_base& tx) {
    step_ = "advancing the sequences";
    std::string names;
    for (const TableSpec& t : kTables) {
      names += names.empty() ? "" : ",";
      names += std::string("'") + t.name + "'";
    }
    const pqxx::result rows = tx.exec(
        "SELECT table_name, column_name, "
        "pg_get_serial_sequence(quote_ident(table_name), column_name) FROM "
        "information_schema.columns WHERE table_schema = current_schema() AND table_name IN (" +
        names + ") AND pg_get_serial_sequence(quote_ident(table_name), column_name) IS NOT NULL");
    for (const pqxx::row& row : rows) {
      const std::string table = row[0].as<std::string>();
      const std::string column = row[1].as<std::string>();
      const std::string sequence = row[2].as<std::string>();
      // setval is strict: an empty table (NULL max) leaves the sequence as is.
      const pqxx::row next =
          tx.exec1("SELECT setval(" + tx.quote(sequence) + ", (SELECT max(" +
                   tx.quote_name(column) + ") FROM " + tx.quote_name(table) + "))");
      report_.sequences.push_back(
          table + "." + column + " -> " +
          (next[0].is_null() ? std::string("unchanged (no rows)") : next[0].as<std::string>()));
    }
  }

  void Find(std::string check, std::string resource, std::string detail) {
    report_.findings.push_back({std::move(check), std::move(resource), std::move(detail)});
  }

  // Row counts, then every row of the target against the source's, value by
  // value (doubles bit for bit), walking both in the same key order.
  Status VerifyRows(pqxx::transaction_base& tx) {
    for (size_t i = 0; i < std::size(kTables); ++i) {
      const TableSpec& t = kTables[i];
      step_ = std::string("verifying ") + t.name;
      MigratedTable& counts = report_.tables[i];
      counts.target_rows = tx.exec1(std::string("SELECT count(*) FROM ") + t.name)[0].as<int64_t>();
      if (counts.target_rows != counts.source_rows) {
        Find("row_count", t.name,
             "the target holds " + std::to_string(counts.target_rows) + " rows, the source " +
                 std::to_string(counts.source_rows));
      }
      if (Status s = CompareTable(tx, i); !s.ok()) return s;
    }
    return OkStatus();
  }

  Status CompareTable(pqxx::transaction_base& tx, size_t index) {
    const TableSpec& t = kTables[index];
    const std::vector<Column>& columns = columns_[index];
    const std::string select = "SELECT " + ColumnList(columns) + " FROM " + t.name;
    StatusOr<SqliteStmt> st = PrepareSqlite(source_->raw(), select + " ORDER BY " + t.sqlite_order);
    if (!st.ok()) return st.status();
    const std::string cursor = std::string("hc_migrate_verify_") + t.name;
    tx.exec("DECLARE " + cursor + " NO SCROLL CURSOR FOR " + select + " ORDER BY " + t.pg_order);
    int findings = 0;
    int64_t differing = 0;
    bool source_done = false;
    while (true) {
      const pqxx::result batch =
          tx.exec("FETCH FORWARD " + std::to_string(kVerifyFetchRows) + " FROM " + cursor);
      for (const pqxx::row& row : batch) {
        StatusOr<bool> has = StepSqlite(source_->raw(), st->get(), step_);
        if (!has.ok()) return has.status();
        if (!*has) {
          source_done = true;
          break;  // more target rows than source rows: the count says so
        }
        std::string differ;
        for (size_t c = 0; c < columns.size(); ++c) {
          if (!SameValue(st->get(), static_cast<int>(c), columns[c].kind,
                         row[static_cast<int>(c)])) {
            differ += (differ.empty() ? "" : ", ") + columns[c].name;
          }
        }
        if (!differ.empty()) {
          ++differing;
          if (++findings <= kMaxFindingsPerTable) {
            Find("row_content", RowKey(st->get(), columns, t),
                 "the target's row differs from the source's in " + differ);
          }
        }
      }
      if (source_done || batch.size() < static_cast<size_t>(kVerifyFetchRows)) break;
    }
    tx.exec("CLOSE " + cursor);
    if (differing > kMaxFindingsPerTable) {
      Find("row_content", t.name,
           std::to_string(differing - kMaxFindingsPerTable) + " more rows differ");
    }
    return OkStatus();
  }

  // Every calibration's point_set_sha256 recomputed from the target's
  // points, against the hash the source recorded.
  Status VerifyPointSets(pqxx::transaction_base& tx) {
    step_ = "verifying the point-set hashes";
    StatusOr<SqliteStmt> source_sha = PrepareSqlite(
        source_->raw(),
        "SELECT point_set_sha256 FROM calibrations WHERE cell_id = ? AND version = ?");
    if (!source_sha.ok()) return source_sha.status();
    const pqxx::result groups =
        tx.exec("SELECT cell_id, session_id FROM calibrations GROUP BY cell_id, session_id");
    for (const pqxx::row& group : groups) {
      const std::string cell = group[0].as<std::string>();
      const std::optional<int64_t> session = internal::PgOptionalInt64(group[1]);
      std::map<int64_t, PointSetEntry> points;
      if (session) {
        const pqxx::result rows = tx.exec_params(
            "SELECT id, p1_x, p1_y, p1_z, p2_x, p2_y, p2_z FROM points "
            "WHERE cell_id = $1 AND session_id = $2",
            cell, *session);
        for (const pqxx::row& r : rows) {
          const int64_t id = internal::PgInt64(r[0]);
          points[id] = {
              PointName(cell, *session, id),
              {internal::PgDouble(r[1]), internal::PgDouble(r[2]), internal::PgDouble(r[3])},
              {internal::PgDouble(r[4]), internal::PgDouble(r[5]), internal::PgDouble(r[6])}};
        }
      }
      int64_t after_version = 0;
      while (true) {
        const pqxx::result rows = tx.exec_params(
            "SELECT version, point_ids, point_count, point_set_sha256 FROM calibrations "
            "WHERE cell_id = $1 AND session_id IS NOT DISTINCT FROM $2 AND version > $3 "
            "ORDER BY version LIMIT " +
                std::to_string(kVerifyCalibrationsPerQuery),
            cell, session, after_version);
        for (const pqxx::row& r : rows) {
          after_version = internal::PgInt64(r[0]);
          if (Status s = VerifyPointSet(cell, session, after_version, internal::PgText(r[1]),
                                        internal::PgInt64(r[2]), internal::PgText(r[3]), points,
                                        source_sha->get());
              !s.ok()) {
            return s;
          }
        }
        if (rows.size() < static_cast<size_t>(kVerifyCalibrationsPerQuery)) break;
      }
    }
    return OkStatus();
  }

  Status VerifyPointSet(const std::string& cell, std::optional<int64_t> session, int64_t version,
                        const std::string& point_ids_json, int64_t point_count,
                        const std::string& target_sha,
                        const std::map<int64_t, PointSetEntry>& points, sqlite3_stmt* source_sha) {
    const std::string name = CalibrationName(cell, version);
    sqlite3_reset(source_sha);
    sqlite3_bind_text(source_sha, 1, cell.data(), static_cast<int>(cell.size()), SQLITE_TRANSIENT);
    sqlite3_bind_int64(source_sha, 2, version);
    StatusOr<bool> has = StepSqlite(source_->raw(), source_sha, step_);
    if (!has.ok()) return has.status();
    if (!*has) {
      Find("point_set_sha256", name, "the target holds a calibration the source does not");
      return OkStatus();
    }
    const std::string recorded(SqliteText(source_sha, 0));
    StatusOr<std::vector<int64_t>> ids = internal::ParsePointIds(point_ids_json);
    if (!ids.ok()) {
      Find("point_set", name, "point_ids is not a list of ids: " + ids.status().message());
      return OkStatus();
    }
    if (static_cast<int64_t>(ids->size()) != point_count) {
      Find("point_set", name,
           "point_count is " + std::to_string(point_count) + " but point_ids lists " +
               std::to_string(ids->size()));
      return OkStatus();
    }
    if (!session) {
      // An imported result has no point set to hash.
      if (ids->empty() && target_sha == recorded) {
        ++report_.calibrations_verified;
      } else {
        Find("point_set", name, "an imported result lists points or differs in its hash");
      }
      return OkStatus();
    }
    std::vector<PointSetEntry> entries;
    entries.reserve(ids->size());
    for (const int64_t id : *ids) {
      const auto it = points.find(id);
      if (it == points.end()) {
        Find("point_set", name, PointName(cell, *session, id) + " is listed but not in the target");
        return OkStatus();
      }
      entries.push_back(it->second);
    }
    const std::string recomputed = hasher_(entries);
    if (recomputed != recorded || target_sha != recorded) {
      Find("point_set_sha256", name,
           "the target's points hash to " + recomputed + " and the target records " + target_sha +
               ", but the source recorded " + recorded);
      return OkStatus();
    }
    ++report_.calibrations_verified;
    return OkStatus();
  }

  Status CopyAndVerify() {
    pqxx::work tx(*target_, "migrate-store");
    step_ = "locking the target's tables";
    tx.exec("SET LOCAL lock_timeout = " + std::to_string(std::max(0, options_.lock_timeout_ms)));
    // Extra float digits: a float8 reads back as the exact double (the
    // default of PostgreSQL 12 and later, set in case the server's is not).
    tx.exec("SET LOCAL extra_float_digits = 3");
    std::string tables;
    for (const TableSpec& t : kTables) {
      tables += tables.empty() ? "" : ", ";
      tables += t.name;
    }
    // EXCLUSIVE: no other writer (a second migrate-store, a server started on
    // the target too early) until this transaction ends; readers may read.
    tx.exec("LOCK TABLE " + tables + " IN EXCLUSIVE MODE");
    // Again under the locks: something may have written since the first look.
    step_ = "checking that the target is empty";
    if (const std::string rows = TargetRows(tx); !rows.empty()) return NotEmpty(rows);
    if (Status s = CheckTargetColumns(tx); !s.ok()) return s;
    for (size_t i = 0; i < std::size(kTables); ++i) {
      if (Status s = CopyTable(tx, i); !s.ok()) return s;
    }
    AdvanceSequences(tx);
    if (Status s = VerifyRows(tx); !s.ok()) return s;
    if (Status s = VerifyPointSets(tx); !s.ok()) return s;
    if (!report_.findings.empty()) {
      step_ = "rolling back the copy";
      tx.abort();
      return OkStatus();
    }
    step_ = "committing the copy";
    try {
      tx.commit();
    } catch (const std::exception& e) {
      return internal::PgError(e, "committing the copy into " + target_for_log_, true);
    }
    report_.committed = true;
    return OkStatus();
  }

  const std::string sqlite_path_;
  const std::string postgres_uri_;
  const PointSetHasher& hasher_;
  const MigrateOptions& options_;
  std::string target_for_log_;
  std::string step_;
  std::unique_ptr<Connection> source_;
  std::optional<internal::Transaction> source_tx_;
  std::vector<std::vector<Column>> columns_;  // per kTables entry
  std::unique_ptr<pqxx::connection> target_;
  MigrateReport report_;
};

}  // namespace

StatusOr<MigrateReport> MigrateSqliteToPostgres(const std::string& sqlite_path,
                                                const std::string& postgres_uri,
                                                const PointSetHasher& hasher,
                                                const MigrateOptions& options) {
  Migration migration(sqlite_path, postgres_uri, hasher, options);
  return migration.Run();
}

}  // namespace handclasp::db
