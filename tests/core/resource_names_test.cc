#include "core/resource_names.h"

#include <gtest/gtest.h>

namespace handclasp {
namespace {

TEST(NamesTest, CellIds) {
  EXPECT_TRUE(IsValidCellId("c1"));
  EXPECT_TRUE(IsValidCellId("weld-line-3"));
  EXPECT_FALSE(IsValidCellId(""));
  EXPECT_FALSE(IsValidCellId("1c"));
  EXPECT_FALSE(IsValidCellId("C1"));
  EXPECT_FALSE(IsValidCellId("c-"));
  EXPECT_FALSE(IsValidCellId("c_1"));
  EXPECT_FALSE(IsValidCellId(std::string(64, 'a')));
  EXPECT_TRUE(IsValidCellId(std::string(63, 'a')));
}

TEST(NamesTest, RoundTrips) {
  std::string cell;
  int64_t session = 0, point = 0;
  EXPECT_EQ(ParseCellName(CellName("c1"), &cell), "");
  EXPECT_EQ(cell, "c1");
  EXPECT_EQ(ParseSessionName(SessionName("c1", 7), &cell, &session), "");
  EXPECT_EQ(session, 7);
  EXPECT_EQ(ParsePointName(PointName("c1", 7, 42), &cell, &session, &point), "");
  EXPECT_EQ(point, 42);
  CalibrationRef ref;
  EXPECT_EQ(ParseCalibrationName(CalibrationName("c1", 3), &ref), "");
  ASSERT_TRUE(ref.version.has_value());
  EXPECT_EQ(*ref.version, 3);
  EXPECT_EQ(ParseCalibrationName("cells/c1/calibrations/active", &ref), "");
  EXPECT_FALSE(ref.version.has_value());
}

TEST(NamesTest, RejectsMalformedNames) {
  std::string cell;
  int64_t session = 0, point = 0;
  CalibrationRef ref;
  for (const char* bad :
       {"", "cells", "cells/", "cell/c1", "cells/c1/", "cells/C1", "cells/c1/x"}) {
    EXPECT_NE(ParseCellName(bad, &cell), "") << bad;
  }
  for (const char* bad :
       {"cells/c1/sessions/0", "cells/c1/sessions/01", "cells/c1/sessions/-1",
        "cells/c1/sessions/x", "cells/c1/sessions/", "cells/c1/sessions/99999999999999999999"}) {
    EXPECT_NE(ParseSessionName(bad, &cell, &session), "") << bad;
  }
  EXPECT_NE(ParsePointName("cells/c1/sessions/1/points", &cell, &session, &point), "");
  EXPECT_NE(ParseCalibrationName("cells/c1/calibrations/latest", &ref), "");
  EXPECT_NE(ParseCalibrationName("cells/c1/calibrations/1/x", &ref), "");
}

}  // namespace
}  // namespace handclasp
