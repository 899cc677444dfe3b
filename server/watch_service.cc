// HandclaspServiceImpl: the activation stream (WatchCalibrations), woken by
// the activations made through this server and ended by BeginShutdown.
#include <atomic>
#include <mutex>
#include <string>

#include "core/resource_names.h"
#include "server/call_gate.h"
#include "server/convert.h"
#include "server/handler.h"
#include "server/service.h"
#include "server/status_map.h"

namespace handclasp::server {

using grpc::ServerContext;
using grpc::StatusCode;

namespace {

// The sequence number of the cell's last activation event (0: none yet).
grpc::Status EndOfLog(db::Store& store, const std::string& cell_id, int64_t* last_seq) {
  while (true) {
    auto events = store.ListActivations(cell_id, *last_seq, 0);
    if (!events.ok()) return ToGrpcStatus(events.status());
    if (events->empty()) return grpc::Status::OK;
    *last_seq = events->back().seq;
  }
}

}  // namespace

void HandclaspServiceImpl::BeginShutdown() {
  shutting_down_.store(true);
  NotifyWatchers();
}

void HandclaspServiceImpl::NotifyWatchers() {
  {
    std::lock_guard<std::mutex> lock(watch_mutex_);
    ++activation_generation_;
  }
  watch_cv_.notify_all();
}

grpc::Status HandclaspServiceImpl::WatchCalibrations(
    ServerContext* context, const v1::WatchCalibrationsRequest* request,
    grpc::ServerWriter<v1::ActivationEvent>* writer) {
  return Run("WatchCalibrations", context, request, [&](std::string& cell_id) {
    if (auto err = ParseCellName(request->parent(), &cell_id); !err.empty()) {
      return InvalidArgumentError("parent: " + err);
    }
    if (request->has_after_sequence() && request->after_sequence() < 0) {
      return InvalidArgumentError("after_sequence must be >= 0");
    }
    auto cell = store_->GetCell(cell_id);
    if (!cell.ok()) return ToGrpcStatus(cell.status());
    grpc::Status shutting_down(StatusCode::UNAVAILABLE, "the server is shutting down; reconnect");
    if (shutting_down_.load()) return shutting_down;
    // The calling token's share first (--max-watches-per-token): a token at
    // its own limit is told so, not that the server is full.
    TokenLimits::Slot token_slot;
    if (auto s = TakeTokenWatchSlot(*context, &token_slot); !s.ok()) return s;
    struct WatchSlot {
      std::atomic<int>& open;
      ~WatchSlot() { --open; }
    } slot{open_watches_};
    if (++open_watches_ > options_.max_watches) {
      return grpc::Status(StatusCode::RESOURCE_EXHAUSTED,
                          "too many watch streams are open on this server (" +
                              std::to_string(options_.max_watches) +
                              "); close one, or poll ListCalibrations instead");
    }

    int64_t last_seq = 0;
    if (request->has_after_sequence()) {
      last_seq = request->after_sequence();
    } else if (auto s = EndOfLog(*store_, cell_id, &last_seq); !s.ok()) {
      return s;
    }
    // An initial (empty) metadata flush so that the client sees the stream
    // open before the first event.
    writer->SendInitialMetadata();
    while (true) {
      if (context->IsCancelled()) return grpc::Status::OK;
      if (shutting_down_.load()) return shutting_down;
      uint64_t generation = 0;
      {
        std::lock_guard<std::mutex> lock(watch_mutex_);
        generation = activation_generation_;
      }
      auto events = store_->ListActivations(cell_id, last_seq, 0);
      if (!events.ok() && events.status().code() != handclasp::StatusCode::kUnavailable) {
        return ToGrpcStatus(events.status());
      }
      if (events.ok()) {
        for (const auto& e : *events) {
          if (!writer->Write(ToProto(e))) return grpc::Status::OK;  // gone
          last_seq = e.seq;
        }
      }
      std::unique_lock<std::mutex> lock(watch_mutex_);
      watch_cv_.wait_for(lock, options_.watch_poll_interval, [&] {
        return activation_generation_ != generation || shutting_down_.load();
      });
    }
  });
}

}  // namespace handclasp::server
