#include "client/cli/report_command.h"

#include <algorithm>
#include <atomic>
#include <cctype>
#include <chrono>
#include <cmath>
#include <ctime>
#include <fstream>
#include <iostream>
#include <memory>
#include <mutex>
#include <set>
#include <thread>
#include <vector>

#include "client/cli/report_all.h"
#include "client/cli/report_html.h"
#include "client/cli/service_status.h"
#include "client/cli/service_util.h"
#include "client/cli/text_format.h"

namespace handclasp::cli {
namespace {

using Clock = std::chrono::steady_clock;

struct ReportFlags {
  std::string cell, output;
  double events_idle_s = 0.5;
  bool all = false;              // the plant view (report_all.cc)
  bool no_cell_reports = false;  // with --all: only the overview
  bool quiet = false;            // write the file, print nothing (for --all)
};

double Seconds(const google::protobuf::Timestamp& ts) {
  return static_cast<double>(ts.seconds()) + 1e-9 * ts.nanos();
}

// Row-major 3x3 of a calibration (identity when malformed).
void Matrix(const v1::Calibration& c, double m[9]) {
  const auto& r = c.b1_r_b2().matrix_row_major();
  for (int i = 0; i < 9; ++i) m[i] = r.size() == 9 ? r[i] : (i % 4 == 0 ? 1 : 0);
}

// Geodesic angle of Ra^T Rb, degrees.
double RotationDeltaDeg(const double a[9], const double b[9]) {
  double trace = 0;  // trace(Ra^T Rb) = sum_ij a_ij b_ij
  for (int i = 0; i < 9; ++i) trace += a[i] * b[i];
  const double c = std::clamp((trace - 1) / 2, -1.0, 1.0);
  return std::acos(c) * (180.0 / 3.14159265358979323846);
}

long UtcOffsetSeconds() {
  const std::time_t now = std::time(nullptr);
  std::tm local{};
  localtime_r(&now, &local);
  return local.tm_gmtoff;
}

std::string LocalNow() {
  google::protobuf::Timestamp ts;
  ts.set_seconds(static_cast<int64_t>(std::time(nullptr)));
  return LocalTime(ts);
}

// The cell's activation log: the watch stream replayed from sequence 0. The
// server sends the logged events in one burst and then waits for new ones, so
// the stream is cancelled once it has been quiet for `idle` after the first
// event (or after `first_wait` when `expect_events` is false).
Status ReadActivationLog(client::Client& client, const std::string& cell, bool expect_events,
                         std::chrono::milliseconds first_wait, std::chrono::milliseconds idle,
                         std::vector<v1::ActivationEvent>* out) {
  v1::WatchCalibrationsRequest request;
  request.set_parent(cell);
  request.set_after_sequence(0);
  auto watch = client.WatchCalibrations(request, client.options().timeout);
  std::mutex mutex;
  Clock::time_point last = Clock::now();
  bool got_any = false;
  std::atomic<bool> done{false};
  std::thread watchdog([&] {
    while (!done.load()) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
      std::lock_guard<std::mutex> lock(mutex);
      const auto quiet = Clock::now() - last;
      if ((got_any && quiet > idle) || (!got_any && !expect_events && quiet > first_wait)) {
        watch->Cancel();
        return;
      }
    }
  });
  v1::ActivationEvent event;
  while (watch->Next(&event)) {
    std::lock_guard<std::mutex> lock(mutex);
    out->push_back(event);
    got_any = true;
    last = Clock::now();
  }
  done = true;
  watchdog.join();
  Status status = watch->Finish();
  // Our own cancel ends a complete replay; a deadline after events is fine too.
  if (status.code() == StatusCode::kCancelled ||
      (status.code() == StatusCode::kDeadlineExceeded && !out->empty())) {
    return OkStatus();
  }
  return status;
}

int RunReport(const ReportFlags& f, const GlobalOptions& global) {
  if (f.output.empty()) {
    PrintError("report needs -o FILE.html");
    return kExitInvalidArgument;
  }
  const std::string cell_name = CellName(f.cell);
  client::Client client(Connection(global));
  auto cell = client.GetCell(cell_name);
  if (!cell.ok()) return ReportServiceError("report " + cell_name, cell.status(), global);

  v1::ListCalibrationsRequest list;
  list.set_parent(cell_name);
  list.set_page_size(1000);
  list.set_view(v1::FULL);  // BASIC lacks the fit statistics (rms)
  std::vector<v1::Calibration> calibrations;
  do {
    auto page = client.ListCalibrations(list);
    if (!page.ok()) return ReportServiceError("history " + cell_name, page.status(), global);
    calibrations.insert(calibrations.end(), page->calibrations().begin(),
                        page->calibrations().end());
    list.set_page_token(page->next_page_token());
  } while (!list.page_token().empty());

  ReportData d;
  d.cell = LastSegment(cell->name());
  d.cell_display_name = cell->display_name();
  d.robot1 = {cell->robot1().display_name(), cell->robot1().model(), cell->robot1().mount()};
  d.robot2 = {cell->robot2().display_name(), cell->robot2().model(), cell->robot2().mount()};
  d.generated_time_text = LocalNow();
  d.utc_offset_s = UtcOffsetSeconds();

  // The reference: the ACTIVE version, else the latest.
  const v1::Calibration* reference = nullptr;
  const v1::Calibration* latest = nullptr;
  bool any_activated = false;
  for (const auto& c : calibrations) {
    if (c.state() == v1::ACTIVE) reference = &c;
    if (c.state() == v1::ACTIVE || c.state() == v1::SUPERSEDED) any_activated = true;
    if (latest == nullptr || c.version() > latest->version()) latest = &c;
  }
  d.reference_is_active = reference != nullptr;
  if (reference == nullptr) reference = latest;

  if (reference != nullptr) {
    d.reference_version = reference->version();
    double ref_r[9];
    Matrix(*reference, ref_r);
    for (const auto& c : calibrations) {
      ReportVersion v;
      v.version = c.version();
      v.state = StateName(c.state());
      v.create_time_s = Seconds(c.create_time());
      v.create_time_text = LocalTime(c.create_time());
      v.label = c.label();
      v.author = c.author();
      v.estimator = v1::Estimator_Name(c.estimator());
      std::transform(v.estimator.begin(), v.estimator.end(), v.estimator.begin(),
                     [](unsigned char ch) { return static_cast<char>(std::tolower(ch)); });
      v.model = c.model().name();
      v.session = c.session();
      v.rejection_reason = c.has_rejection() ? c.rejection().reason() : "";
      v.rms_mm = c.rms_mm();
      v.points_used = c.points_used();
      const auto& t = c.b1_t_b2_mm();
      const auto& rt = reference->b1_t_b2_mm();
      v.delta_translation_mm =
          std::sqrt((t.x() - rt.x()) * (t.x() - rt.x()) + (t.y() - rt.y()) * (t.y() - rt.y()) +
                    (t.z() - rt.z()) * (t.z() - rt.z()));
      double r[9];
      Matrix(c, r);
      v.delta_rotation_deg = RotationDeltaDeg(ref_r, r);
      d.versions.push_back(std::move(v));
    }
    const auto& t = reference->b1_t_b2_mm();
    const auto& e = reference->b1_r_b2().euler_zyz();
    const auto& q = reference->b1_r_b2().quaternion_wxyz();
    d.reference_summary = {
        {"created", LocalTime(reference->create_time())},
        {"t (mm)", Fixed(t.x(), 3) + ", " + Fixed(t.y(), 3) + ", " + Fixed(t.z(), 3)},
        {"ZYZ (deg)",
         Fixed(e.phi_deg(), 4) + ", " + Fixed(e.theta_deg(), 4) + ", " + Fixed(e.psi_deg(), 4)},
        {"q (wxyz)", Fixed(q.w(), 6) + ", " + Fixed(q.x(), 6) + ", " + Fixed(q.y(), 6) + ", " +
                         Fixed(q.z(), 6)},
        {"rms", Fixed(reference->rms_mm(), 3) + " mm over " +
                    std::to_string(reference->points_used()) + " points"},
        {"model", reference->model().name()},
    };
    if (!reference->label().empty()) d.reference_summary.emplace_back("label", reference->label());
  }

  // The activation log.
  if (any_activated) {
    std::vector<v1::ActivationEvent> events;
    const auto idle =
        std::chrono::milliseconds(std::max<long long>(50, std::llround(f.events_idle_s * 1000.0)));
    const Status status = ReadActivationLog(client, cell_name, true, idle, idle, &events);
    if (!status.ok()) {
      std::cerr << "handclasp: warning: the activation log of " << cell_name
                << " could not be read (" << status.message()
                << "); the report has no activation events\n";
      d.events_note = "The activation log could not be read: " + status.message();
    }
    for (const auto& e : events) {
      d.events.push_back({e.sequence(), e.version(), e.previous_version(), Seconds(e.event_time()),
                          LocalTime(e.event_time()), e.actor(), e.reason()});
    }
    if (reference != nullptr && d.reference_is_active && !events.empty()) {
      const auto& last = events.back();
      d.reference_summary.insert(
          d.reference_summary.begin() + 1,
          {"activated", LocalTime(last.event_time()) + " by " +
                            (last.actor().empty() ? std::string("-") : last.actor()) + ": " +
                            last.reason()});
    }
  }

  // The latest version in full, with its session's points.
  if (latest != nullptr) {
    auto full = client.GetCalibration(latest->name());
    if (!full.ok()) return ReportServiceError("show " + latest->name(), full.status(), global);
    const v1::Calibration& c = *full;
    ReportLatest& l = d.latest;
    d.has_latest = true;
    l.version = c.version();
    l.state = StateName(c.state());
    Matrix(c, l.rotation);
    l.translation_mm[0] = c.b1_t_b2_mm().x();
    l.translation_mm[1] = c.b1_t_b2_mm().y();
    l.translation_mm[2] = c.b1_t_b2_mm().z();
    l.rms_mm = c.rms_mm();
    l.max_residual_mm = c.max_residual_mm();
    l.robust_threshold_mm = c.diagnostics().robust_threshold_mm();
    const std::set<std::string> outliers(c.diagnostics().outliers().begin(),
                                         c.diagnostics().outliers().end());
    const std::set<std::string> used(c.point_set().points().begin(), c.point_set().points().end());
    for (const auto& r : c.residuals()) {
      l.residuals.push_back({LastSegment(r.point()), r.norm_mm(), outliers.count(r.point()) > 0});
    }
    if (c.has_uncertainty()) {
      const auto& u = c.uncertainty();
      l.has_uncertainty = true;
      for (int k = 0; k < 3 && k < u.translation_ci95_mm_size(); ++k) {
        l.translation_ci95_mm[k] = u.translation_ci95_mm(k);
      }
      l.rotation_ci95_deg = u.rotation_ci95_deg();
      l.sigma_mm = u.sigma_mm();
      l.degrees_of_freedom = u.degrees_of_freedom();
      l.uncertainty_source = u.source();
    }
    l.warnings.assign(c.diagnostics().warnings().begin(), c.diagnostics().warnings().end());

    v1::ListPointsRequest points;
    points.set_parent(c.session());
    points.set_page_size(1000);
    do {
      auto page = client.ListPoints(points);
      if (!page.ok()) return ReportServiceError("point list " + c.session(), page.status(), global);
      for (const auto& p : page->points()) {
        ReportPoint rp;
        rp.id = LastSegment(p.name());
        rp.b1_mm[0] = p.b1_p_mm().x();
        rp.b1_mm[1] = p.b1_p_mm().y();
        rp.b1_mm[2] = p.b1_p_mm().z();
        rp.outlier = outliers.count(p.name()) > 0;
        rp.excluded = used.count(p.name()) == 0;
        l.points.push_back(std::move(rp));
      }
      points.set_page_token(page->next_page_token());
    } while (!points.page_token().empty());
  }

  const std::string html = RenderReportHtml(d);
  {
    std::ofstream out(f.output, std::ios::binary | std::ios::trunc);
    out << html;
    out.close();
    if (!out) {
      PrintError("cannot write " + f.output);
      return kExitOther;
    }
  }
  if (f.quiet) return kExitOk;
  nlohmann::json json = {{"output", f.output},
                         {"cell", d.cell},
                         {"versions", d.versions.size()},
                         {"activation_events", d.events.size()},
                         {"bytes", html.size()}};
  return Emit(global, json,
              "wrote " + f.output + " (" + std::to_string(d.versions.size()) + " versions, " +
                  std::to_string(d.events.size()) + " activation events)\n");
}

}  // namespace

