// `handclasp recalibrate`: the automated recalibration job's command. It
// solves a session (a new CANDIDATE version), compares the result with the
// cell's active calibration and checks acceptance limits:
//   --max-rms-mm     rms residual of the new calibration, mm
//   --max-ci-mm      largest 95% half-width of its translation
//                    (max of Uncertainty.translation_ci95_mm), mm; fails when
//                    the server computed no uncertainty
//   --max-drift-mm   |t_new - t_active|, mm           (CompareCalibrations)
//   --max-drift-deg  rotation angle of R_active^T R_new, deg
// With no active calibration the drift limits are not applicable and hold.
// Verdict, stored state and exit status:
//   every limit holds, --activate  ACTIVATED      new version ACTIVE      exit 0
//   every limit holds              WITHIN_LIMITS  stays CANDIDATE         exit 0
//   a limit fails                  CANDIDATE      stays CANDIDATE         exit 10
//   a limit exceeded by > 2x       REJECTED       REJECTED, the reason    exit 10
//                                                 names the failed limits
// Each failed limit is printed on stderr, one line each ("handclasp: limit
// failed: ..."). Errors (solve impossible, server down, ...) exit as every
// other command (exit_codes.h) and change nothing beyond what was done.
// JSON: {verdict, exit_code, job_id, calibration, version, state,
// active_before, activated, limits: [{name, flag, value, threshold, unit, ok,
// exceeded_2x, note}], failed: [flag...], reason}.
//
// Exactly once: the solve, the activation and the rejection carry request
// ids derived from the job id, so a job re-run after a lost answer (or a
// crash of the job) gets the same version back instead of a second one and
// appends no second activation. The job id is --job-id, or else derived from
// what the job does: the session, its point and exclusion counts, the method,
// the label, the limits and --activate (so the same command on unchanged data
// is the same job, and new points make a new one). The drift is measured
// against the version that was active when the new version was stored
// (GetCalibration active at its create time), so a re-run computes the same
// limits and the same reason even after its first run activated.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "client/cli/field_commands.h"
#include "client/cli/service_status.h"
#include "client/cli/service_util.h"
#include "client/cli/text_format.h"

namespace handclasp::cli {
namespace {

// A --job-id leaves room in the 128-character request ids for the step
// suffixes ("-activate-v<version>").
constexpr size_t kMaxJobIdLength = 96;

struct RecalibrateFlags {
  std::string cell, session, method = "auto", label, job_id;
  // The limits, given when their option's count() > 0.
  double max_rms_mm = 0, max_ci_mm = 0, max_drift_mm = 0, max_drift_deg = 0;
  CLI::Option *rms_option = nullptr, *ci_option = nullptr, *drift_mm_option = nullptr,
              *drift_deg_option = nullptr;
  bool activate = false;

