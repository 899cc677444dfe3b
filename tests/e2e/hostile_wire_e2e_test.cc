// Bytes the client library cannot produce, sent through grpc::GenericStub:
// unknown enum values, unknown fields, truncated and garbage messages
// (hostile_fixture.h).
#include <grpcpp/generic/generic_stub.h>

#include <limits>
#include <string>
#include <utility>
#include <vector>

#include "tests/e2e/hostile_fixture.h"

namespace handclasp::hostile {
namespace {

// --- bytes the client library cannot produce -------------------------------------

TEST_F(HostileTest, UnknownEnumValues) {
  std::vector<Case> cases;
  v1::SolveSessionRequest solve;
  solve.set_name(s1_);
  v1::ListCalibrationsRequest list;
  list.set_parent("cells/c1");
  for (const int32_t value :
       {5, 99, -1, std::numeric_limits<int32_t>::max(), std::numeric_limits<int32_t>::min()}) {
    const std::string v = std::to_string(value);
    // A second occurrence of a message field merges into the first.
    cases.push_back(RawCase("SolveSession options.estimator = " + v, "SolveSession",
                            solve.SerializeAsString() + LenField(2, EnumField(1, value)),
                            StatusCode::kInvalidArgument, "estimator"));
    cases.push_back(RawCase("ListCalibrations state = " + v, "ListCalibrations",
                            list.SerializeAsString() + EnumField(6, value),
                            StatusCode::kInvalidArgument, "state"));
    cases.push_back(RawCase("ListCalibrations view = " + v, "ListCalibrations",
                            list.SerializeAsString() + EnumField(7, value),
                            StatusCode::kInvalidArgument, "view"));
  }
  CheckAll(cases);
}

TEST_F(HostileTest, UnknownFieldsAreIgnored) {
  auto reference = client_->GetCell("cells/c1");
  ASSERT_TRUE(reference.ok());
  v1::GetCellRequest get;
  get.set_name("cells/c1");
  const std::string base = get.SerializeAsString();
  // Unknown fields are skipped (forward compatibility): same answer as without.
  auto same_cell = [this, reference = *reference](const std::string& bytes) {
    return [this, reference, bytes] {
      std::string reply;
      Status status = Raw("GetCell", bytes, &reply);
      v1::Cell cell;
      if (status.ok()) {
        EXPECT_TRUE(cell.ParseFromString(reply));
        EXPECT_EQ(cell.ShortDebugString(), reference.ShortDebugString());
      }
      return status;
    };
  };
  std::vector<Case> cases = {
      {"GetCell + unknown varint field 1000", same_cell(base + Tag(1000, 0) + Varint(1)),
       StatusCode::kOk, ""},
      {"GetCell + unknown fixed64 and fixed32 fields",
       same_cell(base + Tag(77, 1) + std::string(8, '\x01') + Tag(78, 5) + std::string(4, '\x02')),
       StatusCode::kOk, ""},
      {"GetCell + unknown 1 MB length-delimited field",
       same_cell(base + LenField(4242, std::string(kOneMiB, 'u'))), StatusCode::kOk, ""},
      {"GetCell + unknown field before the name", same_cell(Tag(9, 0) + Varint(7) + base),
       StatusCode::kOk, ""},
      // A string field with the wrong wire type is an unknown field too; the
      // name that counts is the valid one.
      {"GetCell + field 1 as a varint", same_cell(base + Tag(1, 0) + Varint(5)), StatusCode::kOk,
       ""},
      // proto3: the last occurrence of a field wins, so a proxy that checks
      // the first one is fooled -- the server must check the one it uses.
      {"GetCell name twice, the valid one last", same_cell(LenField(1, "cells/../../etc") + base),
       StatusCode::kOk, ""},
      RawCase("GetCell name twice, the bad one last", "GetCell", base + LenField(1, "cells/../c2"),
              StatusCode::kInvalidArgument, "name"),
  };
  // Inside nested messages, and validate_only still stores nothing.
  v1::SolveSessionRequest solve;
  solve.set_name(s1_);
  solve.set_validate_only(true);
  cases.push_back(RawCase("SolveSession validate_only + unknown fields in options", "SolveSession",
                          solve.SerializeAsString() + LenField(2, Tag(99, 0) + Varint(1)),
                          StatusCode::kOk, ""));
  v1::ListCalibrationsRequest list;
  list.set_parent("cells/c1");
  list.set_view(v1::FULL);
  cases.push_back(RawCase("ListCalibrations + unknown field 15", "ListCalibrations",
                          list.SerializeAsString() + Tag(15, 0) + Varint(3), StatusCode::kOk, ""));
  CheckAll(cases);
}

TEST_F(HostileTest, TruncatedAndGarbageMessages) {
  v1::GetCellRequest get;
  get.set_name("cells/c1");
  const std::string valid_get = get.SerializeAsString();
  const std::string valid_add = PointsRequest(s1_, 2, 80, "garbage-1").SerializeAsString();
  v1::ActivateCalibrationRequest activate;
  activate.set_name("cells/c1/calibrations/3");
  activate.set_reason("garbage");
  const std::string valid_activate = activate.SerializeAsString();
  const std::vector<std::pair<std::string, std::string>> garbage = {
      {"a string cut short", Tag(1, 2) + Varint(50) + "cells/c1"},
      {"wire type 7", "\x0f"},
      {"wire type 6", "\x0e\x01"},
      {"an end-group with no start", "\x0c"},
      {"a group never ended", "\x0b\x08\x01"},
      {"an 11-byte varint", Tag(1, 0) + std::string(10, '\xff') + "\x01"},
      {"field number 0", "\x02\x01x"},
      {"a length over 2 GiB", Tag(1, 2) + Varint(0xffffffffu) + "x"},
      {"64 bytes of 0xff", std::string(64, '\xff')},
      {"0xdeadbeef", "\xde\xad\xbe\xef"},
  };
  std::vector<Case> cases;
  for (const auto& [label, bytes] : garbage) {
    for (const std::string method : {"GetCell", "CreateCell", "AddPoints", "SolveSession",
                                     "ActivateCalibration", "WatchCalibrations"}) {
      // A parse failure cannot name a field; it must say the request is bad.
      cases.push_back(
          RawCase(method + " " + label, method, bytes, StatusCode::kInvalidArgument, "request"));
    }
  }
  // Valid messages with a bad tail or a cut-short nested message.
  cases.push_back(RawCase("GetCell valid + 0xff", "GetCell", valid_get + "\xff",
                          StatusCode::kInvalidArgument, "request"));
  cases.push_back(RawCase("AddPoints valid, cut in the middle of a point", "AddPoints",
                          valid_add.substr(0, valid_add.size() - 5), StatusCode::kInvalidArgument,
                          "request"));
  cases.push_back(RawCase("AddPoints valid + a point whose length runs past the end", "AddPoints",
                          valid_add + Tag(2, 2) + Varint(40) + std::string(10, '\x09'),
                          StatusCode::kInvalidArgument, "request"));
  cases.push_back(
      RawCase("ActivateCalibration valid, last byte cut", "ActivateCalibration",
              valid_activate.substr(0, valid_activate.size() - 1) + Tag(2, 2) + Varint(9),
              StatusCode::kInvalidArgument, "request"));
  CheckAll(cases);
}

}  // namespace
}  // namespace handclasp::hostile
