// Helpers shared by the reliability e2e tests (crash_e2e_test, disk_e2e_test):
// clients that reconnect quickly to a restarted server, whole listings, and
// SQLite's own consistency checks on the database file.
#pragma once

#include <grpcpp/grpcpp.h>
#include <sqlite3.h>

#include <chrono>
#include <memory>
#include <string>
#include <vector>

#include "client/lib/client.h"
#include "tests/e2e/server_process.h"

namespace handclasp::testing {

// A client with its own channel and connection that reconnects quickly to a
// restarted server. With gRPC's defaults, a client repeating a failed call
// every few ms keeps failing fast with UNAVAILABLE for seconds after the
// server is back: the reconnect backoff starts at 1 s and grows, and the
// re-resolution of the target that each lost connection asks for is
// rate-limited to once per 30 s (measured here with only the backoff
// shortened: 3.7 s mean, 9 s max until served again after a restart).
inline std::unique_ptr<client::Client> MakeQuickReconnectClient(const std::string& target,
                                                                const std::string& actor,
                                                                std::chrono::milliseconds timeout,
                                                                client::RetryPolicy retry = {}) {
  grpc::ChannelArguments args;
  // Not one connection shared by all clients through the global pool.
  args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 50);
  args.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, 50);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 250);
  args.SetInt(GRPC_ARG_DNS_MIN_TIME_BETWEEN_RESOLUTIONS_MS, 100);
  auto channel = grpc::CreateCustomChannel(target, grpc::InsecureChannelCredentials(), args);
  client::ConnectionOptions options;
  options.target = target;
  options.timeout = timeout;
  options.actor = actor;
  options.retry = retry;
  return std::make_unique<client::Client>(client::v1::HandclaspService::NewStub(channel), options);
}

// Every point of a session, in id order, or the status of the failed page.
inline handclasp::Status ListAllPoints(client::Client& client, const std::string& session,
                                       std::vector<client::v1::Point>* points) {
  points->clear();
  std::string token;
  do {
    client::v1::ListPointsRequest request;
    request.set_parent(session);
    request.set_page_size(1000);
    request.set_page_token(token);
    auto page = client.ListPoints(request);
    if (!page.ok()) return page.status();
    for (const auto& p : page->points()) points->push_back(p);
    token = page->next_page_token();
  } while (!token.empty());
  return handclasp::OkStatus();
}

// Every calibration of a cell (FULL view), newest first.
inline handclasp::Status ListAllCalibrations(client::Client& client, const std::string& cell,
                                             std::vector<client::v1::Calibration>* calibrations) {
  calibrations->clear();
  std::string token;
  do {
    client::v1::ListCalibrationsRequest request;
    request.set_parent(cell);
    request.set_page_size(200);
    request.set_page_token(token);
    request.set_view(client::v1::FULL);
    auto page = client.ListCalibrations(request);
    if (!page.ok()) return page.status();
    for (const auto& c : page->calibrations()) calibrations->push_back(c);
    token = page->next_page_token();
  } while (!token.empty());
  return handclasp::OkStatus();
}

// PRAGMA integrity_check and foreign_key_check on the file (with no server
// running on it): "" when both are clean, else what they reported.
// On PostgreSQL (TestEngineIsPostgres) there is no file: the database checks
// its own pages (WAL replay after a crash), so nothing is checked here and
// the callers' API-level checks are what counts.
inline std::string StoreFileProblems(const std::string& path) {
  if (TestEngineIsPostgres()) return {};
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
    std::string error = "cannot open " + path + ": " + sqlite3_errmsg(db);
    sqlite3_close(db);
    return error;
  }
  std::string problems;
  auto run = [&](const char* sql, bool ok_row_expected) {
    sqlite3_stmt* stmt = nullptr;
    if (sqlite3_prepare_v2(db, sql, -1, &stmt, nullptr) != SQLITE_OK) {
      problems += std::string(sql) + ": " + sqlite3_errmsg(db) + "\n";
      return;
    }
    int rows = 0;
    int rc = 0;
    while ((rc = sqlite3_step(stmt)) == SQLITE_ROW) {
      ++rows;
      std::string row;
      for (int i = 0; i < sqlite3_column_count(stmt); ++i) {
        const unsigned char* text = sqlite3_column_text(stmt, i);
        row += (i > 0 ? "|" : "") +
               std::string(text != nullptr ? reinterpret_cast<const char*>(text) : "NULL");
      }
      if (!(ok_row_expected && row == "ok")) problems += std::string(sql) + ": " + row + "\n";
    }
    if (rc != SQLITE_DONE) problems += std::string(sql) + ": " + sqlite3_errmsg(db) + "\n";
    if (ok_row_expected && rows == 0) problems += std::string(sql) + ": no result\n";
    sqlite3_finalize(stmt);
  };
  run("PRAGMA integrity_check", true);
  run("PRAGMA foreign_key_check", false);
  sqlite3_close(db);
  return problems;
}

}  // namespace handclasp::testing
