// `handclasp spool list` and `handclasp spool flush` (spool.h).
#include <algorithm>
#include <chrono>
#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "client/cli/commands.h"
#include "client/cli/exit_codes.h"
#include "client/cli/service_status.h"
#include "client/cli/service_util.h"
#include "client/cli/spool.h"
#include "client/cli/spool_entry.h"

namespace handclasp::cli {

namespace {

std::string Age(int64_t created_unix_ms) {
  const auto now_ms = std::chrono::duration_cast<std::chrono::milliseconds>(
                          std::chrono::system_clock::now().time_since_epoch())
                          .count();
  const long long s = std::max<long long>(0, (now_ms - created_unix_ms) / 1000);
  if (s < 120) return std::to_string(s) + " s";
  if (s < 7200) return std::to_string(s / 60) + " min";
  if (s < 172800) return std::to_string(s / 3600) + " h";
  return std::to_string(s / 86400) + " d";
}

bool NeedSpool(const GlobalOptions& global) {
  if (!global.spool.empty()) return true;
  PrintError("no spool: give --spool DIR or set HANDCLASP_SPOOL");
  return false;
}

int RunSpoolList(const GlobalOptions& global) {
  SkipAutoFlush();
  if (!NeedSpool(global)) return kExitInvalidArgument;
  nlohmann::json entries = nlohmann::json::array();
  std::vector<std::vector<std::string>> rows;
  const auto now_ms = std::chrono::duration_cast<std::chrono::milliseconds>(
                          std::chrono::system_clock::now().time_since_epoch())
                          .count();
  for (const auto& name : SpoolEntryNames(global.spool)) {
    SpoolEntry e;
    std::string error;
    if (!ReadSpoolEntry(global.spool + "/" + name, &e, &error)) {
      entries.push_back({{"file", name}, {"error", error}});
      rows.push_back({"?", "?", "?", "?", name + " (unreadable)"});
      continue;
    }
    entries.push_back({{"file", name},
                       {"request_id", e.request.request_id()},
                       {"session", e.request.parent()},
                       {"points", e.request.points_size()},
                       {"created", e.created},
                       {"age_s", std::max<int64_t>(0, (now_ms - e.created_unix_ms) / 1000)}});
    rows.push_back({Age(e.created_unix_ms), e.request.parent(),
                    std::to_string(e.request.points_size()), e.request.request_id(), name});
  }
  nlohmann::json rejected = nlohmann::json::array();
  for (const auto& name : SpoolEntryNames(global.spool + "/rejected")) rejected.push_back(name);
  std::string table = rows.empty() ? "nothing spooled in " + global.spool + "\n"
                                   : FormatTable({"age", "session", "points", "request id", "file"},
                                                 rows, {true, false, true, false, false});
  if (!rejected.empty()) {
    table += std::to_string(rejected.size()) + " rejected entr" +
             (rejected.size() == 1 ? "y" : "ies") + " in " + global.spool + "/rejected/\n";
  }
  return Emit(global,
              {{"spool", global.spool},
               {"count", entries.size()},
               {"entries", entries},
               {"rejected", rejected}},
              table);
}

int RunSpoolFlush(const GlobalOptions& global) {
  SkipAutoFlush();
  if (!NeedSpool(global)) return kExitInvalidArgument;
  client::Client client(Connection(global));
  const auto wait = client.options().timeout;
  const SpoolFlushReport r =
      FlushSpool(global.spool, client, wait, std::chrono::steady_clock::time_point::max());
  if (!r.local_error.empty()) {
    PrintError("spool flush " + global.spool + ": " + r.local_error);
    return kExitOther;
  }
  if (r.busy) {
    PrintError("spool flush " + global.spool + ": another handclasp is flushing it; " +
               std::to_string(r.remaining) + " entries waiting");
    return kExitUnavailable;
  }
  nlohmann::json rejected = nlohmann::json::array();
  for (const auto& x : r.rejected) rejected.push_back(x);
  nlohmann::json kept = nlohmann::json::array();
  for (const auto& x : r.kept) kept.push_back(x);
  nlohmann::json j = {{"spool", global.spool},    {"sent", r.sent},
                      {"replayed", r.replayed},   {"points", r.points},
                      {"rejected", rejected},     {"kept", kept},
                      {"remaining", r.remaining}, {"removed_temps", r.removed_temps}};
  if (!r.stop_status.ok()) j["error"] = r.stop_status.message();
  std::string text =
      "sent " + std::to_string(r.sent) + " spooled batch(es), " + std::to_string(r.points) +
      " points (" + std::to_string(r.replayed) + " already stored); " +
      std::to_string(r.rejected.size()) + " rejected; " + std::to_string(r.remaining) + " waiting" +
      (r.kept.empty() ? "" : " (" + std::to_string(r.kept.size()) + " held back)") + "\n";
  const int emitted = Emit(global, j, text);
  for (const auto& x : r.rejected) {
    PrintError("rejected by the server, moved to " + global.spool + "/rejected/: " + x);
  }
  for (const auto& x : r.kept) {
    PrintError("kept in " + global.spool +
               " and sent again at the next flush once the cause is removed: " + x);
  }
  if (!r.stop_status.ok()) {
    return ReportServiceError(
        "spool flush " + global.spool + " (" + std::to_string(r.remaining) + " entries kept)",
        r.stop_status, global);
  }
  // Entries still waiting matter more to a script than ones already set aside.
  if (!r.kept.empty()) {
    return ReportServiceError("spool flush " + global.spool + " (" + std::to_string(r.kept.size()) +
                                  " entries held back)",
                              r.kept_status, global);
  }
  if (!r.rejected.empty()) return kExitInvalidArgument;
  return emitted;
}

}  // namespace

void AddSpoolCommands(CLI::App& app, GlobalOptions& global, int& exit_code) {
  CLI::App* spool =
      NewCommand(app, "spool",
                 "The local spool of pushes that could not reach the server (--spool DIR or "
                 "$HANDCLASP_SPOOL): list, flush.");
  spool->require_subcommand(1);
  CLI::App* list = NewCommand(*spool, "list", "Show the spooled batches waiting to be sent.");
  list->callback([&global, &exit_code] { exit_code = RunSpoolList(global); });
  CLI::App* flush = NewCommand(
      *spool, "flush",
      "Send the spooled batches in order, with their original request ids (exactly once).");
  flush->callback([&global, &exit_code] { exit_code = RunSpoolFlush(global); });
}

}  // namespace handclasp::cli
