// CSV files of handclasp points.
//
// Format:
//   # comment lines (after optional whitespace) and blank lines are skipped
//   id,p1_x,p1_y,p1_z,p2_x,p2_y,p2_z,note     <- header: the first other line
//   1,812.5,-40.25,630,1034.1,77.9,-25.5,a    <- one handclasp per line
// The header must name the six columns p1_x,p1_y,p1_z (robot 1's tool tip in
// robot 1's base frame, mm) and p2_x,p2_y,p2_z (the same position in robot
// 2's base frame, mm) in any order; other columns may appear anywhere and are
// kept as text (PointsFile::Field) but not interpreted. Every data line must
// have as many fields as the header. Fields are trimmed of spaces and tabs;
// CRLF line ends and a UTF-8 byte order mark are tolerated; quoting is not
// supported. Numbers are parsed locale-independently and must be finite.
//
// Errors are kInvalidArgument and say where: "points.csv:7: field p2_y:
// \"12,5x\" is not a number". Status::row() is the zero-based data row (or
// -1), Status::field() the column name (or empty).
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/point_pair.h"
#include "core/status.h"

namespace handclasp::io {

// The six columns every points file must have, in canonical order.
inline constexpr const char* kPointColumns[6] = {"p1_x", "p1_y", "p1_z", "p2_x", "p2_y", "p2_z"};

struct PointsFile {
  std::string source;               // file path or name used in messages
  int header_line = 0;              // 1-based line of the header
  std::vector<std::string> header;  // column names as written (trimmed)
  PointPairs points;                // one per data row, file order
  std::vector<int> lines;           // 1-based file line of each point
  // All fields of each data row as text (trimmed), parallel to `points`; for
  // columns this reader does not interpret (e.g. later pose columns).
  std::vector<std::vector<std::string>> fields;

  // Index of a column by exact name, or nullopt.
  std::optional<size_t> ColumnIndex(std::string_view name) const;
  // Field `name` of data row `row`; empty when there is no such column.
  std::string_view Field(size_t row, std::string_view name) const;
  // "source:line" of data row `row` (zero-based); "source" when out of range.
  std::string Where(int row) const;
};

// Parses CSV text; source_name only appears in messages and PointsFile::source.
StatusOr<PointsFile> ParsePointsCsv(std::string_view text, std::string_view source_name);

// Reads and parses a file; a file that cannot be opened is kInvalidArgument
// ("cannot open points.csv: No such file or directory").
StatusOr<PointsFile> ReadPointsCsv(const std::string& path);

// The whole file as text; the same errors as ReadPointsCsv.
StatusOr<std::string> ReadTextFile(const std::string& path);

}  // namespace handclasp::io
