// SolveSession's work between the request and the record it stores, in the
// order the handler (calibrations_service.cc) runs it: the model of the
// session's mounts, the core's input from the session's stored points, a
// failed solve in the API's words, and the calibration record of a solution.
#pragma once

#include <grpcpp/grpcpp.h>

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "core/estimator.h"
#include "core/model.h"
#include "core/status.h"
#include "core/tool_fit.h"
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
// With SolveOptions.robot1_tool / robot2_tool estimated, tool_problem holds
// the points' flange poses (core/tool_fit.h) and is what is solved.
struct SolveInput {
  Problem problem;
  std::optional<ToolProblem> tool_problem;
  EstimatorKind kind = EstimatorKind::kOptimal;
  std::vector<int64_t> point_ids;
  std::vector<std::string> point_names;
};
// FAILED_PRECONDITION when a tool offset is to be estimated and a point lacks
// that robot's pose, or the points were pushed with different offsets.
grpc::Status MakeSolveInput(const std::string& cell_id, int64_t session_id,
                            const std::vector<db::Point>& points, const Model& model,
                            const v1::SolveOptions& options, EstimatorKind kind, SolveInput* out);
// The tool-tip points of the solution: the stored ones, or with estimated
// tool offsets the tips of the flange poses with those offsets.
PointPairs SolvedTips(const SolveInput& input, const Solution& solution);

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
