// `handclasp report --all -o FILE.html`: the plant view, one self-contained
// HTML page over every cell the caller may read (report_all.cc fetches, this
// renders from plain structs so that it can be tested without a server):
// per cell the active version and its age, the last change (the active
// version against the one active before it: |delta t| mm and the geodesic
// rotation change, deg), candidates waiting, rejected recalibrations, and
// cells never calibrated; sorted by what needs attention first (Attention);
// each cell links to its own report, FILE.<cell>.html (`report --all` writes
// them too unless --no-cell-reports). No scripts, fonts or network
// references; every string from the data is HTML-escaped.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "client/cli/global_options.h"

namespace handclasp::cli {

struct PlantCell {
  std::string cell, display_name;
  int64_t versions = 0;
  int64_t active_version = 0;  // 0: nothing active
  double active_age_s = 0;     // since the active version was computed
  // The last change: the active version against the one active before it.
  int64_t previous_active_version = 0;  // 0: the first activation (or none)
  double change_translation_mm = 0, change_rotation_deg = 0;
  int64_t candidates_waiting = 0;  // CANDIDATE versions newer than the active one
  int64_t rejected = 0;            // REJECTED versions
  bool latest_rejected = false;    // the newest version was rejected
  std::string latest_rejection_reason;
  std::string report_href;  // the cell's own report (relative link)
  std::string note;         // what could not be read, if anything
};

// Lower is more urgent:
//   0  candidate waiting and nothing active (a cell running uncalibrated)
//   1  the newest version was rejected (a recalibration failed)
//   2  candidates waiting for a decision
//   3  never calibrated (no version at all)
//   4  calibrated (then the oldest active calibration first)
int Attention(const PlantCell& cell);
// What Attention means, in words.
std::string AttentionText(const PlantCell& cell);

// Sorts by Attention, then by age (oldest first), then by id.
void SortByAttention(std::vector<PlantCell>* cells);

// The page, starting with "<!DOCTYPE html>"; `cells` in the order given.
std::string RenderPlantHtml(const std::vector<PlantCell>& cells, const std::string& generated_text,
                            const std::string& server);

// `report --all -o FILE.html` (report_all.cc): fetches every cell and writes
// the page, and with `cell_reports` each cell's report FILE.<cell>.html.
int RunPlantReport(const std::string& output, double events_idle_s, bool cell_reports,
                   const GlobalOptions& global);
// One cell's report into `output`, printing nothing on success
// (report_command.cc).
int WriteCellReport(const std::string& cell, const std::string& output, double events_idle_s,
                    const GlobalOptions& global);

}  // namespace handclasp::cli
