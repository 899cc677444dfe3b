// Request validation of the v1 API: the limits on strings and numbers, and
// the checks of each request's fields, in the order the handlers apply them
// (the first broken rule is the one reported). Each check returns OK or
// INVALID_ARGUMENT with a message that names the field, and fills the store's
// record where it has one (the values it checked, canonical).
#pragma once

#include <grpcpp/grpcpp.h>

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "core/estimator.h"
#include "db/store.h"
#include "handclasp/v1/handclasp.pb.h"

namespace handclasp::server {

namespace v1 = ::handclasp::v1;

inline constexpr size_t kMaxShortText = 256;
inline constexpr size_t kMaxReason = 1024;
inline constexpr size_t kMaxDescription = 4096;
inline constexpr double kMaxToolOffset_mm = 10'000.0;
inline constexpr double kDefaultWorkspaceRadius_mm = 2000.0;
inline constexpr double kMaxWorkspaceRadius_mm = 1e6;
inline constexpr size_t kMaxMount = 64;  // "tilted:<deg>" is far shorter
// What ESTIMATOR_UNSPECIFIED runs: the CLI's default too (`--method auto`):
// ROBUST when the points leave room to find outliers, else OPTIMAL.
inline constexpr v1::Estimator kDefaultEstimator = v1::AUTO;

// --- fields -------------------------------------------------------------------

grpc::Status CheckText(const std::string& text, const char* what, size_t max_size);
// Each coordinate finite and within +-limit_mm.
grpc::Status CheckVector(const v1::Vector3& v, const std::string& what, double limit_mm);
// Empty mount = "unknown"; otherwise the canonical spelling of ParseMount.
grpc::Status CanonicalMount(const std::string& text, const std::string& what,
                            std::string* canonical);
grpc::Status CheckPageSize(int32_t page_size);
// The exactly-once key of AddPoints and the six retryable writes: at most
// db::kMaxRequestIdLength characters (empty: no dedup).
grpc::Status CheckRequestId(const std::string& request_id);
grpc::Status CheckRobot(const v1::Robot& robot, const std::string& what, db::Robot* out);
// A raw controller pose; `json` is what the store keeps of it.
grpc::Status CheckPose(const v1::Pose& pose, const std::string& what, std::string* json);

// --- requests -------------------------------------------------------------------

// CreateCell: the cell id and the cell.
grpc::Status CheckCreateCell(const v1::CreateCellRequest& request, db::Cell* out);
// CreateSession: the session's mounts, tool offsets and description.
grpc::Status CheckNewSession(const v1::Session& in, db::Session* session);
// AddPoints: the batch size, request_id, source and every point.
grpc::Status CheckAddPoints(const v1::AddPointsRequest& request, std::vector<db::NewPoint>* out);
// SolveSession: the options (estimator, prior and tilt sigmas) and label.
grpc::Status CheckSolveSession(const v1::SolveSessionRequest& request, EstimatorKind* out);
// ListCalibrations: the time, state and view filters.
grpc::Status CheckCalibrationFilter(const v1::ListCalibrationsRequest& request,
                                    db::CalibrationFilter* out);
// CompareCalibrations: the workspace radius (0 = the default).
grpc::Status CheckWorkspaceRadius(double radius_mm, double* out);

}  // namespace handclasp::server
