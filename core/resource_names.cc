#include "core/resource_names.h"

#include <charconv>
#include <vector>

namespace handclasp {
namespace {

std::vector<std::string_view> SplitSlash(std::string_view s) {
  std::vector<std::string_view> parts;
  size_t start = 0;
  while (true) {
    const size_t slash = s.find('/', start);
    if (slash == std::string_view::npos) {
      parts.push_back(s.substr(start));
      return parts;
    }
    parts.push_back(s.substr(start, slash - start));
    start = slash + 1;
  }
}

bool ParseId(std::string_view text, int64_t* id) {
  if (text.empty() || text.size() > 18 || text[0] == '0') return false;
  for (char c : text) {
    if (c < '0' || c > '9') return false;
  }
  int64_t value = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (ec != std::errc() || end != text.data() + text.size() || value <= 0) {
    return false;
  }
  *id = value;
  return true;
}

std::string Quoted(std::string_view name) {
  constexpr size_t kMax = 200;
  std::string s(name.substr(0, kMax));
  if (name.size() > kMax) s += "...";
  return "'" + s + "'";
}

}  // namespace

bool IsValidCellId(std::string_view id) {
  if (id.empty() || id.size() > 63) return false;
  if (id.front() < 'a' || id.front() > 'z') return false;
  if (id.back() == '-') return false;
  for (char c : id) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '-';
    if (!ok) return false;
  }
  return true;
}

std::string ParseCellName(std::string_view name, std::string* cell) {
  const auto parts = SplitSlash(name);
  if (parts.size() != 2 || parts[0] != "cells" || !IsValidCellId(parts[1])) {
    return "bad cell name " + Quoted(name) +
           ": expected cells/{cell} with {cell} matching "
           "[a-z]([a-z0-9-]{0,61}[a-z0-9])?";
  }
  *cell = std::string(parts[1]);
  return {};
}

std::string ParseSessionName(std::string_view name, std::string* cell, int64_t* session) {
  const auto parts = SplitSlash(name);
  if (parts.size() != 4 || parts[0] != "cells" || !IsValidCellId(parts[1]) ||
      parts[2] != "sessions" || !ParseId(parts[3], session)) {
    return "bad session name " + Quoted(name) +
           ": expected cells/{cell}/sessions/{session} with a positive "
           "integer {session}";
  }
  *cell = std::string(parts[1]);
  return {};
}

std::string ParsePointName(std::string_view name, std::string* cell, int64_t* session,
                           int64_t* point) {
  const auto parts = SplitSlash(name);
  if (parts.size() != 6 || parts[0] != "cells" || !IsValidCellId(parts[1]) ||
      parts[2] != "sessions" || !ParseId(parts[3], session) || parts[4] != "points" ||
      !ParseId(parts[5], point)) {
    return "bad point name " + Quoted(name) +
           ": expected cells/{cell}/sessions/{session}/points/{point}";
  }
  *cell = std::string(parts[1]);
  return {};
}

std::string ParseCalibrationName(std::string_view name, CalibrationRef* ref) {
  const auto parts = SplitSlash(name);
  int64_t version = 0;
  const bool shape_ok = parts.size() == 4 && parts[0] == "cells" && IsValidCellId(parts[1]) &&
                        parts[2] == "calibrations";
  if (shape_ok && parts[3] == "active") {
    ref->cell = std::string(parts[1]);
    ref->version.reset();
    return {};
  }
  if (!shape_ok || !ParseId(parts[3], &version)) {
    return "bad calibration name " + Quoted(name) +
           ": expected cells/{cell}/calibrations/{version} with a positive "
           "integer {version}, or cells/{cell}/calibrations/active";
  }
  ref->cell = std::string(parts[1]);
  ref->version = version;
  return {};
}

std::string CellName(std::string_view cell) { return "cells/" + std::string(cell); }
std::string SessionName(std::string_view cell, int64_t session) {
  return CellName(cell) + "/sessions/" + std::to_string(session);
}
std::string PointName(std::string_view cell, int64_t session, int64_t point) {
  return SessionName(cell, session) + "/points/" + std::to_string(point);
}
std::string CalibrationName(std::string_view cell, int64_t version) {
  return CellName(cell) + "/calibrations/" + std::to_string(version);
}

}  // namespace handclasp
