// `handclasp bundle export` and `handclasp solve --bundle` (bundle_commands.h).
#include "client/cli/bundle_commands.h"

#include <ceres/version.h>
#include <google/protobuf/util/json_util.h>
#include <openssl/evp.h>

#include <Eigen/Core>
#include <array>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "client/cli/service_status.h"
#include "client/cli/service_util.h"
#include "core/estimator.h"
#include "core/model.h"
#include "core/rotation.h"
#include "core/tool_fit.h"

#ifndef HANDCLASP_VERSION
#define HANDCLASP_VERSION "unknown"
#endif

namespace handclasp::cli {
namespace {

// Point.robot1_pose (k = 0) or robot2_pose as a core pose; none when not given.
std::optional<Pose> PoseOf(const v1::Point& point, int k) {
  const bool has = k == 0 ? point.has_robot1_pose() : point.has_robot2_pose();
  if (!has) return std::nullopt;
  const v1::Pose& p = k == 0 ? point.robot1_pose() : point.robot2_pose();
  const auto& q = p.orientation_wxyz();
  Pose pose;
  pose.position_mm = Eigen::Vector3d(p.position_mm().x(), p.position_mm().y(), p.position_mm().z());
  pose.rotation = MatrixFromQuaternionWxyz(Eigen::Vector4d(q.w(), q.x(), q.y(), q.z()));
  return pose;
}

constexpr int kBundleFormat = 1;

nlohmann::json Program() {
  return {
      {"name", "handclasp"},
      {"version", HANDCLASP_VERSION},
      {"ceres", CERES_VERSION_STRING},
      {"eigen", std::to_string(EIGEN_WORLD_VERSION) + "." + std::to_string(EIGEN_MAJOR_VERSION) +
                    "." + std::to_string(EIGEN_MINOR_VERSION)},
      {"compiler", __VERSION__}};
}

// Proto JSON with proto field names; doubles are written so that they read
// back to the same bits.
nlohmann::json ProtoJson(const google::protobuf::Message& message) {
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  std::string text;
  if (!google::protobuf::util::MessageToJsonString(message, &text, options).ok()) return {};
  return nlohmann::json::parse(text, nullptr, false);
}

Status FromJson(const nlohmann::json& j, const std::string& key, google::protobuf::Message* out) {
  if (!j.contains(key) || !j[key].is_object()) {
    return InvalidArgumentError("the bundle has no object '" + key + "'");
  }
  const auto s = google::protobuf::util::JsonStringToMessage(j[key].dump(), out);
  if (!s.ok()) {
    return InvalidArgumentError("the bundle's '" + key + "': " + std::string(s.message()));
  }
  return OkStatus();
}

std::string Sha256Hex(const std::string& data) {
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int length = 0;
  EVP_Digest(data.data(), data.size(), digest, &length, EVP_sha256(), nullptr);
  static const char* const kHex = "0123456789abcdef";
  std::string hex;
  for (unsigned int i = 0; i < length; ++i) {
    hex += kHex[digest[i] >> 4];
    hex += kHex[digest[i] & 15];
  }
  return hex;
}

// PointSet.sha256 as handclasp.proto defines it: per point its name and its
// six coordinates printed %.17g, each followed by a newline.
std::string PointSetSha256(const std::vector<const v1::Point*>& points) {
  std::string content;
  char buf[64];
  for (const v1::Point* p : points) {
    content += p->name() + "\n";
    for (double v : {p->b1_p_mm().x(), p->b1_p_mm().y(), p->b1_p_mm().z(), p->b2_p_mm().x(),
                     p->b2_p_mm().y(), p->b2_p_mm().z()}) {
      std::snprintf(buf, sizeof(buf), "%.17g\n", v);
      content += buf;
    }
  }
  return Sha256Hex(content);
}

EstimatorKind RequestedKind(v1::Estimator e) {
  switch (e) {
    case v1::PAPER:
      return EstimatorKind::kPaper;
    case v1::ROBUST:
      return EstimatorKind::kRobust;
    case v1::AUTO:
      return EstimatorKind::kAuto;
    default:
      return EstimatorKind::kOptimal;  // UNSPECIFIED is OPTIMAL, as on the server
  }
}

struct BundleFlags {
  std::string cell, output;
  int64_t version = 0;
};

int RunBundleExport(const BundleFlags& f, const GlobalOptions& global) {
  if (f.version < 1) {
    PrintError("--version: give a version number 1, 2, ...");
    return kExitInvalidArgument;
  }
  client::Client client(Connection(global));
  const std::string name = CalibrationName(f.cell, std::to_string(f.version));
  v1::GetCalibrationRequest get;
  get.set_name(name);
  auto calibration = client.GetCalibration(get);
  if (!calibration.ok())
    return ReportServiceError("bundle export " + name, calibration.status(), global);
  auto cell = client.GetCell(CellName(f.cell));
  if (!cell.ok()) return ReportServiceError("bundle export " + name, cell.status(), global);
  nlohmann::json bundle = {{"bundle_format", kBundleFormat},
                           {"program", Program()},
                           {"cell", ProtoJson(*cell)},
                           {"calibration", ProtoJson(*calibration)}};
  nlohmann::json points = nlohmann::json::array();
  if (!calibration->session().empty()) {
    auto session = client.GetSession(calibration->session());
    if (!session.ok()) return ReportServiceError("bundle export " + name, session.status(), global);
    bundle["session"] = ProtoJson(*session);
    std::string token;
    do {
      v1::ListPointsRequest list;
      list.set_parent(calibration->session());
      list.set_page_size(1000);
      list.set_page_token(token);
      auto page = client.ListPoints(list);
      if (!page.ok()) return ReportServiceError("bundle export " + name, page.status(), global);
      for (const v1::Point& p : page->points()) points.push_back(ProtoJson(p));
      token = page->next_page_token();
    } while (!token.empty());
  }
  bundle["points"] = points;
  const std::string tmp = f.output + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << bundle.dump(1, ' ', false, nlohmann::json::error_handler_t::replace) << "\n";
    out.close();
    if (!out) {
      PrintError("-o " + f.output + ": cannot write the bundle");
      return kExitOther;
    }
  }
  if (std::rename(tmp.c_str(), f.output.c_str()) != 0) {
    PrintError("-o " + f.output + ": cannot write the bundle");
    return kExitOther;
  }
  const nlohmann::json summary = {{"bundle", f.output},
                                  {"calibration", calibration->name()},
                                  {"points", points.size()},
                                  {"point_set_sha256", calibration->point_set().sha256()}};
  return Emit(global, summary,
              "wrote " + f.output + ": " + calibration->name() + ", " +
                  std::to_string(points.size()) + " points, point set sha256 " +
                  calibration->point_set().sha256() + "\n");
}

}  // namespace

