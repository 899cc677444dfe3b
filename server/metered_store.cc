#include "server/metered_store.h"

#include <chrono>

#include "server/metrics.h"

namespace handclasp::server {
namespace {

// Runs one write function and observes its time under `operation`.
template <typename Call>
auto Timed(const char* operation, Call&& call) {
  const auto start = std::chrono::steady_clock::now();
  auto result = call();
  ObserveStoreCommit(
      operation, std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  return result;
}

}  // namespace

StatusOr<db::Cell> MeteredStore::CreateCell(const db::Cell& cell, const std::string& peer) {
  return Timed("CreateCell", [&] { return inner_->CreateCell(cell, peer); });
}

StatusOr<db::Session> MeteredStore::CreateSession(const db::Session& session,
                                                  const std::string& peer,
                                                  const db::RequestKey& request) {
  return Timed("CreateSession", [&] { return inner_->CreateSession(session, peer, request); });
}

StatusOr<db::Session> MeteredStore::CloseSession(const std::string& cell_id, int64_t session_id,
                                                 const std::string& actor, const std::string& peer,
                                                 const db::RequestKey& request) {
  return Timed("CloseSession",
               [&] { return inner_->CloseSession(cell_id, session_id, actor, peer, request); });
}

StatusOr<db::AddPointsResult> MeteredStore::AddPoints(
    const std::string& cell_id, int64_t session_id, const std::string& request_id,
    const std::vector<db::NewPoint>& points, const std::string& actor, const std::string& source,
    const std::string& peer) {
  auto result = Timed("AddPoints", [&] {
    return inner_->AddPoints(cell_id, session_id, request_id, points, actor, source, peer);
  });
  // A replay wrote nothing: it is not a stored batch.
  if (result.ok() && !result->replayed) ObserveStoredBatch(points.size());
  return result;
}

StatusOr<db::Point> MeteredStore::ExcludePoint(const std::string& cell_id, int64_t session_id,
                                               int64_t point_id, const std::string& reason,
                                               const std::string& actor, const std::string& peer,
                                               const db::RequestKey& request) {
  return Timed("ExcludePoint", [&] {
    return inner_->ExcludePoint(cell_id, session_id, point_id, reason, actor, peer, request);
  });
}

StatusOr<db::Calibration> MeteredStore::InsertCalibration(const db::Calibration& record,
                                                          const std::string& peer,
                                                          const db::RequestKey& request) {
  return Timed("InsertCalibration",
               [&] { return inner_->InsertCalibration(record, peer, request); });
}

StatusOr<db::ActivationEvent> MeteredStore::Activate(const std::string& cell_id, int64_t version,
                                                     const std::string& actor,
                                                     const std::string& reason,
                                                     const std::string& peer,
                                                     const db::RequestKey& request) {
  return Timed("Activate",
               [&] { return inner_->Activate(cell_id, version, actor, reason, peer, request); });
}

StatusOr<db::Rejection> MeteredStore::Reject(const std::string& cell_id, int64_t version,
                                             const std::string& actor, const std::string& reason,
                                             const std::string& peer,
                                             const db::RequestKey& request) {
  return Timed("Reject",
               [&] { return inner_->Reject(cell_id, version, actor, reason, peer, request); });
}

}  // namespace handclasp::server
