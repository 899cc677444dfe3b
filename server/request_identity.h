// The content identity of the writes a job may retry with a request_id
// (CreateSession, CloseSession, ExcludePoint, SolveSession,
// ActivateCalibration, RejectCalibration; AddPoints compares its points in
// the store instead): the request's fields except request_id, each in a
// canonical form (names rebuilt from their ids, mounts as validated, numbers
// printed %.17g, options with the estimator default resolved and unknown
// fields dropped), hashed into the db::RequestKey the store logs. Two
// requests are the same when every field is: a retry that differs only in
// spelling (a bare "floor" mount vs "FLOOR", UNSPECIFIED vs AUTO) is the
// same request.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "db/store.h"
#include "handclasp/v1/handclasp.pb.h"

namespace handclasp::server {

namespace v1 = ::handclasp::v1;

// Named canonical values -> db::RequestKey: content_sha256 is SHA-256 over
// every field as "name\nlength\nvalue\n" in order; each field's digest (to
// name what differs) is the first 16 hex digits of the SHA-256 of its value.
class RequestContent {
 public:
  explicit RequestContent(std::string request_id) : request_id_(std::move(request_id)) {}
  RequestContent& Add(std::string field, std::string canonical_value);
  // An empty request id gives an empty key (no dedup).
  db::RequestKey Key() const;

 private:
  std::string request_id_;
  std::vector<std::pair<std::string, std::string>> fields_;
};

// `checked` is the session CheckNewSession made of request.session().
db::RequestKey CreateSessionKey(const v1::CreateSessionRequest& request, const std::string& cell_id,
                                const db::Session& checked);
db::RequestKey CloseSessionKey(const v1::CloseSessionRequest& request, const std::string& cell_id,
                               int64_t session_id);
db::RequestKey ExcludePointKey(const v1::ExcludePointRequest& request, const std::string& cell_id,
                               int64_t session_id, int64_t point_id);
// validate_only writes nothing, so it has no key (empty).
db::RequestKey SolveSessionKey(const v1::SolveSessionRequest& request, const std::string& cell_id,
                               int64_t session_id);
db::RequestKey ActivateCalibrationKey(const v1::ActivateCalibrationRequest& request,
                                      const std::string& cell_id, int64_t version);
db::RequestKey RejectCalibrationKey(const v1::RejectCalibrationRequest& request,
                                    const std::string& cell_id, int64_t version);

// The options a solve runs with: the estimator default resolved
// (ESTIMATOR_UNSPECIFIED means AUTO), unknown fields dropped. What the
// calibration stores as its options and what the request identity hashes.
v1::SolveOptions NormalizedSolveOptions(const v1::SolveOptions& options);

}  // namespace handclasp::server
