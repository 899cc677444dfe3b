// SolveSession's work between the request and the record it stores, in the
// order the handler (calibrations_service.cc) runs it: the model of the
// session's mounts, the core's input from the session's stored points, a
// failed solve in the API's words, and the calibration record of a solution.
#pragma once

#include <grpcpp/grpcpp.h>

#include <cstdint>
#include <string>
#include <vector>

#include "core/estimator.h"
#include "core/model.h"
#include "core/status.h"
#include "db/store.h"
#include "handclasp/v1/handclasp.pb.h"

namespace handclasp::server {

namespace v1 = ::handclasp::v1;

// The model of the session's mounts, with options.tilt_deg_override when
// set: INVALID_ARGUMENT for a bad override, FAILED_PRECONDITION when the
// mounts do not form a model.
grpc::Status SessionModel(const db::Session& session, const v1::SolveOptions& options,
                          Model* model);

// What the core solves: the session's non-excluded points in store order,
// with their ids and resource names (parallel to problem.points).
struct SolveInput {
  Problem problem;
  EstimatorKind kind = EstimatorKind::kOptimal;
  std::vector<int64_t> point_ids;
  std::vector<std::string> point_names;
};
SolveInput MakeSolveInput(const std::string& cell_id, int64_t session_id,
                          const std::vector<db::Point>& points, const Model& model,
                          const v1::SolveOptions& options, EstimatorKind kind);

// A failed solve as the API reports it: the point's name appended when the
// core names a row; FAILED_PRECONDITION when there were no points to solve.
grpc::Status SolveFailure(const StatusOr<Solution>& solution, const SolveInput& input);

// The text hashed into Calibration.point_set_sha256 (see handclasp.proto):
// for each point in order its resource name, then its six coordinates
// (b1_p_mm x y z, b2_p_mm x y z) printed %.17g, each followed by a newline.
// verify-store (backup.cc) recomputes stored hashes with it.
std::string PointSetContent(const std::vector<std::string>& names, const PointPairs& pairs);

// The record to store for a solution: pose, model, estimator, options, point
// set, residuals, uncertainty, diagnostics and solver summary; the caller
// adds the label and the author.
db::Calibration CalibrationRecord(const std::string& cell_id, int64_t session_id,
                                  const v1::SolveOptions& options, const SolveInput& input,
                                  const Solution& solution);

}  // namespace handclasp::server
