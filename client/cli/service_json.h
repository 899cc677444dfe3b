// JSON and table renderings of the service's resources for `handclasp` (the
// service commands: cell_commands.cc, session_commands.cc, ...).
//
// Calibrations print every key of the offline `solve --format json`
// (solution_json.h; the proto Calibration is turned back into a
// handclasp::Solution and rendered by SolutionToJson) plus:
//   name             "cells/{cell}/calibrations/{version}" ("" for validate-only)
//   cell             the cell id
//   version          1, 2, 3 ... (0 for validate-only)
//   state            "CANDIDATE" | "ACTIVE" | "SUPERSEDED" | "REJECTED" (null
//                    for validate-only)
//   session          "cells/{cell}/sessions/{session}"
//   create_time      RFC 3339 UTC, null for validate-only
//   author, label    strings
//   point_set        {points: [point names, solve order], sha256}
//   residual_points  point names parallel to residuals_mm
//   outlier_points   point names of `outliers`
//   rejection        null or {reject_time, actor, reason}
//
// Cells, sessions and points print their proto JSON (proto field names, all
// fields) plus short ids: `cell` (cell id), `session` (session id), `point`
// (point id). Timestamps are RFC 3339 UTC strings.
#pragma once

#include <google/protobuf/timestamp.pb.h>

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "client/cli/solution_json.h"
#include "core/estimator.h"
#include "handclasp/v1/handclasp.pb.h"

namespace handclasp::cli {

namespace v1 = ::handclasp::v1;

// The last path segment of a resource name ("cells/c1/sessions/7" -> "7").
std::string LastSegment(const std::string& name);

// RFC 3339 UTC, or null when unset (0).
nlohmann::json TimeJson(const google::protobuf::Timestamp& ts);
// Local time, ISO 8601 with offset ("2024-05-01T14:03:22+02:00"); "-" when unset.
std::string LocalTime(const google::protobuf::Timestamp& ts);

// The offline Solution and request info a stored calibration corresponds to.
handclasp::Solution SolutionFromCalibration(const v1::Calibration& calibration);
SolveRequestInfo RequestInfoFromCalibration(const v1::Calibration& calibration);

nlohmann::json CalibrationToJson(const v1::Calibration& calibration);
nlohmann::json CellToJson(const v1::Cell& cell);
nlohmann::json SessionToJson(const v1::Session& session);
nlohmann::json PointToJson(const v1::Point& point);
nlohmann::json EventToJson(const v1::ActivationEvent& event);
nlohmann::json CompareToJson(const v1::CompareCalibrationsResponse& response);

// "CANDIDATE" etc.
std::string StateName(v1::CalibrationState state);

// A table with aligned columns: left-aligned text, right-aligned where
// `right_align` says so (numbers).
std::string FormatTable(const std::vector<std::string>& headers,
                        const std::vector<std::vector<std::string>>& rows,
                        const std::vector<bool>& right_align = {});

// Human-readable calibration: identity lines then the offline solve's table.
std::string FormatCalibrationTable(const v1::Calibration& calibration);

// Pretty JSON, always valid (invalid UTF-8 replaced).
std::string Dump(const nlohmann::json& j);

}  // namespace handclasp::cli