  static std::optional<double> Given(const CLI::Option* option, double value) {
    return option->count() > 0 ? std::optional<double>(value) : std::nullopt;
  }
};

struct Limit {
  std::string flag;  // "--max-rms-mm"
  std::string what;  // "rms residual"
  std::string unit;  // "mm"
  double threshold = 0;
  std::optional<double> value;  // unset: could not be evaluated
  bool ok = false;
  bool exceeded_2x = false;
  std::string note;
};

std::string Number(double value) {
  char text[32];
  std::snprintf(text, sizeof(text), "%.6g", value);
  return text;
}

// The job id when --job-id is not given: what the job does, on which data.
std::string DerivedJobId(const v1::Session& session, const std::string& method,
                         const std::string& label, const RecalibrateFlags& f) {
  std::string content = session.name() + "\n" + std::to_string(session.point_count()) + "\n" +
                        std::to_string(session.excluded_count()) + "\n" + method + "\n" + label +
                        "\n" + (f.activate ? "activate" : "keep") + "\n";
  const std::pair<const char*, const CLI::Option*> limits[] = {
      {"--max-rms-mm", f.rms_option},
      {"--max-ci-mm", f.ci_option},
      {"--max-drift-mm", f.drift_mm_option},
      {"--max-drift-deg", f.drift_deg_option}};
  const double values[] = {f.max_rms_mm, f.max_ci_mm, f.max_drift_mm, f.max_drift_deg};
  for (size_t i = 0; i < 4; ++i) {
    if (limits[i].second->count() == 0) continue;
    char text[40];
    std::snprintf(text, sizeof(text), "%.17g", values[i]);
    content += std::string(limits[i].first) + "=" + text + "\n";
  }
  return "recalibrate-" + ContentHash(content);
}

std::string Describe(const Limit& l) {
  if (!l.value) return l.what + " " + l.note + " (" + l.flag + " " + Number(l.threshold) + ")";
  return l.what + " " + Number(*l.value) + " " + l.unit + (l.ok ? " <= " : " > ") + l.flag + " " +
         Number(l.threshold) + (l.exceeded_2x ? " (more than 2x)" : "");
}

int RunRecalibrate(const RecalibrateFlags& f, const GlobalOptions& global) {
  const std::optional<double> max_rms_mm = RecalibrateFlags::Given(f.rms_option, f.max_rms_mm);
  const std::optional<double> max_ci_mm = RecalibrateFlags::Given(f.ci_option, f.max_ci_mm);
  const std::optional<double> max_drift_mm =
      RecalibrateFlags::Given(f.drift_mm_option, f.max_drift_mm);
  const std::optional<double> max_drift_deg =
      RecalibrateFlags::Given(f.drift_deg_option, f.max_drift_deg);
  const std::pair<const char*, const std::optional<double>*> thresholds[] = {
      {"--max-rms-mm", &max_rms_mm},
      {"--max-ci-mm", &max_ci_mm},
      {"--max-drift-mm", &max_drift_mm},
      {"--max-drift-deg", &max_drift_deg}};
  for (const auto& [flag, value] : thresholds) {
    if (*value && (!std::isfinite(**value) || **value < 0)) {
      PrintError(std::string(flag) + " must be a finite number >= 0");
      return kExitInvalidArgument;
    }
  }
  v1::Estimator estimator;
  std::string upper;
  for (char c : f.method) upper += static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  if (!v1::Estimator_Parse(upper, &estimator) || estimator == v1::ESTIMATOR_UNSPECIFIED) {
    PrintError("--method " + f.method + ": expected optimal, paper, robust or auto");
    return kExitInvalidArgument;
  }

  if (f.job_id.size() > kMaxJobIdLength) {
    PrintError("--job-id is longer than " + std::to_string(kMaxJobIdLength) + " characters");
    return kExitInvalidArgument;
  }

  client::Client client(Connection(global));
  const std::string session = SessionName(f.cell, f.session);
  const std::string cell = StartsWith(session, "cells/")
                               ? session.substr(0, session.find("/sessions/"))
                               : CellName(f.cell);
  const std::string label = f.label.empty() ? "recalibrate" : f.label;

  // 1. The job id, the base of every request id of this run.
  std::string job_id = f.job_id;
  if (job_id.empty()) {
    auto got = client.GetSession(session);
    if (!got.ok()) return ReportServiceError("recalibrate: get " + session, got.status(), global);
    job_id = DerivedJobId(*got, upper, label, f);
  }

  // 2. Solve: a new CANDIDATE version (a re-run of the job gets the same one).
  v1::SolveSessionRequest solve;
  solve.set_name(session);
  solve.mutable_options()->set_estimator(estimator);
  solve.set_label(label);
  solve.set_request_id(job_id + "-solve");
  auto solved = client.SolveSession(solve);
  if (!solved.ok())
    return ReportServiceError("recalibrate: solve " + session, solved.status(), global);
  const v1::Calibration& calibration = *solved;
  const std::string step_suffix = "-v" + std::to_string(calibration.version());

  // The version active when this one was stored (none is fine: a cell's
  // first calibration).
  std::optional<v1::Calibration> active;
  {
    v1::GetCalibrationRequest at;
    at.set_name(cell + "/calibrations/active");
    *at.mutable_active_time() = calibration.create_time();
    auto got = client.GetCalibration(at);
    if (got.ok()) {
      active = *got;
    } else if (got.status().code() != handclasp::StatusCode::kNotFound) {
      return ReportServiceError("recalibrate: get the calibration of " + cell + " active when " +
                                    calibration.name() + " was stored",
                                got.status(), global);
    }
  }

  // 3. Drift against the active calibration.
  std::optional<v1::CompareCalibrationsResponse> drift;
  if (active) {
    v1::CompareCalibrationsRequest compare;
    compare.set_name_a(active->name());
    compare.set_name_b(calibration.name());
    auto compared = client.CompareCalibrations(compare);
    if (!compared.ok()) {
      return ReportServiceError("recalibrate: compare " + calibration.name() + " with " +
                                    active->name() + " (" + calibration.name() +
                                    " stays CANDIDATE)",
                                compared.status(), global);
    }
    drift = *compared;
  }

  // 4. The limits.
  std::vector<Limit> limits;
  auto add = [&](const std::optional<double>& threshold, const char* flag, const char* what,
                 const char* unit, std::optional<double> value, bool missing_ok,
                 const std::string& note) {
    if (!threshold) return;
    Limit l;
    l.flag = flag;
    l.what = what;
    l.unit = unit;
    l.threshold = *threshold;
    l.value = value;
    if (value) {
      l.ok = *value <= *threshold;
      l.exceeded_2x = *value > 2.0 * *threshold;
    } else {
      l.ok = missing_ok;
      l.note = note;
    }
    limits.push_back(l);
  };
  add(max_rms_mm, "--max-rms-mm", "rms residual", "mm", calibration.rms_mm(), false, "");
  std::optional<double> ci;
  if (calibration.has_uncertainty() && calibration.uncertainty().translation_ci95_mm_size() > 0) {
    const auto& c = calibration.uncertainty().translation_ci95_mm();
    ci = *std::max_element(c.begin(), c.end());
  }
  add(max_ci_mm, "--max-ci-mm", "translation ci95", "mm", ci, false, "not computed by the server");
  add(max_drift_mm, "--max-drift-mm", "translation drift", "mm",
      drift ? std::optional<double>(drift->translation_distance_mm()) : std::nullopt, true,
      "not applicable (no active calibration)");
  add(max_drift_deg, "--max-drift-deg", "rotation drift", "deg",
      drift ? std::optional<double>(drift->delta_rotation_deg()) : std::nullopt, true,
      "not applicable (no active calibration)");

  std::vector<const Limit*> failed;
  bool reject = false;
  for (const auto& l : limits) {
    if (l.ok) continue;
    failed.push_back(&l);
    reject = reject || l.exceeded_2x;
  }

  // 5. Act on the verdict.
  std::string verdict, reason;
  v1::CalibrationState state = calibration.state();
  int exit_code = kExitOk;
  if (failed.empty()) {
    verdict = "WITHIN_LIMITS";
    if (f.activate) {
      reason = "recalibrate: every limit holds";
      for (const auto& l : limits) reason += "; " + Describe(l);
      auto activated = client.ActivateCalibration(calibration.name(), reason,
                                                  job_id + "-activate" + step_suffix);
      if (!activated.ok()) {
        return ReportServiceError("recalibrate: activate " + calibration.name(), activated.status(),
                                  global);
      }
      state = activated->state();
      verdict = "ACTIVATED";
    }
  } else {
    exit_code = kExitLimitFailed;
    verdict = "CANDIDATE";
    reason = "recalibrate: failed limits: ";
    for (size_t i = 0; i < failed.size(); ++i) {
      reason += (i > 0 ? "; " : "") + Describe(*failed[i]);
    }
    if (reject) {
      auto rejected =
          client.RejectCalibration(calibration.name(), reason, job_id + "-reject" + step_suffix);
      if (!rejected.ok()) {
        return ReportServiceError("recalibrate: reject " + calibration.name(), rejected.status(),
                                  global);
      }
      state = rejected->state();
      verdict = "REJECTED";
    }
    for (const Limit* l : failed) std::cerr << "handclasp: limit failed: " << Describe(*l) << "\n";
  }

  // 6. Report.
  nlohmann::json limit_json = nlohmann::json::array();
  nlohmann::json failed_json = nlohmann::json::array();
  std::vector<std::vector<std::string>> rows;
  for (const auto& l : limits) {
    limit_json.push_back({{"flag", l.flag},
                          {"name", l.what},
                          {"value", l.value ? nlohmann::json(*l.value) : nlohmann::json()},
                          {"threshold", l.threshold},
                          {"unit", l.unit},
                          {"ok", l.ok},
                          {"exceeded_2x", l.exceeded_2x},
                          {"note", l.note}});
    if (!l.ok) failed_json.push_back(l.flag);
    rows.push_back({l.flag, l.value ? Fixed(*l.value, 4) : "-", Number(l.threshold), l.unit,
                    l.ok ? "ok" : (l.exceeded_2x ? "FAILED (> 2x)" : "FAILED"), l.note});
  }
  nlohmann::json json = {
      {"verdict", verdict},
      {"exit_code", exit_code},
      {"job_id", job_id},
      {"calibration", calibration.name()},
      {"version", calibration.version()},
      {"state", StateName(state)},
      {"active_before", active ? nlohmann::json(active->version()) : nlohmann::json()},
      {"activated", verdict == "ACTIVATED"},
      {"limits", limit_json},
      {"failed", failed_json},
      {"reason", reason},
      {"rms_mm", calibration.rms_mm()},
      {"points_used", calibration.points_used()}};
  std::string table = "recalibrate " + session + ": " + calibration.name() + " is " +
                      StateName(state) + " (verdict " + verdict + ")\n";
  table += active ? "compared with " + active->name() + ", active when it was stored\n"
                  : std::string("no active calibration to compare with\n");
  table += "job id " + job_id + "\n";
  if (!limits.empty()) {
    table += "\n" + FormatTable({"limit", "value", "threshold", "unit", "result", "note"}, rows,
                                {false, true, true, false, false, false});
  } else {
    table += "no limits given\n";
  }
  if (int code = Emit(global, json, table); code != kExitOk) return code;
  return exit_code;
}

}  // namespace

void AddRecalibrateCommand(CLI::App& app, GlobalOptions& global, int& exit_code) {
  auto f = std::make_shared<RecalibrateFlags>();
  CLI::App* command = NewCommand(
      app, "recalibrate",
      "Solve a session, compare the result with the active calibration and activate it only "
      "when every limit holds and --activate is given; otherwise leave it CANDIDATE, or REJECTED "
      "when a limit is exceeded by more than 2x. Exit 0: activated or within limits; 10: a limit "
      "failed (one line each on stderr); otherwise as every command. Drift limits hold when the "
      "cell has no active calibration.");
  command->add_option("--cell", f->cell, "cell id")->required();
  command->add_option("--session", f->session, "session id or name")->required();
  command->add_option("--method", f->method, "estimator: optimal|paper|robust|auto")
      ->capture_default_str();
  command->add_option("--label", f->label, "label of the new version (default \"recalibrate\")");
  f->rms_option =
      command->add_option("--max-rms-mm", f->max_rms_mm, "limit on the rms residual, mm");
  f->ci_option = command->add_option("--max-ci-mm", f->max_ci_mm,
                                     "limit on the largest translation 95% half-width, mm");
  f->drift_mm_option =
      command->add_option("--max-drift-mm", f->max_drift_mm,
                          "limit on the translation change from the active calibration, mm");
  f->drift_deg_option =
      command->add_option("--max-drift-deg", f->max_drift_deg,
                          "limit on the rotation change from the active calibration, deg");
  command->add_flag("--activate", f->activate, "activate the new version when every limit holds");
  command->add_option("--job-id", f->job_id,
                      "the job's id (at most 96 characters): a re-run with the same id after a "
                      "lost answer or a crash stores no second version and no second activation "
                      "(default: derived from the session's points, the method, label and "
                      "limits)");
  command->callback([f, &global, &exit_code] { exit_code = RunRecalibrate(*f, global); });
}

}  // namespace handclasp::cli
