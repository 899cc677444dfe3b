// A db::Store that forwards every call to another store and observes each
// write function's transaction time (handclasp_store_commit_seconds, by
// operation) and the size of each stored AddPoints batch
// (handclasp_store_commit_points) in the process's metrics (metrics.h).
// handclaspd puts it in front of the SQLite store when --metrics-listen is
// given; reads are forwarded untouched.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "db/store.h"

namespace handclasp::server {

class MeteredStore final : public db::Store {
 public:
  // `inner` must outlive this store.
  explicit MeteredStore(db::Store* inner) : inner_(inner) {}

  std::string Describe() const override { return inner_->Describe(); }
  Status Ping() override { return inner_->Ping(); }
  db::WriteStats GetWriteStats() const override { return inner_->GetWriteStats(); }

  StatusOr<db::Cell> CreateCell(const db::Cell& cell, const std::string& peer) override;
  StatusOr<db::Cell> GetCell(const std::string& cell_id) override {
    return inner_->GetCell(cell_id);
  }
  StatusOr<db::Page<db::Cell>> ListCells(int page_size, const std::string& page_token) override {
    return inner_->ListCells(page_size, page_token);
  }

  StatusOr<db::Session> CreateSession(const db::Session& session, const std::string& peer,
                                      const db::RequestKey& request) override;
  StatusOr<db::Session> GetSession(const std::string& cell_id, int64_t session_id) override {
    return inner_->GetSession(cell_id, session_id);
  }
  StatusOr<db::Page<db::Session>> ListSessions(const std::string& cell_id, int page_size,
                                               const std::string& page_token) override {
    return inner_->ListSessions(cell_id, page_size, page_token);
  }
  StatusOr<db::Session> CloseSession(const std::string& cell_id, int64_t session_id,
                                     const std::string& actor, const std::string& peer,
                                     const db::RequestKey& request) override;

  StatusOr<db::AddPointsResult> AddPoints(const std::string& cell_id, int64_t session_id,
                                          const std::string& request_id,
                                          const std::vector<db::NewPoint>& points,
                                          const std::string& actor, const std::string& source,
                                          const std::string& peer) override;
  StatusOr<db::Page<db::Point>> ListPoints(const std::string& cell_id, int64_t session_id,
                                           int page_size, const std::string& page_token) override {
    return inner_->ListPoints(cell_id, session_id, page_size, page_token);
  }
  StatusOr<std::vector<db::Point>> GetAllPoints(const std::string& cell_id,
                                                int64_t session_id) override {
    return inner_->GetAllPoints(cell_id, session_id);
  }
  StatusOr<db::Point> ExcludePoint(const std::string& cell_id, int64_t session_id, int64_t point_id,
                                   const std::string& reason, const std::string& actor,
                                   const std::string& peer, const db::RequestKey& request) override;

  StatusOr<db::Calibration> InsertCalibration(const db::Calibration& record,
                                              const std::string& peer,
                                              const db::RequestKey& request) override;
  StatusOr<db::Calibration> GetCalibration(const std::string& cell_id, int64_t version) override {
    return inner_->GetCalibration(cell_id, version);
  }
  StatusOr<db::ActiveCalibration> GetActiveCalibration(const std::string& cell_id,
                                                       std::optional<int64_t> at_time_us) override {
    return inner_->GetActiveCalibration(cell_id, at_time_us);
  }
  StatusOr<db::Page<db::Calibration>> ListCalibrations(const std::string& cell_id,
                                                       const db::CalibrationFilter& filter,
                                                       int page_size,
                                                       const std::string& page_token) override {
    return inner_->ListCalibrations(cell_id, filter, page_size, page_token);
  }
  StatusOr<db::ActivationEvent> Activate(const std::string& cell_id, int64_t version,
                                         const std::string& actor, const std::string& reason,
                                         const std::string& peer,
                                         const db::RequestKey& request) override;
  StatusOr<db::Rejection> Reject(const std::string& cell_id, int64_t version,
                                 const std::string& actor, const std::string& reason,
                                 const std::string& peer, const db::RequestKey& request) override;
  StatusOr<std::vector<db::ActivationEvent>> ListActivations(const std::string& cell_id,
                                                             int64_t after_seq,
                                                             int limit) override {
    return inner_->ListActivations(cell_id, after_seq, limit);
  }

  StatusOr<db::Page<db::AuditEvent>> ListAuditEvents(const std::string& cell_id, int page_size,
                                                     const std::string& page_token) override {
    return inner_->ListAuditEvents(cell_id, page_size, page_token);
  }

  StatusOr<std::optional<db::LoggedRequest>> FindRequest(const std::string& cell_id,
                                                         db::RequestMethod method,
                                                         const db::RequestKey& request) override {
    return inner_->FindRequest(cell_id, method, request);
  }

 private:
  db::Store* inner_;
};

}  // namespace handclasp::server
