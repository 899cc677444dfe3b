// The HTML report of a cell (`handclasp report`, report_command.cc): one
// self-contained file (inline CSS and SVG, no scripts, fonts or network
// references) rendered from plain structs, so that it can be tested without a
// server. Three charts, each an <svg> with a fixed id:
//   #timeline   every version's |delta t| (mm) and delta rotation (deg,
//               geodesic) against the reference (the ACTIVE version), over
//               create time; markers by state; activation events as lines
//   #residuals  the latest version's per-point residual norms (mm), outliers
//               highlighted, the robust threshold dashed
//   #layout     the latest version's points in robot 1's frame, top (x-y) and
//               side (x-z) views at one scale, both base origins marked
// Every string taken from the data is HTML-escaped.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

namespace handclasp::cli {

struct ReportRobot {
  std::string display_name, model, mount;
};

struct ReportVersion {
  int64_t version = 0;
  std::string state;             // "ACTIVE" | "SUPERSEDED" | "CANDIDATE" | "REJECTED"
  double create_time_s = 0;      // Unix seconds (UTC)
  std::string create_time_text;  // local ISO 8601
  std::string label, author, estimator, model, session;
  std::string rejection_reason;
  double rms_mm = 0;
  int points_used = 0;
  double delta_translation_mm = 0;  // |t - t_ref|
  double delta_rotation_deg = 0;    // geodesic angle of R_ref^T R
};

struct ReportEvent {
  int64_t sequence = 0, version = 0, previous_version = 0;
  double time_s = 0;  // Unix seconds (UTC)
  std::string time_text, actor, reason;
};

struct ReportPoint {
  std::string id;  // the point id (last segment of its name)
  double b1_mm[3] = {0, 0, 0};
  bool outlier = false;
  bool excluded = false;  // excluded from the session's solves (not used)
};

struct ReportResidual {
  std::string point_id;
  double norm_mm = 0;
  bool outlier = false;
};

struct ReportLatest {
  int64_t version = 0;
  std::string state;
  double rotation[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};  // b1_R_b2, row-major
  double translation_mm[3] = {0, 0, 0};              // b1_t_b2
  double rms_mm = 0, max_residual_mm = 0;
  double robust_threshold_mm = 0;  // 0 = none
  std::vector<ReportResidual> residuals;
  std::vector<ReportPoint> points;
  bool has_uncertainty = false;
  double translation_ci95_mm[3] = {0, 0, 0};
  double rotation_ci95_deg = 0, sigma_mm = 0, degrees_of_freedom = 0;
  std::string uncertainty_source;
  std::vector<std::string> warnings;
};

struct ReportData {
  std::string cell, cell_display_name;
  ReportRobot robot1, robot2;
  std::string generated_time_text;  // local ISO 8601
  long utc_offset_s = 0;            // local time - UTC, for the time-axis labels
  // The reference of the timeline's deltas: the ACTIVE version, else the
  // latest (reference_is_active false). 0 when there are no versions.
  int64_t reference_version = 0;
  bool reference_is_active = false;
  // The reference version's summary lines ("translation (mm)", "x 1.0 ...").
  std::vector<std::pair<std::string, std::string>> reference_summary;
  std::vector<ReportVersion> versions;  // any order
  std::vector<ReportEvent> events;      // the activation log
  std::string events_note;              // e.g. why events are missing
  bool has_latest = false;
  ReportLatest latest;
};

// `&`, `<`, `>`, `"` and `'` as entities; control characters dropped.
std::string HtmlEscape(const std::string& text);

// The whole document, starting with "<!DOCTYPE html>".
std::string RenderReportHtml(const ReportData& data);

}  // namespace handclasp::cli
