// Hostile input through the real server: handclaspd on 127.0.0.1 with a real
// SQLite file, driven by the client library and, for bytes the library cannot
// produce (invalid UTF-8, unknown enum numbers, unknown fields, truncated or
// garbage messages), by grpc::GenericStub with hand-built wire bytes.
//
// Every case checks three things:
//   1. the specified code -- INVALID_ARGUMENT for malformed values, ids,
//      enums and strings; RESOURCE_EXHAUSTED for messages over the receive
//      limit and for the points-per-session limit; NOT_FOUND only for
//      well-formed names that do not exist -- with a message that names the
//      field (and is short: status messages travel in HTTP/2 trailers);
//   2. the store is unchanged: a snapshot through the API (cells, sessions,
//      points, calibrations with their states, the audit log, activation
//      events) taken before equals one taken after;
//   3. the server still serves: the process is alive, health says SERVING
//      and a real read works.
//
// The limits are those of the "Security and reliability" issue: 16 MiB max
// receive size, 10,000 points per AddPoints, 100,000 points per session, the
// string limits of server/validate.h, page_size < 0 refused and > 1000
// clamped. Besides: concurrent activations (and rejections) keep the
// activation log a chain, and 300 watch streams leave room for other calls.
//
// Each case prints "[hostile] <case> -> <code> <message>" on stdout, the
// record of what the server answered.
//
// The tests are in hostile_*_e2e_test.cc, one program (hostile_e2e_test):
//   values       empty requests; NaN, Inf and huge numbers; out-of-range
//                times, page sizes, sequences and page tokens
//   wire         unknown enum values and fields; truncated and garbage messages
//   strings      invalid UTF-8 and 1 MB strings
//   names        path-like, odd and non-existent ids
//   limits       the receive limit, a million points, many watch streams
//   concurrency  concurrent activations and rejections
// This header has what they share: the limits, the wire-format helpers, the
// seeded points and the fixture (a seeded server, the snapshot and the three
// checks); hostile_fixture.cc defines them.
#pragma once

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <limits>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "client/lib/client.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "tests/e2e/server_process.h"

namespace handclasp::hostile {

using client::Client;
using client::ConnectionOptions;
using handclasp::Status;
using handclasp::StatusCode;
using testing::ServerProcess;

inline constexpr size_t kMaxReceive_bytes = 16u << 20;
inline constexpr int kMaxPointsPerRequest = 10000;
inline constexpr int kMaxPointsPerSession = 100000;
inline constexpr size_t kOneMiB = 1u << 20;

inline const double kNaN = std::numeric_limits<double>::quiet_NaN();
inline const double kInf = std::numeric_limits<double>::infinity();
inline const std::vector<std::pair<std::string, double>> kBadNumbers = {
    {"NaN", kNaN}, {"Inf", kInf}, {"-Inf", -kInf}, {"1e308", 1e308}};

// Printable and short: the first 160 bytes, non-printable bytes as \xNN.
std::string Printable(const std::string& s, size_t max = 160);

// --- wire format, for the bytes the client library cannot produce ------------

std::string Varint(uint64_t v);
std::string Tag(int field, int wire_type);
std::string LenField(int field, const std::string& payload);
// Enums are int32 on the wire: negative numbers take 10 bytes.
std::string EnumField(int field, int32_t value);

// --- points from a known pose -----------------------------------------------

// n points of cell c1's pose (floor:wall) with 0.05 mm noise; `salt` varies
// the layout.
v1::AddPointsRequest PointsRequest(const std::string& session, int n, int salt,
                                   const std::string& request_id = {});

// One hostile call and what it must get back.
struct Case {
  std::string what;
  std::function<Status()> call;
  StatusCode code = StatusCode::kInvalidArgument;
  // The message must contain this (the field's name; for RESOURCE_EXHAUSTED
  // from gRPC itself, its wording).
  std::string names;
};

class HostileTest : public ::testing::Test {
 protected:
  void SetUp() override;
  void TearDown() override;

  // The last `lines` lines of `text`.
  static std::string Tail(const std::string& text, int lines);

  // --- the seeded store ------------------------------------------------------
  //
  // c1 (floor:wall): session s1 OPEN with 12 points (the last one excluded),
  //   calibrations v1 SUPERSEDED, v2 ACTIVE, v3 CANDIDATE, v4 REJECTED
  //   (activation log: v1, then v2); session s2 CLOSED with 6 points.
  // c2 (floor:floor): session s3 OPEN with 8 points, no calibration.
  void Seed();

  // --- snapshot through the API ----------------------------------------------

  // Every cell, session, point, calibration (FULL view), audit event and
  // activation event, one resource a line. With mask_states the
  // calibrations' states, rejections, audit and activation events are left
  // out (for the tests that activate and reject).
  // `extra_events_wait`: how long to wait for events beyond events_'s count.
  std::string Snapshot(bool mask_states = false,
                       std::chrono::milliseconds extra_events_wait = std::chrono::milliseconds(0));

  void AppendPoints(const std::string& session, std::ostringstream* out);

  // The first `expected` events of the cell's log, then whatever else arrives
  // within `extra_wait` (a watch cannot say "that was all").
  std::vector<v1::ActivationEvent> ReadEvents(const std::string& cell, int expected,
                                              std::chrono::milliseconds extra_wait);

  // How many of the cell's audit events have this action.
  int CountAudit(const std::string& cell, const std::string& action);

  static std::string FirstDifference(const std::string& a, const std::string& b);

  // --- the three checks --------------------------------------------------------

  // False when the server is gone (the caller stops: every later case would
  // only time out).
  bool ExpectServing(const std::string& what);

  // OK when health says SERVING.
  static Status Health(grpc::health::v1::Health::Stub* stub);

  // A channel of its own connection (gRPC shares connections between
  // channels with equal arguments).
  static grpc::ChannelArguments FreshChannelArgs();

  void ExpectUnchanged(const std::string& what);

  // Runs one case and checks code, message, store and server. False when the
  // server is gone.
  bool Check(const Case& c);

  void CheckAll(const std::vector<Case>& cases);

  // --- calls -------------------------------------------------------------------

  // A unary call with hand-built request bytes.
  Status Raw(const std::string& method, const std::string& bytes, std::string* response = nullptr);

  Case RawCase(std::string what, std::string method, std::string bytes, StatusCode code,
               std::string names);

  Status Watch(const v1::WatchCalibrationsRequest& request);

  // One case per method that takes a resource name, with `name` in it (and
  // everything else valid), plus CreateCell with `cell_id` as the id.
  std::vector<Case> NameCases(const std::string& label, const std::string& cell_id,
                              const std::string& cell_name, const std::string& session_name,
                              const std::string& point_name, const std::string& calibration_name,
                              StatusCode code);

  std::string dir_;
  std::unique_ptr<ServerProcess> server_;
  std::unique_ptr<Client> client_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::HandclaspService::Stub> stub_;
  std::unique_ptr<grpc::health::v1::Health::Stub> health_;
  std::string s1_, s2_, s3_;           // session names (see Seed)
  std::string point_;                  // the first point of s1
  std::map<std::string, int> events_;  // activation events per cell
  std::string before_;                 // the snapshot every case compares with
};

}  // namespace handclasp::hostile
