#include "server/migrate_command.h"

#include <CLI/CLI.hpp>
#include <cstdio>
#include <iostream>
#include <string>
#include <vector>

#include "db/backup.h"
#include "db/migrate_store.h"
#include "db/store.h"
#include "server/backup.h"
#include "server/store_open.h"

namespace handclasp::server {
namespace {

constexpr const char* kCommand = "handclaspd migrate-store";

// CheckStoreFlags names the flag handclaspd has (--db); here it is --to.
std::string ForToFlag(std::string message) {
  if (message.rfind("--db:", 0) == 0) message.replace(0, 4, "--to");
  return message;
}

void PrintReport(const db::MigrateReport& report, const std::string& from,
                 const std::string& to_shown) {
  std::printf("%s: %s %s %s in one transaction\n", kCommand, from.c_str(),
              report.committed ? "copied into" : "NOT copied into (rolled back)", to_shown.c_str());
  int64_t rows_total = 0;
  for (const db::MigratedTable& t : report.tables) {
    std::printf("  %-18s %10lld rows (source %lld)\n", t.table.c_str(),
                static_cast<long long>(t.target_rows), static_cast<long long>(t.source_rows));
    rows_total += t.target_rows;
  }
  std::printf("  %-18s %10lld rows\n", "total", static_cast<long long>(rows_total));
  for (const std::string& s : report.sequences) std::printf("  sequence %s\n", s.c_str());
  if (report.findings.empty()) {
    std::printf(
        "verified: row counts equal in all %zu tables, every row equal to the source's value for "
        "value, %lld calibrations' point_set_sha256 recomputed from the target's points\n",
        report.tables.size(), static_cast<long long>(report.calibrations_verified));
  } else {
    for (const db::VerifyFinding& f : report.findings) {
      const std::string resource = f.resource.empty() ? "" : " " + f.resource;
      std::printf("FINDING %s%s: %s\n", f.check.c_str(), resource.c_str(), f.detail.c_str());
    }
    std::printf(
        "verification FAILED: %zu finding(s); the copy was rolled back, the target is empty "
        "as before\n",
        report.findings.size());
  }
  std::printf("%.2f s\n", report.seconds);
}

}  // namespace

int RunMigrateStoreCommand(int argc, char** argv) {
  CLI::App app{
      "handclaspd migrate-store: copies a SQLite store into an empty PostgreSQL database, in one "
      "transaction, and verifies the copy before committing it"};
  std::string from, to, password_file;
  db::MigrateOptions options;
  app.add_option("--from", from, "the SQLite store file (stop handclaspd on it first)")->required();
  app.add_option("--to", to,
                 "the empty PostgreSQL database, postgresql://USER@HOST:PORT/DB (no password in "
                 "it: --db-password-file or PGPASSFILE)")
      ->required();
  app.add_option("--db-password-file", password_file,
                 "file whose first line is the PostgreSQL password (never on the command line)")
      ->check(CLI::ExistingFile);
  app.add_option("--lock-timeout-ms", options.lock_timeout_ms,
                 "how long to wait for the target's table locks, ms")
      ->capture_default_str()
      ->check(CLI::Range(0, 600000));
  try {
    app.parse(argc - 1, argv + 1);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  if (db::Store::IsPostgresUri(from)) {
    std::cerr << kCommand << ": --from " << DatabaseForLog(from)
              << " is a PostgreSQL URI; --from is the SQLite file to copy\n";
    return 2;
  }
  if (!db::Store::IsPostgresUri(to)) {
    std::cerr << kCommand << ": --to " << to
              << " is not a PostgreSQL URI (postgresql://USER@HOST:PORT/DB); to copy a SQLite "
                 "file use handclaspd backup\n";
    return 2;
  }
  StoreFlags flags;
  flags.db = to;
  flags.password_file = password_file;
  if (Status s = CheckStoreFlags(flags); !s.ok()) {
    std::cerr << kCommand << ": " << ForToFlag(s.message()) << "\n";
    return 2;
  }
  if (!password_file.empty()) {
    StatusOr<std::string> password = ReadPasswordFile(password_file);
    if (!password.ok()) {
      std::cerr << kCommand << ": " << password.status().message() << "\n";
      return 2;
    }
    options.password = std::move(*password);
  }
  const std::string to_shown = DatabaseForLog(to);
  options.progress = [](const std::string& table, int64_t rows) {
    std::fprintf(stderr, "%s: sent %lld rows of %s\n", kCommand, static_cast<long long>(rows),
                 table.c_str());
  };
  StatusOr<db::MigrateReport> report =
      db::MigrateSqliteToPostgres(from, to, StoredPointSetSha256, options);
  if (!report.ok()) {
    std::cerr << kCommand << ": " << report.status().message() << "\n";
    return report.status().code() == StatusCode::kNotFound ? 2 : 1;
  }
  if (report->source_schema_before != report->source_schema_after) {
    std::printf(
        "%s: %s was at schema %lld; brought it to schema %lld first, as handclaspd's "
        "start would\n",
        kCommand, from.c_str(), static_cast<long long>(report->source_schema_before),
        static_cast<long long>(report->source_schema_after));
  }
  PrintReport(*report, from, to_shown);
  return report->committed ? 0 : 1;
}

}  // namespace handclasp::server
