#include "client/io/points_csv.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <string>

namespace handclasp::io {
namespace {

constexpr const char* kHeader = "p1_x,p1_y,p1_z,p2_x,p2_y,p2_z\n";

PointsFile ParseOk(const std::string& text) {
  StatusOr<PointsFile> file = ParsePointsCsv(text, "points.csv");
  EXPECT_TRUE(file.ok()) << file.status().message();
  return file.ok() ? *file : PointsFile{};
}

Status ParseError(const std::string& text) {
  StatusOr<PointsFile> file = ParsePointsCsv(text, "points.csv");
  EXPECT_FALSE(file.ok());
  if (file.ok()) return Status::Ok();
  EXPECT_EQ(file.status().code(), StatusCode::kInvalidArgument);
  return file.status();
}

TEST(PointsCsv, ParsesValuesAndLines) {
  const PointsFile file = ParseOk(std::string(kHeader) +
                                  "1,2,3,4,5,6\n"
                                  "-1.5,2e3,+3.25,0,-0,1e-3\n");
  ASSERT_EQ(file.points.size(), 2u);
  EXPECT_EQ(file.header_line, 1);
  EXPECT_EQ(file.lines, (std::vector<int>{2, 3}));
  EXPECT_EQ(file.points[0].b1_p_mm, Eigen::Vector3d(1, 2, 3));
  EXPECT_EQ(file.points[0].b2_p_mm, Eigen::Vector3d(4, 5, 6));
  EXPECT_EQ(file.points[1].b1_p_mm, Eigen::Vector3d(-1.5, 2000, 3.25));
  EXPECT_EQ(file.points[1].b2_p_mm, Eigen::Vector3d(0, 0, 0.001));
  EXPECT_EQ(file.source, "points.csv");
  EXPECT_EQ(file.Where(1), "points.csv:3");
  EXPECT_EQ(file.Where(5), "points.csv");
}

TEST(PointsCsv, HeaderInAnyOrderWithExtraColumns) {
  const PointsFile file = ParseOk(
      "id,p2_z,note,p1_y,p2_x,p1_x,p2_y,p1_z,q1\n"
      "A7, 6 ,first,2,4,1,5,3,0.5\n");
  ASSERT_EQ(file.points.size(), 1u);
  EXPECT_EQ(file.points[0].b1_p_mm, Eigen::Vector3d(1, 2, 3));
  EXPECT_EQ(file.points[0].b2_p_mm, Eigen::Vector3d(4, 5, 6));
  // Other columns are kept as text for later readers.
  EXPECT_EQ(file.Field(0, "id"), "A7");
  EXPECT_EQ(file.Field(0, "note"), "first");
  EXPECT_EQ(file.Field(0, "q1"), "0.5");
  EXPECT_EQ(file.Field(0, "missing"), "");
  EXPECT_EQ(file.ColumnIndex("p2_z"), std::optional<size_t>(1));
}

TEST(PointsCsv, CommentsAndBlankLinesKeepLineNumbers) {
  const PointsFile file = ParseOk(
      "# a points file\n"
      "\n"
      "   # indented comment\n"
      "p1_x,p1_y,p1_z,p2_x,p2_y,p2_z\n"
      "\n"
      "1,2,3,4,5,6\n"
      "  \t \n"
      "# between rows\n"
      "7,8,9,10,11,12\n");
  EXPECT_EQ(file.header_line, 4);
  EXPECT_EQ(file.lines, (std::vector<int>{6, 9}));
  ASSERT_EQ(file.points.size(), 2u);
  EXPECT_EQ(file.points[1].b2_p_mm, Eigen::Vector3d(10, 11, 12));
}

TEST(PointsCsv, CrlfAndBomAndMissingFinalNewline) {
  const PointsFile file = ParseOk(
      "\xEF\xBB\xBFp1_x,p1_y,p1_z,p2_x,p2_y,p2_z\r\n"
      "# c\r\n"
      "\r\n"
      "1,2,3,4,5,6\r\n"
      "7,8,9,10,11,12.5");
  ASSERT_EQ(file.points.size(), 2u);
  EXPECT_EQ(file.lines, (std::vector<int>{4, 5}));
  EXPECT_EQ(file.points[1].b2_p_mm.z(), 12.5);
  EXPECT_EQ(file.header.back(), "p2_z");
}

TEST(PointsCsv, NotANumberNamesLineAndField) {
  const Status s = ParseError(std::string("# c\n") + kHeader +
                              "1,2,3,4,5,6\n"
                              "1,2,3,4,12.5x,6\n");
  EXPECT_EQ(s.message(), "points.csv:4: field p2_y: \"12.5x\" is not a number");
  EXPECT_EQ(s.row(), 1);
  EXPECT_EQ(s.field(), "p2_y");
}

TEST(PointsCsv, RejectsMalformedNumbers) {
  for (const char* bad : {"0x10", "1.5.2", "+-1", "--1", "1 2", "abc", "+", "1e", "."}) {
    SCOPED_TRACE(bad);
    const Status s = ParseError(std::string(kHeader) + bad + ",2,3,4,5,6\n");
    EXPECT_EQ(s.message(),
              std::string("points.csv:2: field p1_x: \"") + bad + "\" is not a number");
    EXPECT_EQ(s.field(), "p1_x");
  }
}

TEST(PointsCsv, RejectsEmptyField) {
  const Status s = ParseError(std::string(kHeader) + "1,2,,4,5,6\n");
  EXPECT_EQ(s.message(), "points.csv:2: field p1_z: is empty");
}

TEST(PointsCsv, RejectsNonFinite) {
  for (const char* bad : {"nan", "NaN", "inf", "-inf", "Infinity", "1e999"}) {
    SCOPED_TRACE(bad);
    const Status s = ParseError(std::string(kHeader) + "1,2,3,4,5,6\n" + "1,2,3,4,5," + bad + "\n");
    EXPECT_EQ(s.message().rfind("points.csv:3: field p2_z: \"", 0), 0u) << s.message();
    EXPECT_EQ(s.field(), "p2_z");
    EXPECT_EQ(s.row(), 1);
  }
  EXPECT_EQ(ParseError(std::string(kHeader) + "nan,2,3,4,5,6\n").kind(), ErrorKind::kNonFinite);
  EXPECT_EQ(ParseError(std::string(kHeader) + "nan,2,3,4,5,6\n").message(),
            "points.csv:2: field p1_x: \"nan\" is not finite (NaN and Inf are "
            "refused)");
}

TEST(PointsCsv, MissingHeaderColumn) {
  const Status s = ParseError("p1_x,p1_y,p1_z,p2_x,p2_y,z\n1,2,3,4,5,6\n");
  EXPECT_EQ(s.message(),
            "points.csv:1: header lacks column p2_z (need "
            "p1_x,p1_y,p1_z,p2_x,p2_y,p2_z)");
  // The header is the first non-comment line, wherever it is.
  EXPECT_EQ(ParseError("# c\n\n1,2,3,4,5,6\n").message(),
            "points.csv:3: header lacks column p1_x (need "
            "p1_x,p1_y,p1_z,p2_x,p2_y,p2_z)");
}

TEST(PointsCsv, DuplicateHeaderColumn) {
  EXPECT_EQ(ParseError("p1_x,p1_y,p1_z,p2_x,p2_y,p2_z,p1_x\n").message(),
            "points.csv:1: header names column p1_x more than once");
}

TEST(PointsCsv, WrongFieldCount) {
  EXPECT_EQ(ParseError(std::string(kHeader) + "1,2,3,4,5,6\n1,2,3,4,5\n").message(),
            "points.csv:3: expected 6 fields (as the header on line 1), "
            "found 5");
  EXPECT_EQ(ParseError(std::string(kHeader) + "1,2,3,4,5,6,\n").message(),
            "points.csv:2: expected 6 fields (as the header on line 1), "
            "found 7");
}

TEST(PointsCsv, EmptyFileAndNoRows) {
  EXPECT_EQ(ParseError("").message(),
            "points.csv: no header row (the file is empty or only comments); "
            "need p1_x,p1_y,p1_z,p2_x,p2_y,p2_z");
  EXPECT_EQ(ParseError("# only\n\n# comments\n").message(),
            "points.csv: no header row (the file is empty or only comments); "
            "need p1_x,p1_y,p1_z,p2_x,p2_y,p2_z");
  EXPECT_EQ(ParseError(std::string("\n") + kHeader + "# none\n").message(),
            "points.csv: no data rows after the header on line 2");
}

TEST(PointsCsv, ReadsFileAndNamesUnopenableOnes) {
  const std::string path = testing::TempDir() + "/cli_points_csv_test.csv";
  {
    std::ofstream out(path, std::ios::binary);
    out << kHeader << "1,2,3,4,5,6\r\n";
  }
  StatusOr<PointsFile> file = ReadPointsCsv(path);
  ASSERT_TRUE(file.ok()) << file.status().message();
  EXPECT_EQ(file->source, path);
  EXPECT_EQ(file->points.size(), 1u);
  std::remove(path.c_str());

  StatusOr<PointsFile> missing = ReadPointsCsv(path);
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(missing.status().message(), "cannot open " + path + ": No such file or directory");
}

}  // namespace
}  // namespace handclasp::io
