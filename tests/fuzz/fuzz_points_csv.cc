// Fuzz target: the points CSV reader of client/io (ParsePointsCsv,
// ReadPointsCsv and the PointsFile accessors) on arbitrary bytes.
//
// Besides not crashing, the reader must keep the promises of points_csv.h:
// parallel row vectors, finite numbers equal to their text, trimmed fields,
// increasing line numbers, messages that start with the source name; a file
// read from disk parses as the same text; and a byte order mark or CRLF line
// ends change nothing.
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <string>
#include <string_view>

#include "client/io/points_csv.h"
#include "tests/fuzz/fuzz_util.h"

namespace {

using handclasp::PointPairs;
using handclasp::StatusCode;
using handclasp::StatusOr;
using handclasp::io::kPointColumns;
using handclasp::io::ParsePointsCsv;
using handclasp::io::PointsFile;
using handclasp::io::ReadPointsCsv;

constexpr std::string_view kSource = "fuzz.csv";
constexpr std::string_view kBom = "\xEF\xBB\xBF";

// As points_csv.h promises: no spaces or tabs around a field, and no line end
// (CRLF) after it. A leading '\r' is field content.
bool Trimmed(const std::string& s) {
  auto blank = [](char c) { return c == ' ' || c == '\t'; };
  return s.empty() || (!blank(s.front()) && !blank(s.back()) && s.back() != '\r');
}

double Coordinate(const PointPairs& points, size_t row, size_t c) {
  return c < 3 ? points[row].b1_p_mm[static_cast<int>(c)]
               : points[row].b2_p_mm[static_cast<int>(c - 3)];
}

void CheckParsed(const StatusOr<PointsFile>& parsed, std::string_view source) {
  if (!parsed.ok()) {
    const auto& status = parsed.status();
    FUZZ_CHECK(status.code() == StatusCode::kInvalidArgument, "error code %d",
               static_cast<int>(status.code()));
    FUZZ_CHECK(status.message().rfind(source, 0) == 0, "message does not name the source: %s",
               status.message().c_str());
    return;
  }
  const PointsFile& file = *parsed;
  const size_t n = file.points.size();
  FUZZ_CHECK(file.source == source, "source %s", file.source.c_str());
  FUZZ_CHECK(file.header_line >= 1, "header_line %d", file.header_line);
  FUZZ_CHECK(n > 0, "ok without data rows");
  FUZZ_CHECK(file.lines.size() == n && file.fields.size() == n, "rows %zu, lines %zu, fields %zu",
             n, file.lines.size(), file.fields.size());
  for (const std::string& name : file.header) {
    FUZZ_CHECK(Trimmed(name), "header field not trimmed: '%s'", name.c_str());
  }
  size_t column[6];
  for (size_t c = 0; c < 6; ++c) {
    const auto index = file.ColumnIndex(kPointColumns[c]);
    FUZZ_CHECK(index.has_value(), "ok without column %s", kPointColumns[c]);
    column[c] = *index;
  }
  int previous_line = file.header_line;
  for (size_t row = 0; row < n; ++row) {
    FUZZ_CHECK(file.lines[row] > previous_line, "row %zu: line %d after %d", row, file.lines[row],
               previous_line);
    previous_line = file.lines[row];
    FUZZ_CHECK(file.fields[row].size() == file.header.size(), "row %zu: %zu fields, header %zu",
               row, file.fields[row].size(), file.header.size());
    for (const std::string& field : file.fields[row]) {
      FUZZ_CHECK(Trimmed(field), "row %zu: field not trimmed: '%s'", row, field.c_str());
    }
    for (size_t c = 0; c < 6; ++c) {
      const double value = Coordinate(file.points, row, c);
      FUZZ_CHECK(std::isfinite(value), "row %zu %s: %g", row, kPointColumns[c], value);
      // Both are correctly rounded, so the text must give the very same double.
      const std::string& text = file.fields[row][column[c]];
      FUZZ_CHECK(std::strtod(text.c_str(), nullptr) == value, "row %zu %s: '%s' read as %.17g", row,
                 kPointColumns[c], text.c_str(), value);
      FUZZ_CHECK(file.Field(row, kPointColumns[c]) == text, "Field(%zu, %s)", row,
                 kPointColumns[c]);
    }
    const std::string where = std::string(source) + ":" + std::to_string(file.lines[row]);
    FUZZ_CHECK(file.Where(static_cast<int>(row)) == where, "Where(%zu) = %s", row,
               file.Where(static_cast<int>(row)).c_str());
  }
  FUZZ_CHECK(file.Field(n, kPointColumns[0]).empty(), "Field past the last row");
  FUZZ_CHECK(file.Where(-1) == file.source && file.Where(static_cast<int>(n)) == file.source,
             "Where out of range");
}

// Same outcome: both fail with the same message, or both give the same rows.
void CheckSame(const StatusOr<PointsFile>& a, const StatusOr<PointsFile>& b, const char* what) {
  FUZZ_CHECK(a.ok() == b.ok(), "%s: ok %d vs %d (%s | %s)", what, a.ok(), b.ok(),
             a.status().message().c_str(), b.status().message().c_str());
  if (!a.ok()) {
    FUZZ_CHECK(a.status().message() == b.status().message(), "%s: '%s' vs '%s'", what,
               a.status().message().c_str(), b.status().message().c_str());
    FUZZ_CHECK(a.status().row() == b.status().row(), "%s: row %d vs %d", what, a.status().row(),
               b.status().row());
    return;
  }
  FUZZ_CHECK(a->header == b->header && a->header_line == b->header_line, "%s: header", what);
  FUZZ_CHECK(a->lines == b->lines && a->fields == b->fields, "%s: rows", what);
  for (size_t row = 0; row < a->points.size(); ++row) {
    FUZZ_CHECK(a->points[row].b1_p_mm == b->points[row].b1_p_mm &&
                   a->points[row].b2_p_mm == b->points[row].b2_p_mm,
               "%s: row %zu values", what, row);
  }
}

std::string WithCrlf(std::string_view text) {
  std::string out;
  out.reserve(text.size() + text.size() / 8);
  for (char c : text) {
    if (c == '\n') out += '\r';
    out += c;
  }
  return out;
}

// ReadPointsCsv opens a real file; this process's scratch copy of the input.
const std::string& ScratchFile() {
  static const std::string* path = [] {
    auto* p = new std::string(handclasp::fuzz::ScratchPath("points.csv"));
    std::atexit([] { std::remove(ScratchFile().c_str()); });
    // A missing file is an error naming the path, not a crash.
    const auto missing = ReadPointsCsv(*p + ".missing");
    FUZZ_CHECK(!missing.ok() && missing.status().message().find("cannot open") == 0,
               "missing file: %s", missing.status().message().c_str());
    return p;
  }();
  return *path;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);

  const auto parsed = ParsePointsCsv(text, kSource);
  CheckParsed(parsed, kSource);

  if (text.substr(0, kBom.size()) != kBom) {
    CheckSame(parsed, ParsePointsCsv(std::string(kBom) + std::string(text), kSource),
              "with a byte order mark");
  }
  CheckSame(parsed, ParsePointsCsv(WithCrlf(text), kSource), "with CRLF line ends");

  const std::string& path = ScratchFile();
  {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(text.data(), static_cast<std::streamsize>(text.size()));
    FUZZ_CHECK(out.good(), "cannot write %s", path.c_str());
  }
  const auto read = ReadPointsCsv(path);
  CheckParsed(read, path);
  CheckSame(read, ParsePointsCsv(text, path), "read from a file");
  return 0;
}