int RunBundleReplay(const std::string& path, const GlobalOptions& global) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    PrintError("--bundle " + path + ": cannot read the file");
    return kExitInvalidArgument;
  }
  std::stringstream text;
  text << in.rdbuf();
  const nlohmann::json bundle = nlohmann::json::parse(text.str(), nullptr, false);
  if (bundle.is_discarded() || !bundle.is_object() || !bundle.contains("bundle_format")) {
    PrintError("--bundle " + path + ": not a handclasp bundle (no JSON object with bundle_format)");
    return kExitInvalidArgument;
  }
  if (bundle["bundle_format"] != kBundleFormat) {
    PrintError("--bundle " + path + ": bundle_format " + bundle["bundle_format"].dump() +
               " is not one this handclasp reads (" + std::to_string(kBundleFormat) + ")");
    return kExitInvalidArgument;
  }
  v1::Calibration stored;
  v1::Session session;
  Status s = FromJson(bundle, "calibration", &stored);
  if (s.ok()) s = FromJson(bundle, "session", &session);
  if (!s.ok()) {
    PrintError("--bundle " + path + ": " + s.message());
    return kExitInvalidArgument;
  }
  std::vector<v1::Point> points;
  if (bundle.contains("points") && bundle["points"].is_array()) {
    for (size_t i = 0; i < bundle["points"].size(); ++i) {
      v1::Point p;
      const auto ps = google::protobuf::util::JsonStringToMessage(bundle["points"][i].dump(), &p);
      if (!ps.ok()) {
        PrintError("--bundle " + path + ": points[" + std::to_string(i) +
                   "]: " + std::string(ps.message()));
        return kExitInvalidArgument;
      }
      points.push_back(std::move(p));
    }
  }
  // The point set, in the stored order, and its hash.
  std::map<std::string, const v1::Point*> by_name;
  for (const v1::Point& p : points) by_name[p.name()] = &p;
  std::vector<const v1::Point*> used;
  for (const std::string& name : stored.point_set().points()) {
    const auto it = by_name.find(name);
    if (it == by_name.end()) {
      PrintError("--bundle " + path + ": the point set names " + name +
                 ", which the bundle does not hold");
      return kExitInvalidArgument;
    }
    used.push_back(it->second);
  }
  const std::string sha256 = PointSetSha256(used);
  if (sha256 != stored.point_set().sha256()) {
    PrintError("--bundle " + path + ": the bundled points hash to " + sha256 +
               ", not to the calibration's point_set.sha256 " + stored.point_set().sha256() +
               ": the points were changed");
    return kExitInvalidArgument;
  }
  // The server's input: the session's mounts with the tilt override, the
  // requested estimator and the options.
  const v1::SolveOptions& options = stored.options();
  std::optional<double> tilt;
  if (options.has_tilt_deg_override()) tilt = options.tilt_deg_override();
  auto model = ParseModel(session.robot1_mount() + ":" + session.robot2_mount(), tilt);
  if (!model.ok()) {
    PrintError("--bundle " + path + ": the session's mounts: " + model.status().message());
    return kExitInvalidArgument;
  }
  PointPairs pairs;
  for (const v1::Point* p : used) {
    PointPair pair;
    pair.b1_p_mm = Eigen::Vector3d(p->b1_p_mm().x(), p->b1_p_mm().y(), p->b1_p_mm().z());
    pair.b2_p_mm = Eigen::Vector3d(p->b2_p_mm().x(), p->b2_p_mm().y(), p->b2_p_mm().z());
    pairs.push_back(pair);
  }
  Problem problem{pairs, *model, {}};
  if (options.prior_sigma_mm() > 0) problem.options.sigma_mm = options.prior_sigma_mm();
  if (options.has_tilt_sigma_deg()) problem.options.tilt_sigma_deg = options.tilt_sigma_deg();
  // Tool offsets estimated with it: the same joint problem from the bundled poses.
  const std::array<bool, 2> estimate = {options.robot1_tool().estimate(),
                                        options.robot2_tool().estimate()};
  std::optional<ToolProblem> tools;
  if (estimate[0] || estimate[1]) {
    std::array<std::vector<std::optional<Pose>>, 2> flange;
    for (const v1::Point* p : used) {
      flange[0].push_back(PoseOf(*p, 0));
      flange[1].push_back(PoseOf(*p, 1));
    }
    auto joint = ToolProblemFromTips(pairs, flange, estimate);
    if (!joint.ok()) {
      PrintError("--bundle " + path + ": " + used[joint.status().row()]->name() + ": " +
                 joint.status().message() + ", which the stored solve estimated");
      return kExitInvalidArgument;
    }
    tools = std::move(*joint);
    tools->model = *model;
    tools->options = problem.options;
    const double sigma[2] = {options.robot1_tool().prior_sigma_mm(),
                             options.robot2_tool().prior_sigma_mm()};
    for (int k = 0; k < 2; ++k) {
      if (sigma[k] > 0) tools->tools[k].prior_sigma_mm = sigma[k];
    }
  }
  auto solution = tools ? SolveWithTools(*tools, RequestedKind(options.estimator()))
                        : Solve(problem, RequestedKind(options.estimator()));
  if (!solution.ok()) {
    PrintError("replaying " + stored.name() + ": the solve failed: " + solution.status().message());
    return kExitOther;
  }

  // Compare with the stored result.
  const auto& m = stored.b1_r_b2().matrix_row_major();
  if (m.size() != 9) {
    PrintError("--bundle " + path + ": the calibration has no rotation matrix");
    return kExitInvalidArgument;
  }
  const double stored_t_mm[3] = {stored.b1_t_b2_mm().x(), stored.b1_t_b2_mm().y(),
                                 stored.b1_t_b2_mm().z()};
  bool identical = true;
  double max_rotation_diff = 0.0, max_translation_diff_mm = 0.0;
  for (int i = 0; i < 9; ++i) {
    const double replayed = solution->b1_R_b2(i / 3, i % 3);
    identical = identical && replayed == m[i];
    max_rotation_diff = std::max(max_rotation_diff, std::abs(replayed - m[i]));
  }
  for (int i = 0; i < 3; ++i) {
    identical = identical && solution->b1_t_b2_mm(i) == stored_t_mm[i];
    max_translation_diff_mm =
        std::max(max_translation_diff_mm, std::abs(solution->b1_t_b2_mm(i) - stored_t_mm[i]));
  }
  const std::string stored_estimator(EstimatorName(RequestedKind(stored.estimator())));
  const bool same_estimator = RequestedKind(stored.estimator()) == solution->estimator;
  const bool within = same_estimator && max_rotation_diff <= kReplayTolerance &&
                      max_translation_diff_mm <= kReplayTolerance_mm;
  const std::string verdict = identical && same_estimator ? "bit for bit"
                              : within                    ? "within tolerance"
                                                          : "does not reproduce";
  const nlohmann::json program = bundle.contains("program") ? bundle["program"] : nlohmann::json();
  nlohmann::json json = {{"calibration", stored.name()},
                         {"result", verdict},
                         {"reproduced", identical || within},
                         {"bit_for_bit", identical && same_estimator},
                         {"max_rotation_difference", max_rotation_diff},
                         {"max_translation_difference_mm", max_translation_diff_mm},
                         {"estimator_stored", stored_estimator},
                         {"estimator_replayed", std::string(EstimatorName(solution->estimator))},
                         {"point_set_sha256", sha256},
                         {"points_used", used.size()},
                         {"bundle_program", program},
                         {"program", Program()}};
  std::string table = "replay of " + stored.name() + " from " + path + ": " + verdict + "\n";
  table += "  points used " + std::to_string(used.size()) + ", point set sha256 " + sha256 +
           " (matches)\n";
  table += "  estimator stored " + stored_estimator + ", replayed " +
           std::string(EstimatorName(solution->estimator)) + "\n";
  char diff[160];
  std::snprintf(
      diff, sizeof(diff),
      "  largest difference: rotation %.3g, translation %.3g mm (tolerance %.0e, %.0e mm)\n",
      max_rotation_diff, max_translation_diff_mm, kReplayTolerance, kReplayTolerance_mm);
  table += diff;
  if (program.is_object() && program != Program()) {
    table += "  note: written by " + program.dump() + ", replayed by " + Program().dump() + "\n";
  }
  const int emitted = Emit(global, json, table);
  if (emitted != kExitOk) return emitted;
  if (!(identical || within)) {
    PrintError(stored.name() + " does not reproduce from its bundle: " + verdict);
    return kExitOther;
  }
  return kExitOk;
}

void AddBundleCommand(CLI::App& app, GlobalOptions& global, int& exit_code) {
  CLI::App* bundle = NewCommand(
      app, "bundle",
      "Replayable bundles: everything needed to reproduce a calibration offline (replay with "
      "solve --bundle FILE)");
  bundle->require_subcommand(1);
  auto f = std::make_shared<BundleFlags>();
  CLI::App* command =
      NewCommand(*bundle, "export",
                 "Write a calibration with its points (raw poses, exclusions), model, estimator, "
                 "options, result, hashes and the program's versions to a JSON file");
  command->add_option("--cell", f->cell, "cell id")->required();
  command->add_option("--version", f->version, "version number 1, 2, ...")->required();
  command->add_option("-o,--output", f->output, "the bundle file to write (FILE.json)")->required();
  command->callback([f, &global, &exit_code] { exit_code = RunBundleExport(*f, global); });
}

}  // namespace handclasp::cli
