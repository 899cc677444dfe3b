// Resource names of the v1 API (AIP-122), parsed and formatted in one place:
//   cells/{cell}
//   cells/{cell}/sessions/{session}
//   cells/{cell}/sessions/{session}/points/{point}
//   cells/{cell}/calibrations/{version}   or   cells/{cell}/calibrations/active
// {cell} matches [a-z]([a-z0-9-]{0,61}[a-z0-9])?; {session}, {point} and
// {version} are positive decimal integers without leading zeros.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

namespace handclasp {

bool IsValidCellId(std::string_view id);

// Each parser returns an empty string on success, otherwise a short message
// naming the expected form (for INVALID_ARGUMENT).
std::string ParseCellName(std::string_view name, std::string* cell);
std::string ParseSessionName(std::string_view name, std::string* cell, int64_t* session);
std::string ParsePointName(std::string_view name, std::string* cell, int64_t* session,
                           int64_t* point);

struct CalibrationRef {
  std::string cell;
  std::optional<int64_t> version;  // nullopt: ".../calibrations/active"
};
std::string ParseCalibrationName(std::string_view name, CalibrationRef* ref);

std::string CellName(std::string_view cell);
std::string SessionName(std::string_view cell, int64_t session);
std::string PointName(std::string_view cell, int64_t session, int64_t point);
std::string CalibrationName(std::string_view cell, int64_t version);

}  // namespace handclasp
