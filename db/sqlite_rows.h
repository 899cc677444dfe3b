// SQLite rows to records, and the queries several store methods share. Each
// runs inside the caller's transaction on the caller's connection.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "core/status.h"
#include "db/sqlite_connection.h"
#include "db/store.h"

namespace handclasp::db::internal {

Cell ReadCell(internal::Statement& st);

Session ReadSession(internal::Statement& st);

Point ReadPoint(internal::Statement& st);

StatusOr<Calibration> ReadCalibration(internal::Statement& st);

ActivationEvent ReadActivation(internal::Statement& st);

StatusOr<bool> CellExists(Connection& c, const std::string& cell);

Status RequireCell(Connection& c, const std::string& cell);

StatusOr<Cell> SelectCell(Connection& c, const std::string& cell);

// kNotFound names the cell when it is the cell that is missing.
StatusOr<Session> SelectSession(Connection& c, const std::string& cell, int64_t session);

StatusOr<Point> SelectPoint(Connection& c, const std::string& cell, int64_t session, int64_t point);

// The cell's latest activation event, or nullopt.
StatusOr<std::optional<ActivationEvent>> LatestActivation(Connection& c, const std::string& cell);

// The cell's activation event `seq`; kNotFound when there is none.
StatusOr<ActivationEvent> SelectActivation(Connection& c, const std::string& cell, int64_t seq);

StatusOr<std::optional<int64_t>> ActiveVersion(Connection& c, const std::string& cell);

StatusOr<Calibration> SelectCalibration(Connection& c, const std::string& cell, int64_t version);

// Validates a JSON text with SQLite's own parser (what the CHECK
// constraints use), so a bad value gets a message naming the field.
Status CheckJson(Connection& c, const std::string& text, const std::string& field);

}  // namespace handclasp::db::internal
