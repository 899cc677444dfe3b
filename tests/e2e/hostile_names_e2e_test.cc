// Path-like, odd and non-existent ids: INVALID_ARGUMENT for malformed names,
// NOT_FOUND only for well-formed ones that do not exist (hostile_fixture.h).
#include <string>
#include <utility>
#include <vector>

#include "tests/e2e/hostile_fixture.h"

namespace handclasp::hostile {
namespace {

using namespace std::string_literals;  // "...\0..."s keeps the NUL bytes

// --- path-like, odd and non-existent ids -----------------------------------------------

TEST_F(HostileTest, PathLikeIdsAreInvalid) {
  const std::string sid = s1_.substr(s1_.rfind('/') + 1);
  const std::string pid = point_.substr(point_.rfind('/') + 1);
  std::vector<Case> cases;
  // As the {cell} part of every name, and as CreateCell's cell_id.
  const std::vector<std::string> cell_ids = {"../..", "..", ".", "c1/../c2", "/etc/passwd",
                                             "c1/sessions/1", "%2e%2e", "c%31", "c1\0"s, "\0"s,
                                             "c1\0/../c2"s, "C1", "c1 ", " c1", "c1/", "c1\n",
                                             // fullwidth 'c' (U+FF43), then '1' (\x31)
                                             "\xef\xbd\x83\x31", "c1;", "*", "c1%00", "-c1", "c1-"};
  for (const std::string& id : cell_ids) {
    const std::string cell = "cells/" + id;
    for (const Case& c :
         NameCases("'" + Printable(id) + "' as {cell}", id, cell, cell + "/sessions/" + sid,
                   cell + "/sessions/" + sid + "/points/" + pid, cell + "/calibrations/1",
                   StatusCode::kInvalidArgument)) {
      cases.push_back(c);
    }
  }
  // Whole names that are not names of the kind the field takes.
  const std::vector<std::string> names = {"../..",
                                          "/etc/passwd",
                                          "c1/sessions/1",
                                          "cells/c1/../c2",
                                          "cells/../cells/c1",
                                          "/cells/c1",
                                          "cells//c1",
                                          "cells/c1/",
                                          "cells/%63%31",
                                          "cells/c1\0"s,
                                          "CELLS/c1",
                                          "cells\\c1",
                                          "file:///etc/passwd",
                                          "cells/c1?x=1",
                                          "cells/c1#x",
                                          "cells/c1/sessions/" + sid + "/../../../c2"};
  for (const std::string& name : names) {
    for (const Case& c : NameCases("'" + Printable(name) + "'", "", name, name, name, name,
                                   StatusCode::kInvalidArgument)) {
      cases.push_back(c);
    }
  }
  // A name of another kind: a session where a cell is expected, and so on.
  for (const Case& c : NameCases("a name of another kind", "", s1_, "cells/c1", s1_, point_,
                                 StatusCode::kInvalidArgument)) {
    cases.push_back(c);
  }
  // Odd {session}, {point} and {version} parts.
  for (const std::string& id :
       {"../" + sid, sid + "/..", "%31"s, sid + "\0"s, "0"s, "-1"s, "0" + sid, "+" + sid, "1e3"s,
        " " + sid, "0x1"s, "9223372036854775808"s, sid + ".0", "\xd9\xa1"s}) {
    const std::string label = "'" + Printable(id) + "' as id";
    for (const Case& c : NameCases(label + " (session)", "", "", "cells/c1/sessions/" + id, "", "",
                                   StatusCode::kInvalidArgument)) {
      cases.push_back(c);
    }
    for (const Case& c : NameCases(label + " (point)", "", "", "", s1_ + "/points/" + id, "",
                                   StatusCode::kInvalidArgument)) {
      cases.push_back(c);
    }
  }
  for (const std::string& version :
       {"../1"s, "%31"s, "1\0"s, "0"s, "-1"s, "active/.."s, "ACTIVE"s, "active\0"s, "1/../2"s,
        "+1"s, "1 "s, "99999999999999999999"s}) {
    for (const Case& c :
         NameCases("'" + Printable(version) + "' as {version}", "", "", "", "",
                   "cells/c1/calibrations/" + version, StatusCode::kInvalidArgument)) {
      cases.push_back(c);
    }
  }
  CheckAll(cases);
}

TEST_F(HostileTest, WellFormedNamesThatDoNotExistAreNotFound) {
  const std::string s2_id = s2_.substr(s2_.rfind('/') + 1);
  std::vector<Case> cases;
  auto add_all = [&cases](std::vector<Case> more, const std::string& names) {
    for (Case& c : more) {
      c.names = names;
      cases.push_back(std::move(c));
    }
  };
  const std::string long_id = "a" + std::string(61, 'b') + "c";  // 63 characters
  for (const std::string& cell : {"cells/nope"s, "cells/" + long_id}) {
    add_all(NameCases("missing " + cell, "", cell, "", "", "", StatusCode::kNotFound), cell);
  }
  // Ids are per parent: ids that exist under one cell or session must not
  // resolve under another (c1 has sessions 1 and 2, c2 only 1; s1 has 12
  // points, s2 6 and s3 8).
  for (const std::string& session :
       {"cells/c1/sessions/999999999999999999"s, "cells/c2/sessions/" + s2_id}) {
    add_all(NameCases("missing " + session, "", "", session, "", "", StatusCode::kNotFound),
            session);
  }
  for (const std::string& point :
       {s1_ + "/points/999999999999999999", s2_ + "/points/12", s3_ + "/points/12"}) {
    add_all(NameCases("missing " + point, "", "", "", point, "", StatusCode::kNotFound), point);
  }
  // Under a missing session the message names the session.
  add_all(NameCases("missing", "", "", "", "cells/c2/sessions/" + s2_id + "/points/1", "",
                    StatusCode::kNotFound),
          "cells/c2/sessions/" + s2_id);
  add_all(NameCases("missing cells/c1/calibrations/999999999999999999", "", "", "", "",
                    "cells/c1/calibrations/999999999999999999", StatusCode::kNotFound),
          "cells/c1/calibrations/999999999999999999");
  add_all(NameCases("missing cells/c2/calibrations/1", "", "", "", "", "cells/c2/calibrations/1",
                    StatusCode::kNotFound),
          "cells/c2/calibrations/1");
  // Under a missing cell the message names the cell.
  add_all(NameCases("under a missing cell", "", "", "cells/nope/sessions/1",
                    "cells/nope/sessions/1/points/1", "cells/nope/calibrations/1",
                    StatusCode::kNotFound),
          "cells/nope");
  // No active calibration (c2 never had one): GetCalibration and Compare.
  for (const std::string& active :
       {"cells/c2/calibrations/active"s, "cells/nope/calibrations/active"s}) {
    const std::string cell = active.substr(0, active.find("/calibrations"));
    cases.push_back({"GetCalibration.name = " + active,
                     [this, active] { return client_->GetCalibration(active).status(); },
                     StatusCode::kNotFound, cell});
    cases.push_back({"CompareCalibrations.name_a = " + active,
                     [this, active] {
                       v1::CompareCalibrationsRequest r;
                       r.set_name_a(active);
                       r.set_name_b("cells/c1/calibrations/1");
                       return client_->CompareCalibrations(r).status();
                     },
                     StatusCode::kNotFound, cell});
  }
  CheckAll(cases);
}

}  // namespace
}  // namespace handclasp::hostile