int WriteCellReport(const std::string& cell, const std::string& output, double events_idle_s,
                    const GlobalOptions& global) {
  ReportFlags f;
  f.cell = cell;
  f.output = output;
  f.events_idle_s = events_idle_s;
  f.quiet = true;
  return RunReport(f, global);
}

void AddReportCommand(CLI::App& app, GlobalOptions& global, int& exit_code) {
  auto f = std::make_shared<ReportFlags>();
  CLI::App* report = NewCommand(
      app, "report",
      "Write one self-contained HTML file (inline SVG, no network): the cell's history as a "
      "timeline of change against the active calibration with the activation events, the latest "
      "version's residuals and 95% bounds, and its point layout (top and side views).");
  auto* cell_option = report->add_option("--cell", f->cell, "cell id");
  auto* all_option = report->add_flag(
      "--all", f->all,
      "the plant view: one page over every cell the caller may read, most urgent first, each "
      "linking to its own report FILE.<cell>.html");
  cell_option->excludes(all_option);
  report
      ->add_flag("--no-cell-reports", f->no_cell_reports,
                 "with --all: write only the overview, not the per-cell reports it links to")
      ->needs(all_option);
  report->add_option("-o,--output", f->output, "the HTML file to write")->required();
  report
      ->add_option("--events-idle", f->events_idle_s,
                   "seconds of quiet after which the replayed activation log is complete")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  report->callback([f, &global, &exit_code] {
    if (f->all) {
      exit_code = RunPlantReport(f->output, f->events_idle_s, !f->no_cell_reports, global);
      return;
    }
    if (f->cell.empty()) {
      PrintError("report needs --cell ID (one cell) or --all (every cell)");
      exit_code = kExitInvalidArgument;
      return;
    }
    exit_code = RunReport(*f, global);
  });
}

}  // namespace handclasp::cli
