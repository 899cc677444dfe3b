// `handclasp watch --cell ID [--count N] [--after-sequence S]`: the cell's
// activation events as they happen, until interrupted (SIGINT / SIGTERM end
// it with exit 0) or the server ends the stream.
#include <pthread.h>
#include <signal.h>

#include <atomic>
#include <cstdint>
#include <ctime>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>

#include "client/cli/commands.h"
#include "client/cli/exit_codes.h"
#include "client/cli/service_commands.h"
#include "client/cli/service_json.h"
#include "client/cli/service_status.h"
#include "client/cli/service_util.h"
#include "client/lib/client.h"

namespace handclasp::cli {
namespace {

struct WatchFlags {
  std::string cell;
  int64_t count = 0;
  int64_t after_sequence = -1;
  CLI::Option* after_option = nullptr;
};

std::string EventLine(const v1::ActivationEvent& e) {
  std::string line = LocalTime(e.event_time()) + "  " + e.calibration() + " ACTIVE";
  if (e.previous_version() > 0) {
    line += " (was version " + std::to_string(e.previous_version()) + ")";
  }
  line += "  by " + (e.actor().empty() ? std::string("-") : e.actor());
  if (!e.reason().empty()) line += ": " + e.reason();
  return line + "  [#" + std::to_string(e.sequence()) + "]\n";
}

int RunWatch(const WatchFlags& f, const GlobalOptions& global) {
  // SIGINT / SIGTERM end the watch cleanly (exit 0): they are blocked here,
  // before gRPC starts its threads (which inherit the mask), and taken by a
  // thread that cancels the call.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  // With several --server addresses the library reopens the stream on
  // another one when its server goes away, after the last event seen
  // (CalibrationWatch); the same TLS files and token serve every address.
  client::Client client(Connection(global));
  v1::WatchCalibrationsRequest request;
  request.set_parent(CellName(f.cell));
  if (f.after_option->count() > 0) request.set_after_sequence(f.after_sequence);
  std::unique_ptr<client::CalibrationWatch> watch = client.WatchCalibrations(request);

  std::atomic<bool> done{false};
  std::atomic<bool> interrupted{false};
  std::thread signal_thread([&] {
    const timespec tick{0, 100 * 1000 * 1000};
    while (!done.load()) {
      if (sigtimedwait(&signals, nullptr, &tick) > 0) {
        interrupted = true;
        watch->Cancel();
        return;
      }
    }
  });

  watch->WaitSubscribed();
  std::string target = watch->target();
  if (!interrupted.load()) {
    // The server sends its initial metadata once it is subscribed: events
    // from now on are seen. Scripts may wait for this line.
    std::cerr << "watching " << request.parent() << " on " << target << " (Ctrl-C to stop)"
              << std::endl;
  }
  v1::ActivationEvent event;
  int64_t seen = 0;
  bool write_failed = false;
  while (watch->Next(&event)) {
    if (watch->target() != target) {
      target = watch->target();
      std::cerr << "resumed " << request.parent() << " on " << target << std::endl;
    }
    if (global.json()) {
      std::cout << EventToJson(event).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace)
                << std::endl;
    } else {
      std::cout << EventLine(event) << std::flush;
    }
    if (!std::cout) {
      write_failed = true;
      watch->Cancel();
      break;
    }
    if (f.count > 0 && ++seen >= f.count) {
      watch->Cancel();
      break;
    }
  }
  const Status status = watch->Finish();
  done = true;
  signal_thread.join();
  if (write_failed) {
    PrintError("cannot write the events to stdout");
    return kExitOther;
  }
  if (interrupted.load() || (f.count > 0 && seen >= f.count) || status.ok()) return kExitOk;
  return ReportServiceError("watch " + request.parent(), status, global);
}

}  // namespace

void AddWatchCommand(CLI::App& app, GlobalOptions& global, int& exit_code) {
  auto f = std::make_shared<WatchFlags>();
  CLI::App* watch = NewCommand(
      app, "watch",
      "Print the cell's activation events as they happen (one JSON line each with --format "
      "json) until interrupted or the server ends the stream.");
  watch->add_option("--cell", f->cell, "cell id")->required();
  watch->add_option("--count", f->count, "exit after this many events (0 = never)")
      ->check(CLI::NonNegativeNumber);
  f->after_option = watch->add_option(
      "--after-sequence", f->after_sequence,
      "first replay the logged events after this sequence number (0 = the whole log)");
  f->after_option->check(CLI::NonNegativeNumber);
  watch->callback([f, &global, &exit_code] { exit_code = RunWatch(*f, global); });
}

}  // namespace handclasp::cli
