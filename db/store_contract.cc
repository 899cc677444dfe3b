#include "db/store_contract.h"

#include <algorithm>
#include <chrono>
#include <unordered_set>

#include "core/resource_names.h"

namespace handclasp::db::internal {

int64_t SystemClockUs() {
  return std::chrono::duration_cast<std::chrono::microseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// --- names and validation --------------------------------------------------

Status NotFound(const std::string& name) { return NotFoundError(name + " does not exist"); }

Status CheckCellId(const std::string& id) {
  if (IsValidCellId(id)) return OkStatus();
  return InvalidArgumentError("invalid cell id '" + id +
                              "': use 1-63 characters a-z, 0-9 and '-', starting "
                              "with a letter and not ending with '-'");
}

bool IsLowerHex64(const std::string& s) {
  return s.size() == 64 && std::all_of(s.begin(), s.end(), [](char c) {
           return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f');
         });
}

StatusOr<int> EffectivePageSize(int page_size) {
  if (page_size < 0) {
    return InvalidArgumentError("page_size must not be negative");
  }
  if (page_size == 0) return kDefaultPageSize;
  return std::min(page_size, kMaxPageSize);
}

// --- page tokens: hex("<list kind>|<filter fingerprint>|<cursor>") ----------

std::string HexEncode(const std::string& raw) {
  static const char kDigits[] = "0123456789abcdef";
  std::string out;
  out.reserve(raw.size() * 2);
  for (unsigned char c : raw) {
    out.push_back(kDigits[c >> 4]);
    out.push_back(kDigits[c & 15]);
  }
  return out;
}

bool HexDecode(const std::string& hex, std::string* raw) {
  if (hex.size() % 2 != 0) return false;
  auto value = [](char c) -> int {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    return -1;
  };
  raw->clear();
  for (size_t i = 0; i < hex.size(); i += 2) {
    const int hi = value(hex[i]);
    const int lo = value(hex[i + 1]);
    if (hi < 0 || lo < 0) return false;
    raw->push_back(static_cast<char>(hi * 16 + lo));
  }
  return true;
}

std::string MakePageToken(const std::string& fingerprint, const std::string& cursor) {
  return HexEncode(fingerprint + "|" + cursor);
}

// The cursor of a token made for the same fingerprint; kInvalidArgument
// otherwise.
StatusOr<std::string> ParsePageToken(const std::string& token, const std::string& fingerprint) {
  std::string raw;
  const std::string prefix = fingerprint + "|";
  if (!HexDecode(token, &raw) || raw.compare(0, prefix.size(), prefix) != 0) {
    return InvalidArgumentError(
        "invalid page_token: it must come from the previous response of the "
        "same list call with the same filter");
  }
  return raw.substr(prefix.size());
}

StatusOr<int64_t> ParseIntCursor(const std::string& token, const std::string& fingerprint) {
  StatusOr<std::string> cursor = ParsePageToken(token, fingerprint);
  if (!cursor.ok()) return cursor.status();
  try {
    size_t used = 0;
    const long long value = std::stoll(*cursor, &used);
    if (used == cursor->size()) return static_cast<int64_t>(value);
  } catch (const std::exception&) {
  }
  return InvalidArgumentError("invalid page_token");
}

std::string PointIdsJson(const std::vector<int64_t>& ids) {
  std::string out = "[";
  for (size_t i = 0; i < ids.size(); ++i) {
    if (i > 0) out += ",";
    out += std::to_string(ids[i]);
  }
  out += "]";
  return out;
}

// Parses the "[1,2,3]" this file writes.
StatusOr<std::vector<int64_t>> ParsePointIds(const std::string& json) {
  std::vector<int64_t> ids;
  size_t i = 0;
  auto skip = [&] {
    while (i < json.size() && json[i] == ' ') ++i;
  };
  skip();
  if (i >= json.size() || json[i] != '[') {
    return DataLossError("stored point_ids is not a list");
  }
  ++i;
  skip();
  if (i < json.size() && json[i] == ']') return ids;
  while (i < json.size()) {
    skip();
    size_t used = 0;
    try {
      ids.push_back(std::stoll(json.substr(i, 24), &used));
    } catch (const std::exception&) {
      return DataLossError("stored point_ids is damaged");
    }
    i += used;
    skip();
    if (i < json.size() && json[i] == ',') {
      ++i;
      continue;
    }
    if (i < json.size() && json[i] == ']') return ids;
    break;
  }
  return DataLossError("stored point_ids is damaged");
}

Status ValidateCalibration(const Calibration& r) {
  Status cell = CheckCellId(r.cell_id);
  if (!cell.ok()) return cell;
  Status finite = CheckFinite(r.b1_R_b2, "b1_R_b2");
  if (finite.ok()) finite = CheckFinite(r.b1_t_b2_mm, "b1_t_b2_mm");
  if (finite.ok()) finite = CheckFinite(r.quaternion_wxyz, "quaternion_wxyz");
  if (finite.ok()) finite = CheckFinite(r.euler_zyz_deg, "euler_zyz_deg");
  if (!finite.ok()) return finite;
  if (r.model.empty()) return InvalidArgumentError("model is empty");
  if (r.estimator.empty()) return InvalidArgumentError("estimator is empty");
  if (!IsLowerHex64(r.point_set_sha256)) {
    return InvalidArgumentError("point_set_sha256 must be 64 lowercase hexadecimal digits");
  }
  if (!r.session_id.has_value() && !r.point_ids.empty()) {
    return InvalidArgumentError("point_ids need a session_id");
  }
  std::unordered_set<int64_t> seen;
  for (int64_t id : r.point_ids) {
    if (!seen.insert(id).second) {
      return InvalidArgumentError("point " + std::to_string(id) + " appears twice in point_ids");
    }
  }
  return OkStatus();
}

}  // namespace handclasp::db::internal
