// `handclasp report --all` (report_all.h): what the plant page needs from
// handclaspd, per cell: its versions (BASIC view), the last activation from
// the audit log (the version active before the current one) and the
// comparison of the two.
#include "client/cli/report_all.h"

#include <chrono>
#include <cmath>
#include <ctime>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "client/cli/service_status.h"
#include "client/cli/service_util.h"

namespace handclasp::cli {
namespace {

// How far back the audit log is searched for the last activation: it is
// usually on the first page; a cell with thousands of changes since its
// last activation shows no "last change" rather than costing more calls.
constexpr int kAuditPagesSearched = 5;

double Seconds(const google::protobuf::Timestamp& ts) {
  return static_cast<double>(ts.seconds()) + 1e-9 * ts.nanos();
}

std::string LocalNow() {
  google::protobuf::Timestamp ts;
  ts.set_seconds(static_cast<int64_t>(std::time(nullptr)));
  return LocalTime(ts);
}

// FILE.html -> FILE.<cell>.html (the name the page links to).
std::string CellReportPath(const std::string& output, const std::string& cell) {
  const size_t dot = output.rfind('.');
  const size_t slash = output.rfind('/');
  const bool has_ext = dot != std::string::npos && (slash == std::string::npos || dot > slash);
  return (has_ext ? output.substr(0, dot) : output) + "." + cell + ".html";
}

std::string BaseName(const std::string& path) {
  const size_t slash = path.rfind('/');
  return slash == std::string::npos ? path : path.substr(slash + 1);
}

// The previous_version of the cell's latest activation, 0 when there is none.
int64_t PreviousActive(client::Client& client, const std::string& cell_name) {
  v1::ListAuditEventsRequest request;
  request.set_parent(cell_name);
  request.set_page_size(200);
  for (int page = 0; page < kAuditPagesSearched; ++page) {
    auto events = client.ListAuditEvents(request);
    if (!events.ok()) return 0;
    for (const auto& e : events->events()) {
      if (e.action() != "ActivateCalibration") continue;
      const auto details = nlohmann::json::parse(e.details_json(), nullptr, false);
      if (details.is_object() && details.contains("previous_version") &&
          details["previous_version"].is_number_integer()) {
        return details["previous_version"].get<int64_t>();
      }
      return 0;  // the first activation: no previous version
    }
    if (events->next_page_token().empty()) break;
    request.set_page_token(events->next_page_token());
  }
  return 0;
}

// One cell's row; a call that fails leaves a note instead of failing the page.
PlantCell ReadCell(client::Client& client, const v1::Cell& cell, double now_s) {
  PlantCell row;
  row.cell = LastSegment(cell.name());
  row.display_name = cell.display_name();
  v1::ListCalibrationsRequest list;
  list.set_parent(cell.name());
  list.set_page_size(1000);
  list.set_view(v1::BASIC);
  std::vector<v1::Calibration> versions;
  do {
    auto page = client.ListCalibrations(list);
    if (!page.ok()) {
      row.note = "history not readable: " + page.status().message();
      return row;
    }
    versions.insert(versions.end(), page->calibrations().begin(), page->calibrations().end());
    list.set_page_token(page->next_page_token());
  } while (!list.page_token().empty());
  row.versions = static_cast<int64_t>(versions.size());
  const v1::Calibration* active = nullptr;
  const v1::Calibration* newest = nullptr;
  for (const auto& c : versions) {
    if (c.state() == v1::ACTIVE) active = &c;
    if (c.state() == v1::REJECTED) ++row.rejected;
    if (newest == nullptr || c.version() > newest->version()) newest = &c;
  }
  for (const auto& c : versions) {
    if (c.state() == v1::CANDIDATE && (active == nullptr || c.version() > active->version())) {
      ++row.candidates_waiting;
    }
  }
  if (newest != nullptr && newest->state() == v1::REJECTED) {
    row.latest_rejected = true;
    row.latest_rejection_reason = newest->rejection().reason();
  }
  if (active == nullptr) return row;
  row.active_version = active->version();
  row.active_age_s = now_s - Seconds(active->create_time());
  row.previous_active_version = PreviousActive(client, cell.name());
  if (row.previous_active_version > 0) {
    v1::CompareCalibrationsRequest compare;
    compare.set_name_a(CalibrationName(row.cell, std::to_string(row.previous_active_version)));
    compare.set_name_b(active->name());
    auto delta = client.CompareCalibrations(compare);
    if (delta.ok()) {
      row.change_translation_mm = delta->translation_distance_mm();
      row.change_rotation_deg = delta->delta_rotation_deg();
    } else {
      row.note = "compare failed: " + delta.status().message();
    }
  }
  return row;
}

}  // namespace

int RunPlantReport(const std::string& output, double events_idle_s, bool cell_reports,
                   const GlobalOptions& global) {
  if (output.empty()) {
    PrintError("report --all needs -o FILE.html");
    return kExitInvalidArgument;
  }
  client::Client client(Connection(global));
  std::vector<v1::Cell> cells;
  v1::ListCellsRequest list;
  list.set_page_size(1000);
  do {
    auto page = client.ListCells(list);
    if (!page.ok()) return ReportServiceError("report --all: cell list", page.status(), global);
    cells.insert(cells.end(), page->cells().begin(), page->cells().end());
    list.set_page_token(page->next_page_token());
  } while (!list.page_token().empty());

  const double now_s =
      std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
  std::vector<PlantCell> rows;
  for (const v1::Cell& cell : cells) {
    PlantCell row = ReadCell(client, cell, now_s);
    const std::string path = CellReportPath(output, row.cell);
    row.report_href = BaseName(path);
    if (cell_reports) {
      const int written = WriteCellReport(row.cell, path, events_idle_s, global);
      if (written != kExitOk) {
        row.note += (row.note.empty() ? "" : "; ") + std::string("its report was not written");
      }
    }
    rows.push_back(std::move(row));
  }
  SortByAttention(&rows);
  const std::string html = RenderPlantHtml(rows, LocalNow(), global.server);
  {
    std::ofstream out(output, std::ios::binary | std::ios::trunc);
    out << html;
    out.close();
    if (!out) {
      PrintError("cannot write " + output);
      return kExitOther;
    }
  }
  nlohmann::json json = {{"output", output}, {"cells", nlohmann::json::array()}};
  std::string table = "wrote " + output + " (" + std::to_string(rows.size()) + " cells)\n";
  for (const PlantCell& r : rows) {
    json["cells"].push_back({{"cell", r.cell},
                             {"attention", Attention(r)},
                             {"status", AttentionText(r)},
                             {"active_version", r.active_version},
                             {"report", r.report_href}});
    table += "  " + r.cell + ": " + AttentionText(r) + "\n";
  }
  return Emit(global, json, table);
}

}  // namespace handclasp::cli
