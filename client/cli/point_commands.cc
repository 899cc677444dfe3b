// `handclasp point add|import|list|exclude`: the handclasp points of a
// session. A point add / import the server cannot take now is spooled
// (spool.h); an import sends batches of 1000 points under request ids derived
// from the file's points, so that importing the same points again stores
// nothing new.
#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "client/cli/commands.h"
#include "client/cli/exit_codes.h"
#include "client/cli/point_pose_input.h"
#include "client/cli/service_commands.h"
#include "client/cli/service_json.h"
#include "client/cli/service_status.h"
#include "client/cli/service_util.h"
#include "client/cli/spool.h"

namespace handclasp::cli {
namespace {

std::string PointTable(const std::vector<v1::Point>& points) {
  std::vector<std::vector<std::string>> rows;
  rows.reserve(points.size());
  for (const auto& p : points) {
    rows.push_back({LastSegment(p.name()), Xyz(p.b1_p_mm()), Xyz(p.b2_p_mm()),
                    p.excluded() ? "yes: " + p.exclude_reason() : "no", LocalTime(p.create_time()),
                    p.name()});
  }
  return FormatTable({"point", "p1 x, y, z (mm)", "p2 x, y, z (mm)", "excluded", "created", "name"},
                     rows, {true, true, true, false, false, false});
}

struct PointFlags {
  std::string cell, session, point, p1, p2, request_id, file, reason, source;
  PointPoseFlags poses;  // --pose1/--convention1/--tool1, ... (pose_input.h)
};

int RunPointAdd(const PointFlags& f, const GlobalOptions& global) {
  v1::AddPointsRequest request;
  request.set_parent(SessionName(f.cell, f.session));
  v1::Point* point = request.add_points();
  if (int code = FillPointPositions(f.p1, f.p2, f.poses, request.parent(), global, point);
      code != kExitOk) {
    return code;
  }
  request.set_request_id(f.request_id.empty() ? client::Client::NewRequestId() : f.request_id);
  request.set_source(f.source);
  client::Client client(Connection(global));
  auto added = client.AddPoints(request);
  if (!added.ok() && ShouldSpool(global, added.status())) {
    std::string path, error;
    if (!SpoolAppend(global.spool, request, &path, &error)) {
      PrintError("cannot spool the point: " + error);
      return ReportServiceError("point add to " + request.parent(), added.status(), global);
    }
    std::cerr << "handclasp: server unreachable (" << added.status().message()
              << "); the point is spooled in " << path << " and will be sent later" << std::endl;
    return Emit(global,
                {{"spooled", true},
                 {"spool_file", path},
                 {"request_id", request.request_id()},
                 {"session", request.parent()},
                 {"error", added.status().message()}},
                "spooled (server unreachable): request id " + request.request_id() + " in " + path +
                    "; sent by the next command or `handclasp spool flush`\n");
  }
  if (!added.ok())
    return ReportServiceError("point add to " + request.parent(), added.status(), global);
  nlohmann::json j = added->points_size() > 0 ? PointToJson(added->points(0)) : nlohmann::json{};
  j["replayed"] = added->replayed();
  std::vector<v1::Point> points(added->points().begin(), added->points().end());
  return Emit(global, j,
              std::string(added->replayed() ? "already stored (request id " + request.request_id() +
                                                  " seen before)\n\n"
                                            : "added\n\n") +
                  PointTable(points));
}

// The rest of an import the server could not take: spooled, batch by batch.
int SpoolImport(const PointFlags& f, const GlobalOptions& global, const PosePointsFile& file,
                const std::string& base_id, size_t batches, size_t stored,
                const std::vector<v1::AddPointsRequest>& spool, const Status& reason) {
  const std::string parent = SessionName(f.cell, f.session);
  size_t spooled_points = 0;
  for (size_t i = 0; i < spool.size(); ++i) {
    std::string path, error;
    if (!SpoolAppend(global.spool, spool[i], &path, &error)) {
      PrintError("cannot spool the import: " + error + "; " + std::to_string(i) + " of " +
                 std::to_string(spool.size()) + " batches spooled");
      return ReportServiceError("point import " + file.source + " into " + parent, reason, global);
    }
    spooled_points += static_cast<size_t>(spool[i].points_size());
  }
  std::cerr << "handclasp: server unreachable (" << reason.message() << "); " << spool.size()
            << " of " << batches << " batch(es) (" << spooled_points << " points) spooled in "
            << global.spool << " and will be sent later" << std::endl;
  nlohmann::json j = {{"file", file.source},
                      {"session", parent},
                      {"request_id", base_id},
                      {"batches", batches},
                      {"spooled", true},
                      {"spooled_batches", spool.size()},
                      {"spooled_points", spooled_points},
                      {"sent_points", stored},
                      {"error", reason.message()}};
  return Emit(global, j,
              "spooled (server unreachable): " + std::to_string(spooled_points) + " points of " +
                  file.source + " for " + parent + " in " + std::to_string(spool.size()) +
                  " batch(es) in " + global.spool +
                  "; sent by the next command or `handclasp spool flush`\n");
}

constexpr size_t kBatch = 1000;  // points per AddPoints of an import

// The request ids derive from the file's points (not its name or comments),
// so importing the same points again is a replay that stores nothing.
std::string ImportRequestId(const PosePointsFile& file) {
  std::string content;
  for (const auto& p : file.points) {
    char line[256];
    std::snprintf(line, sizeof(line), "%.17g,%.17g,%.17g,%.17g,%.17g,%.17g\n", p.b1_p_mm.x(),
                  p.b1_p_mm.y(), p.b1_p_mm.z(), p.b2_p_mm.x(), p.b2_p_mm.y(), p.b2_p_mm.z());
    content += line;
  }
  content += PoseHashText(file);  // "" for a file without poses
  return "import-" + ContentHash(content);
}

// Batch b (0-based) of `batches`: its points, poses and request id.
v1::AddPointsRequest ImportBatch(const PointFlags& f, const PosePointsFile& file,
                                 const std::string& parent, const std::string& base_id, size_t b,
                                 size_t batches) {
  v1::AddPointsRequest request;
  request.set_parent(parent);
  request.set_request_id(batches == 1 ? base_id
                                      : base_id + "-" + std::to_string(b + 1) + "of" +
                                            std::to_string(batches));
  request.set_source(f.source.empty() ? "handclasp point import " + file.source : f.source);
  for (size_t i = b * kBatch; i < std::min(file.points.size(), (b + 1) * kBatch); ++i) {
    v1::Point* point = request.add_points();
    const auto& p = file.points[i];
    point->mutable_b1_p_mm()->set_x(p.b1_p_mm.x());
    point->mutable_b1_p_mm()->set_y(p.b1_p_mm.y());
    point->mutable_b1_p_mm()->set_z(p.b1_p_mm.z());
    point->mutable_b2_p_mm()->set_x(p.b2_p_mm.x());
    point->mutable_b2_p_mm()->set_y(p.b2_p_mm.y());
    point->mutable_b2_p_mm()->set_z(p.b2_p_mm.z());
    SetImportPoses(file, i, point);
  }
  return request;
}

int RunPointImport(const PointFlags& f, const GlobalOptions& global) {
  PosePointsFile pose_file;  // p1_*/p2_* and/or pose columns (pose_input.h)
  if (int code =
          LoadImportFile(f.file, f.poses, SessionName(f.cell, f.session), global, &pose_file);
      code != kExitOk) {
    return code;
  }
  const PosePointsFile* file = &pose_file;
  if (file->points.empty()) {
    PrintError(f.file + ": no points to import");
    return kExitInvalidArgument;
  }
  const std::string base_id = ImportRequestId(*file);
  const size_t batches = (file->points.size() + kBatch - 1) / kBatch;

  client::Client client(Connection(global));
  const std::string parent = SessionName(f.cell, f.session);
  std::vector<v1::Point> stored;
  size_t replayed_points = 0;
  size_t replayed_batches = 0;
  ProgressBar progress(batches, "batches", ProgressBar::ShouldShow(batches));
  std::vector<v1::AddPointsRequest> spool;  // batches b.. when the server is unreachable
  Status spool_reason;
  for (size_t b = 0; b < batches; ++b) {
    progress.Update(b);
    v1::AddPointsRequest request = ImportBatch(f, *file, parent, base_id, b, batches);
    if (!spool.empty()) {  // the server was unreachable: spool the rest too
      spool.push_back(std::move(request));
      continue;
    }
    auto added = client.AddPoints(request);
    if (!added.ok() && ShouldSpool(global, added.status())) {
      spool_reason = added.status();
      spool.push_back(std::move(request));
      continue;
    }
    if (!added.ok()) {
      progress.Finish();
      std::string what = "point import " + file->source + " into " + parent;
      if (batches > 1) {
        what += " (batch " + std::to_string(b + 1) + " of " + std::to_string(batches) + "; " +
                std::to_string(b) + " stored; run the import again to finish)";
      }
      return ReportServiceError(what, added.status(), global);
    }
    if (added->replayed()) {
      ++replayed_batches;
      replayed_points += static_cast<size_t>(added->points_size());
    }
    stored.insert(stored.end(), added->points().begin(), added->points().end());
  }
  progress.Finish();
  if (!spool.empty())
    return SpoolImport(f, global, *file, base_id, batches, stored.size(), spool, spool_reason);
  nlohmann::json list = nlohmann::json::array();
  for (const auto& p : stored) list.push_back(PointToJson(p));
  nlohmann::json j = {{"file", file->source},
                      {"session", parent},
                      {"request_id", base_id},
                      {"batches", batches},
                      {"points", list},
                      {"new_points", stored.size() - replayed_points},
                      {"replayed_points", replayed_points},
                      {"replayed", replayed_batches == batches}};
  const std::string summary =
      "imported " + std::to_string(stored.size()) + " points from " + file->source + " into " +
      parent + ": " + std::to_string(stored.size() - replayed_points) + " new, " +
      std::to_string(replayed_points) + " already stored by an earlier import\n\n";
  return Emit(global, j, summary + PointTable(stored));
}

int RunPointList(const PointFlags& f, const GlobalOptions& global) {
  client::Client client(Connection(global));
  std::vector<v1::Point> points;
  v1::ListPointsRequest request;
  request.set_parent(SessionName(f.cell, f.session));
  request.set_page_size(1000);
  do {
    auto page = client.ListPoints(request);
    if (!page.ok())
      return ReportServiceError("point list " + request.parent(), page.status(), global);
    points.insert(points.end(), page->points().begin(), page->points().end());
    request.set_page_token(page->next_page_token());
  } while (!request.page_token().empty());
  nlohmann::json list = nlohmann::json::array();
  for (const auto& p : points) list.push_back(PointToJson(p));
  return Emit(global, {{"points", list}}, PointTable(points));
}

int RunPointExclude(const PointFlags& f, const GlobalOptions& global) {
  std::string name = f.point;
  if (!StartsWith(name, "cells/")) {
    if (f.cell.empty() || f.session.empty()) {
      PrintError("--point " + f.point +
                 ": give the full name cells/C/sessions/S/points/P, or --cell and --session");
      return kExitInvalidArgument;
    }
    name = SessionName(f.cell, f.session) + "/points/" + f.point;
  }
  client::Client client(Connection(global));
  auto point = client.ExcludePoint(name, f.reason, f.request_id);
  if (!point.ok()) return ReportServiceError("point exclude " + name, point.status(), global);
  return Emit(global, PointToJson(*point),
              "excluded " + point->name() + "\n\n" + PointTable({*point}));
}

}  // namespace

void AddPointCommands(CLI::App& app, GlobalOptions& global, int& exit_code) {
  auto f = std::make_shared<PointFlags>();
  CLI::App* point =
      NewCommand(app, "point", "Handclasp points of a session: add, import, list, exclude.");
  point->require_subcommand(1);

  CLI::App* add = NewCommand(*point, "add", "Add one handclasp point (exactly once).");
  add->add_option("--cell", f->cell, "cell id")->required();
  add->add_option("--session", f->session, "session id or name")->required();
  add->add_option("--p1", f->p1, "tool tip in robot 1's base frame, X,Y,Z mm (or --pose1)");
  add->add_option("--p2", f->p2,
                  "the same position in robot 2's base frame, X,Y,Z mm (or --pose2)");
  AddPointPoseOptions(add, &f->poses);
  AddRequestIdOption(add, &f->request_id);
  add->add_option("--source", f->source, "where the point comes from (default: peer address)");
  add->callback([f, &global, &exit_code] { exit_code = RunPointAdd(*f, global); });

  CLI::App* import = NewCommand(
      *point, "import",
      "Import the points of a CSV (the format of `handclasp solve --points`). Importing the same "
      "points again stores nothing new.");
  import->add_option("--cell", f->cell, "cell id")->required();
  import->add_option("--session", f->session, "session id or name")->required();
  import
      ->add_option("file", f->file,
                   "CSV with columns p1_x,p1_y,p1_z,p2_x,p2_y,p2_z (mm), or per robot k pose "
                   "columns posek_x,posek_y,posek_z + posek_a,_b,_c (kuka) | posek_w,_p,_r "
                   "(fanuc) | posek_rx,_ry,_rz (yaskawa) | posek_phi,_theta,_psi (zyz) | "
                   "posek_q1.._q4 (abb), conventionk, optional toolk_x,_y,_z (pose_input.h)")
      ->required();
  AddImportPoseOptions(import, &f->poses);
  import->add_option("--source", f->source, "where the points come from");
  import->callback([f, &global, &exit_code] { exit_code = RunPointImport(*f, global);
});

CLI::App* list = NewCommand(*point, "list", "List a session's points in insertion order.");
list->add_option("--cell", f->cell, "cell id")->required();
list->add_option("--session", f->session, "session id or name")->required();
list->callback([f, &global, &exit_code] { exit_code = RunPointList(*f, global); });

CLI::App* exclude =
    NewCommand(*point, "exclude", "Exclude a point from later solves (never deleted).");
exclude
    ->add_option("--point", f->point,
                 "cells/C/sessions/S/points/P, or the point id with --cell and --session")
    ->required();
exclude->add_option("--cell", f->cell, "cell id (with a point id)");
exclude->add_option("--session", f->session, "session id (with a point id)");
exclude->add_option("--reason", f->reason, "why, recorded with the point")->required();
AddRequestIdOption(exclude, &f->request_id);
exclude->callback([f, &global, &exit_code] { exit_code = RunPointExclude(*f, global); });
}  // namespace handclasp::cli

}  // namespace handclasp::cli
