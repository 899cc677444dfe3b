#include "server/backup.h"

#include <CLI/CLI.hpp>
#include <Eigen/Core>
#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/point_pair.h"
#include "db/backup.h"
#include "server/sha256.h"
#include "server/solve.h"
#include "server/store_open.h"

namespace handclasp::server {

std::string StoredPointSetSha256(const std::vector<db::PointSetEntry>& entries) {
  std::vector<std::string> names;
  PointPairs pairs;
  for (const db::PointSetEntry& e : entries) {
    names.push_back(e.name);
    PointPair pair;
    pair.b1_p_mm = Eigen::Vector3d(e.p1_mm[0], e.p1_mm[1], e.p1_mm[2]);
    pair.b2_p_mm = Eigen::Vector3d(e.p2_mm[0], e.p2_mm[1], e.p2_mm[2]);
    pairs.push_back(pair);
  }
  return Sha256Hex(PointSetContent(names, pairs));
}

int RunBackupCommand(int argc, char** argv) {
  CLI::App app{
      "handclaspd backup: a consistent online copy of the store (also while a server writes "
      "to it)"};
  std::string db_path, to;
  db::BackupOptions options;
  app.add_option("--db", db_path, "the store's SQLite file")->required();
  app.add_option("--to", to, "the new copy (must not exist)")->required();
  app.add_option("--pages-per-step", options.pages_per_step,
                 "pages (4 KiB) copied per step of SQLite's backup API")
      ->capture_default_str()
      ->check(CLI::Range(1, 1 << 20));
  app.add_option("--step-sleep-ms", options.step_sleep_ms,
                 "pause between steps, ms (spreads the copy's reads out on a busy disk)")
      ->capture_default_str()
      ->check(CLI::Range(0, 10000));
  try {
    app.parse(argc - 1, argv + 1);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  if (db::Store::IsPostgresUri(db_path)) {
    std::cerr << "handclaspd backup: --db " << DatabaseForLog(db_path)
              << " is a PostgreSQL database; back it up with PostgreSQL's own tools (pg_dump, or "
                 "pg_basebackup with WAL archiving): this command copies a SQLite store\n";
    return 2;
  }
  auto result = db::BackupSqlite(db_path, to, options);
  if (!result.ok()) {
    std::cerr << "handclaspd backup: " << result.status().message() << "\n";
    const StatusCode code = result.status().code();
    return code == StatusCode::kAlreadyExists || code == StatusCode::kNotFound ||
                   code == StatusCode::kInvalidArgument
               ? 2
               : 1;
  }
  std::printf("backup of %s written to %s: %lld pages, %lld bytes, %d steps\n", db_path.c_str(),
              to.c_str(), static_cast<long long>(result->pages),
              static_cast<long long>(result->bytes), result->steps);
  return 0;
}

int RunVerifyStoreCommand(int argc, char** argv) {
  CLI::App app{
      "handclaspd verify-store: integrity, the append-only chains and every calibration's "
      "point-set hash"};
  std::string db_path, format = "text";
  app.add_option("--db", db_path, "the store's SQLite file (read only)")->required();
  app.add_option("--format", format, "text|json")
      ->capture_default_str()
      ->check(CLI::IsMember({"text", "json"}));
  try {
    app.parse(argc - 1, argv + 1);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  if (db::Store::IsPostgresUri(db_path)) {
    std::cerr << "handclaspd verify-store: --db " << DatabaseForLog(db_path)
              << " is a PostgreSQL database; its rules are enforced by the database itself "
                 "(triggers and constraints), and this command checks a SQLite file\n";
    return 2;
  }
  auto report = db::VerifySqlite(db_path, StoredPointSetSha256);
  if (!report.ok()) {
    std::cerr << "handclaspd verify-store: " << report.status().message() << "\n";
    return 1;
  }
  if (format == "json") {
    nlohmann::json findings = nlohmann::json::array();
    for (const auto& f : report->findings) {
      findings.push_back({{"check", f.check}, {"resource", f.resource}, {"detail", f.detail}});
    }
    nlohmann::json out = {{"db", db_path},
                          {"clean", report->findings.empty()},
                          {"cells", report->cells},
                          {"sessions", report->sessions},
                          {"points", report->points},
                          {"calibrations", report->calibrations},
                          {"activations", report->activations},
                          {"findings", findings}};
    std::cout << out.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) << "\n";
  } else {
    for (const auto& f : report->findings) {
      std::cout << "FINDING " << f.check << (f.resource.empty() ? "" : " " + f.resource) << ": "
                << f.detail << "\n";
    }
    std::cout << db_path << ": " << report->cells << " cells, " << report->sessions << " sessions, "
              << report->points << " points, " << report->calibrations << " calibrations, "
              << report->activations << " activation events: "
              << (report->findings.empty()
                      ? std::string("clean")
                      : std::to_string(report->findings.size()) + " finding(s)")
              << "\n";
  }
  return report->findings.empty() ? 0 : 3;
}

}  // namespace handclasp::server
