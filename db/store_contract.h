// What every engine of db::Store shares, written once: argument checks,
// page tokens, the stored form of point-id lists, the record checks made
// before a write, and the store's limits. No engine code here.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "core/status.h"
#include "db/store.h"

namespace handclasp::db::internal {

constexpr int64_t kMaxInt64 = std::numeric_limits<int64_t>::max();
constexpr int kDefaultActivationLimit = 1000;

int64_t SystemClockUs();

Status NotFound(const std::string& name);

Status CheckCellId(const std::string& id);

bool IsLowerHex64(const std::string& s);

StatusOr<int> EffectivePageSize(int page_size);

std::string HexEncode(const std::string& raw);

bool HexDecode(const std::string& hex, std::string* raw);

std::string MakePageToken(const std::string& fingerprint, const std::string& cursor);

// The cursor of a token made for the same fingerprint; kInvalidArgument
// otherwise.
StatusOr<std::string> ParsePageToken(const std::string& token, const std::string& fingerprint);

StatusOr<int64_t> ParseIntCursor(const std::string& token, const std::string& fingerprint);

std::string PointIdsJson(const std::vector<int64_t>& ids);

// Parses the "[1,2,3]" this file writes.
StatusOr<std::vector<int64_t>> ParsePointIds(const std::string& json);

Status ValidateCalibration(const Calibration& r);

template <size_t N>
Status CheckFinite(const std::array<double, N>& values, const std::string& what) {
  for (size_t i = 0; i < N; ++i) {
    if (!std::isfinite(values[i])) {
      return InvalidArgumentError(what + "[" + std::to_string(i) + "] is not a finite number");
    }
  }
  return OkStatus();
}

}  // namespace handclasp::db::internal
