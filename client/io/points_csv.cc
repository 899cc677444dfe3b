#include "client/io/points_csv.h"

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>
#include <system_error>

namespace handclasp::io {
namespace {

std::string_view Trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) {
    s.remove_prefix(1);
  }
  while (!s.empty() &&
         (s.back() == ' ' || s.back() == '\t' || s.back() == '\r' || s.back() == '\n')) {
    s.remove_suffix(1);
  }
  return s;
}

std::vector<std::string> SplitFields(std::string_view line) {
  std::vector<std::string> fields;
  size_t start = 0;
  while (true) {
    const size_t comma = line.find(',', start);
    const std::string_view piece = line.substr(
        start, comma == std::string_view::npos ? std::string_view::npos : comma - start);
    fields.emplace_back(Trim(piece));
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  return fields;
}

std::string Location(std::string_view source, int line) {
  return std::string(source) + ":" + std::to_string(line);
}

Status Invalid(std::string message, ErrorKind kind = ErrorKind::kNone, int row = -1,
               std::string field = {}) {
  return InvalidArgument(kind, std::move(message), row, std::move(field));
}

// Parses a whole field as a finite double, locale-independently. On failure
// returns the reason ("is not a number", "is not finite", ...).
std::optional<std::string> ParseNumber(std::string_view text, double& value) {
  if (text.empty()) return std::string("is empty");
  std::string_view digits = text;
  if (digits.front() == '+') {  // from_chars accepts '-' but not '+'
    digits.remove_prefix(1);
    if (digits.empty() || digits.front() == '-' || digits.front() == '+') {
      return "\"" + std::string(text) + "\" is not a number";
    }
  }
  const char* begin = digits.data();
  const char* end = digits.data() + digits.size();
  const auto result = std::from_chars(begin, end, value, std::chars_format::general);
  if (result.ec == std::errc::result_out_of_range) {
    return "\"" + std::string(text) + "\" is out of the range of a double";
  }
  if (result.ec != std::errc() || result.ptr != end) {
    return "\"" + std::string(text) + "\" is not a number";
  }
  if (!std::isfinite(value)) {
    return "\"" + std::string(text) + "\" is not finite (NaN and Inf are refused)";
  }
  return std::nullopt;
}

}  // namespace

std::optional<size_t> PointsFile::ColumnIndex(std::string_view name) const {
  for (size_t i = 0; i < header.size(); ++i) {
    if (header[i] == name) return i;
  }
  return std::nullopt;
}

std::string_view PointsFile::Field(size_t row, std::string_view name) const {
  const std::optional<size_t> column = ColumnIndex(name);
  if (!column || row >= fields.size() || *column >= fields[row].size()) {
    return {};
  }
  return fields[row][*column];
}

std::string PointsFile::Where(int row) const {
  if (row < 0 || static_cast<size_t>(row) >= lines.size()) return source;
  return Location(source, lines[static_cast<size_t>(row)]);
}

StatusOr<PointsFile> ParsePointsCsv(std::string_view text, std::string_view source_name) {
  PointsFile file;
  file.source = std::string(source_name);

  // A UTF-8 byte order mark, as spreadsheet exports write it.
  if (text.size() >= 3 && text.substr(0, 3) == "\xEF\xBB\xBF") {
    text.remove_prefix(3);
  }

  size_t column_of[6] = {0, 0, 0, 0, 0, 0};
  int line_number = 0;
  size_t pos = 0;
  while (pos < text.size()) {
    const size_t newline = text.find('\n', pos);
    const std::string_view raw = text.substr(
        pos, newline == std::string_view::npos ? std::string_view::npos : newline - pos);
    pos = newline == std::string_view::npos ? text.size() : newline + 1;
    ++line_number;

    const std::string_view line = Trim(raw);
    if (line.empty() || line.front() == '#') continue;

    if (file.header_line == 0) {
      file.header_line = line_number;
      file.header = SplitFields(line);
      for (size_t c = 0; c < 6; ++c) {
        size_t found = 0;
        for (size_t i = 0; i < file.header.size(); ++i) {
          if (file.header[i] != kPointColumns[c]) continue;
          if (found++ == 0) column_of[c] = i;
        }
        if (found == 0) {
          return Invalid(Location(file.source, line_number) + ": header lacks column " +
                         kPointColumns[c] + " (need p1_x,p1_y,p1_z,p2_x,p2_y,p2_z)");
        }
        if (found > 1) {
          return Invalid(Location(file.source, line_number) + ": header names column " +
                         kPointColumns[c] + " more than once");
        }
      }
      continue;
    }

    const int row = static_cast<int>(file.points.size());
    std::vector<std::string> fields = SplitFields(line);
    if (fields.size() != file.header.size()) {
      return Invalid(Location(file.source, line_number) + ": expected " +
                         std::to_string(file.header.size()) + " fields (as the header on line " +
                         std::to_string(file.header_line) + "), found " +
                         std::to_string(fields.size()),
                     ErrorKind::kNone, row);
    }
    double values[6];
    for (size_t c = 0; c < 6; ++c) {
      const std::string& field = fields[column_of[c]];
      if (auto reason = ParseNumber(field, values[c])) {
        const bool non_finite = reason->find("not finite") != std::string::npos;
        return Invalid(
            Location(file.source, line_number) + ": field " + kPointColumns[c] + ": " + *reason,
            non_finite ? ErrorKind::kNonFinite : ErrorKind::kNone, row, kPointColumns[c]);
      }
    }
    PointPair pair;
    pair.b1_p_mm = Eigen::Vector3d(values[0], values[1], values[2]);
    pair.b2_p_mm = Eigen::Vector3d(values[3], values[4], values[5]);
    file.points.push_back(pair);
    file.lines.push_back(line_number);
    file.fields.push_back(std::move(fields));
  }

  if (file.header_line == 0) {
    return Invalid(file.source +
                   ": no header row (the file is empty or only comments); "
                   "need p1_x,p1_y,p1_z,p2_x,p2_y,p2_z");
  }
  if (file.points.empty()) {
    return Invalid(
        file.source + ": no data rows after the header on line " + std::to_string(file.header_line),
        ErrorKind::kTooFewPoints);
  }
  return file;
}

StatusOr<std::string> ReadTextFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    const int err = errno;
    return Invalid("cannot open " + path + ": " +
                   (err != 0 ? std::strerror(err) : "unknown error"));
  }
  std::ostringstream content;
  content << in.rdbuf();
  if (in.bad()) {
    return Invalid("cannot read " + path);
  }
  return content.str();
}

StatusOr<PointsFile> ReadPointsCsv(const std::string& path) {
  StatusOr<std::string> text = ReadTextFile(path);
  if (!text.ok()) return text.status();
  return ParsePointsCsv(*text, path);
}

}  // namespace handclasp::io
