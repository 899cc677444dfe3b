#include "client/cli/service_commands.h"

#include <google/protobuf/util/time_util.h>
#include <pthread.h>
#include <signal.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <iostream>
#include <memory>
#include <thread>
#include <vector>

#include "client/cli/commands.h"
#include "client/cli/exit_codes.h"
#include "client/cli/point_pose_input.h"
#include "client/cli/service_json.h"
#include "client/cli/service_status.h"
#include "client/cli/service_util.h"
#include "client/cli/spool.h"
#include "client/io/points_csv.h"
#include "client/lib/client.h"

namespace handclasp::cli {

int ExitCodeForGrpc(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::OK:
      return kExitOk;
    case grpc::StatusCode::INVALID_ARGUMENT:
    case grpc::StatusCode::OUT_OF_RANGE:
      return kExitInvalidArgument;
    case grpc::StatusCode::FAILED_PRECONDITION:
      return kExitFailedPrecondition;
    case grpc::StatusCode::NOT_FOUND:
      return kExitNotFound;
    case grpc::StatusCode::UNAVAILABLE:
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return kExitUnavailable;
    case grpc::StatusCode::UNAUTHENTICATED:
    case grpc::StatusCode::PERMISSION_DENIED:
      return kExitPermissionDenied;
    default:
      return kExitOther;
  }
}

namespace {

using google::protobuf::util::TimeUtil;

}  // namespace

int ReportGrpcError(const std::string& what, const grpc::Status& status,
                    const GlobalOptions& global) {
  std::string message = what + ": " + status.error_message() + " (" +
                        client::StatusCodeName(status.error_code()) + ")";
  if (status.error_code() == grpc::StatusCode::UNAVAILABLE) {
    message += "; is handclaspd running at " + global.server +
               "? (--server HOST:PORT or $HANDCLASP_SERVER)";
  } else if (status.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED) {
    message += "; no answer from " + global.server + " within --timeout " +
               std::to_string(global.timeout_s) + " s";
  }
  PrintError(message);
  return ExitCodeForGrpc(status.error_code());
}

namespace {

// ---------------------------------------------------------------------------
// Helpers.

// "X,Y,Z" (mm) -> vector; false when not three finite numbers.
bool ParseXyz(const std::string& text, v1::Vector3* out) {
  double values[3];
  size_t start = 0;
  for (int i = 0; i < 3; ++i) {
    const size_t comma = text.find(',', start);
    if ((i < 2) != (comma != std::string::npos)) return false;
    const std::string part =
        text.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
    if (part.empty()) return false;
    char* end = nullptr;
    errno = 0;
    values[i] = std::strtod(part.c_str(), &end);
    while (end != nullptr && (*end == ' ' || *end == '\t')) ++end;
    if (end == part.c_str() || *end != '\0' || errno == ERANGE || !std::isfinite(values[i])) {
      return false;
    }
    start = comma + 1;
  }
  out->set_x(values[0]);
  out->set_y(values[1]);
  out->set_z(values[2]);
  return true;
}

bool ParseTime(const std::string& text, google::protobuf::Timestamp* out) {
  return TimeUtil::FromString(text, out);
}

std::string Fixed(double value, int decimals) {
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), "%.*f", decimals, value);
  std::string s = buffer;
  if (s[0] == '-' && s.find_first_not_of("-0.") == std::string::npos) s.erase(0, 1);
  return s;
}

std::string Xyz(const v1::Vector3& v, int decimals = 3) {
  return Fixed(v.x(), decimals) + ", " + Fixed(v.y(), decimals) + ", " + Fixed(v.z(), decimals);
}

// Two FNV-1a 64-bit hashes with different offsets: 32 hex digits. Used for
// content-derived request ids (not a security measure).
std::string ContentHash(const std::string& content) {
  uint64_t h1 = 14695981039346656037ull;
  uint64_t h2 = 0x84222325cbf29ce4ull;
  for (unsigned char c : content) {
    h1 = (h1 ^ c) * 1099511628211ull;
    h2 = (h2 ^ c) * 0x100000001b3ull;
    h2 ^= h2 >> 29;
  }
  char text[40];
  std::snprintf(text, sizeof(text), "%016llx%016llx", static_cast<unsigned long long>(h1),
                static_cast<unsigned long long>(h2));
  return text;
}

const char* SessionStateName(v1::Session::State state) {
  switch (state) {
    case v1::Session::OPEN:
      return "OPEN";
    case v1::Session::CLOSED:
      return "CLOSED";
    default:
      return "";
  }
}

// ---------------------------------------------------------------------------
// Tables.

std::string CellTable(const std::vector<v1::Cell>& cells) {
  std::vector<std::vector<std::string>> rows;
  for (const auto& c : cells) {
    rows.push_back({LastSegment(c.name()), c.robot1().mount(), c.robot2().mount(),
                    c.robot1().model(), c.robot2().model(), LocalTime(c.create_time()),
                    c.created_by()});
  }
  return FormatTable(
      {"cell", "robot 1 mount", "robot 2 mount", "robot 1 model", "robot 2 model", "created", "by"},
      rows);
}

std::string SessionTable(const std::vector<v1::Session>& sessions) {
  std::vector<std::vector<std::string>> rows;
  for (const auto& s : sessions) {
    rows.push_back({LastSegment(s.name()), SessionStateName(s.state()),
                    s.robot1_mount() + ":" + s.robot2_mount(), std::to_string(s.point_count()),
                    std::to_string(s.excluded_count()), LocalTime(s.create_time()), s.opened_by(),
                    s.name()});
  }
  return FormatTable({"session", "state", "mounts", "points", "excluded", "opened", "by", "name"},
                     rows, {true, false, false, true, true, false, false, false});
}

std::string PointTable(const std::vector<v1::Point>& points) {
  std::vector<std::vector<std::string>> rows;
  for (const auto& p : points) {
    rows.push_back({LastSegment(p.name()), Xyz(p.b1_p_mm()), Xyz(p.b2_p_mm()),
                    p.excluded() ? "yes: " + p.exclude_reason() : "no", LocalTime(p.create_time()),
                    p.name()});
  }
  return FormatTable({"point", "p1 x, y, z (mm)", "p2 x, y, z (mm)", "excluded", "created", "name"},
                     rows, {true, true, true, false, false, false});
}

std::string HistoryTable(const std::vector<v1::Calibration>& calibrations) {
  std::vector<std::vector<std::string>> rows;
  for (const auto& c : calibrations) {
    const auto& t = c.b1_t_b2_mm();
    rows.push_back({std::to_string(c.version()), StateName(c.state()), c.model().name(),
                    std::to_string(c.points_used()), Fixed(c.rms_mm(), 3), Xyz(t, 2),
                    LocalTime(c.create_time()), c.author(), c.label()});
  }
  return FormatTable({"version", "state", "model", "points", "rms (mm)", "translation x, y, z (mm)",
                      "created", "author", "label"},
                     rows, {true, false, false, true, true, true, false, false, false});
}

// ---------------------------------------------------------------------------
// cell

struct CellFlags {
  std::string cell, mount1, mount2, model1, model2, name1, name2, display_name, description;
  std::string tool1, tool2;
};

int RunCellCreate(const CellFlags& f, const GlobalOptions& global) {
  v1::Cell cell;
  cell.set_display_name(f.display_name);
  cell.set_description(f.description);
  cell.mutable_robot1()->set_mount(f.mount1);
  cell.mutable_robot2()->set_mount(f.mount2);
  cell.mutable_robot1()->set_model(f.model1);
  cell.mutable_robot2()->set_model(f.model2);
  cell.mutable_robot1()->set_display_name(f.name1);
  cell.mutable_robot2()->set_display_name(f.name2);
  if (!f.tool1.empty() && !ParseXyz(f.tool1, cell.mutable_robot1()->mutable_tool_offset_mm())) {
    PrintError("--tool1 \"" + f.tool1 + "\": expected X,Y,Z in mm (three finite numbers)");
    return kExitInvalidArgument;
  }
  if (!f.tool2.empty() && !ParseXyz(f.tool2, cell.mutable_robot2()->mutable_tool_offset_mm())) {
    PrintError("--tool2 \"" + f.tool2 + "\": expected X,Y,Z in mm (three finite numbers)");
    return kExitInvalidArgument;
  }
  client::Client client(Connection(global));
  const std::string id = StartsWith(f.cell, "cells/") ? f.cell.substr(6) : f.cell;
  auto created = client.CreateCell(id, cell);
  if (!created.ok()) return ReportGrpcError("cell create " + id, created.status(), global);
  return Emit(global, CellToJson(*created),
              "created " + created->name() + "\n\n" + CellTable({*created}));
}

int RunCellGet(const CellFlags& f, const GlobalOptions& global) {
  client::Client client(Connection(global));
  auto cell = client.GetCell(CellName(f.cell));
  if (!cell.ok()) return ReportGrpcError("cell get " + f.cell, cell.status(), global);
  return Emit(global, CellToJson(*cell), CellTable({*cell}));
}

int RunCellList(const GlobalOptions& global) {
  client::Client client(Connection(global));
  std::vector<v1::Cell> cells;
  v1::ListCellsRequest request;
  request.set_page_size(1000);
  do {
    auto page = client.ListCells(request);
    if (!page.ok()) return ReportGrpcError("cell list", page.status(), global);
    cells.insert(cells.end(), page->cells().begin(), page->cells().end());
    request.set_page_token(page->next_page_token());
  } while (!request.page_token().empty());
  nlohmann::json list = nlohmann::json::array();
  for (const auto& c : cells) list.push_back(CellToJson(c));
  return Emit(global, {{"cells", list}}, CellTable(cells));
}

void AddCellCommands(CLI::App& app, GlobalOptions& global, int& exit_code) {
  auto f = std::make_shared<CellFlags>();
  CLI::App* cell = NewCommand(app, "cell", "Robot cells on the server: create, get, list.");
  cell->require_subcommand(1);

  CLI::App* create = NewCommand(*cell, "create", "Create a cell of two robots.");
  create->add_option("--cell", f->cell, "cell id, [a-z]([a-z0-9-]{0,61}[a-z0-9])?")->required();
  create
      ->add_option("--mount1", f->mount1, "robot 1 mount: floor|wall|ceiling|tilted:<deg>|unknown")
      ->required();
  create->add_option("--mount2", f->mount2, "robot 2 mount (same syntax)")->required();
  create->add_option("--model1", f->model1, "robot 1 model, e.g. \"ABB IRB 6700\"");
  create->add_option("--model2", f->model2, "robot 2 model");
  create->add_option("--name1", f->name1, "robot 1 display name");
  create->add_option("--name2", f->name2, "robot 2 display name");
  create->add_option("--tool1", f->tool1, "robot 1 tool-tip offset X,Y,Z in its flange frame, mm");
  create->add_option("--tool2", f->tool2, "robot 2 tool-tip offset X,Y,Z, mm");
  create->add_option("--display-name", f->display_name, "cell display name");
  create->add_option("--description", f->description, "free text notes");
  create->callback([f, &global, &exit_code] { exit_code = RunCellCreate(*f, global); });

  CLI::App* get = NewCommand(*cell, "get", "Show one cell.");
  get->add_option("--cell", f->cell, "cell id")->required();
  get->callback([f, &global, &exit_code] { exit_code = RunCellGet(*f, global); });

  CLI::App* list = NewCommand(*cell, "list", "List the cells, by name.");
  list->callback([&global, &exit_code] { exit_code = RunCellList(global); });
}

// ---------------------------------------------------------------------------
// session

struct SessionFlags {
  std::string cell, session, mount1, mount2, description;
};

int RunSessionOpen(const SessionFlags& f, const GlobalOptions& global) {
  client::Client client(Connection(global));
  v1::Session session;
  session.set_robot1_mount(f.mount1);
  session.set_robot2_mount(f.mount2);
  session.set_description(f.description);
  auto opened = client.CreateSession(CellName(f.cell), session);
  if (!opened.ok()) return ReportGrpcError("session open in " + f.cell, opened.status(), global);
  return Emit(global, SessionToJson(*opened),
              "opened " + opened->name() + " (session " + LastSegment(opened->name()) + ")\n\n" +
                  SessionTable({*opened}));
}

int RunSessionList(const SessionFlags& f, const GlobalOptions& global) {
  client::Client client(Connection(global));
  std::vector<v1::Session> sessions;
  v1::ListSessionsRequest request;
  request.set_parent(CellName(f.cell));
  request.set_page_size(1000);
  do {
    auto page = client.ListSessions(request);
    if (!page.ok()) return ReportGrpcError("session list " + f.cell, page.status(), global);
    sessions.insert(sessions.end(), page->sessions().begin(), page->sessions().end());
    request.set_page_token(page->next_page_token());
  } while (!request.page_token().empty());
  nlohmann::json list = nlohmann::json::array();
  for (const auto& s : sessions) list.push_back(SessionToJson(s));
  return Emit(global, {{"sessions", list}}, SessionTable(sessions));
}

int RunSessionGetOrClose(const SessionFlags& f, const GlobalOptions& global, bool close) {
  if (f.session.empty()) {
    PrintError(std::string("session ") + (close ? "close" : "get") + " needs --session SID");
    return kExitInvalidArgument;
  }
  client::Client client(Connection(global));
  const std::string name = SessionName(f.cell, f.session);
  auto session = close ? client.CloseSession(name) : client.GetSession(name);
  if (!session.ok()) {
    return ReportGrpcError(std::string("session ") + (close ? "close " : "get ") + name,
                           session.status(), global);
  }
  return Emit(
      global, SessionToJson(*session),
      (close ? "closed " + session->name() + "\n\n" : std::string()) + SessionTable({*session}));
}

void AddSessionCommands(CLI::App& app, GlobalOptions& global, int& exit_code) {
  auto f = std::make_shared<SessionFlags>();
  CLI::App* session =
      NewCommand(app, "session", "Calibration sessions of a cell: open, list, get, close.");
  session->require_subcommand(1);

  CLI::App* open = NewCommand(*session, "open", "Open a session (state OPEN) in a cell.");
  open->add_option("--cell", f->cell, "cell id")->required();
  open->add_option("--mount1", f->mount1, "robot 1 mount for this session (default: the cell's)");
  open->add_option("--mount2", f->mount2, "robot 2 mount for this session (default: the cell's)");
  open->add_option("--description", f->description, "free text notes");
  open->callback([f, &global, &exit_code] { exit_code = RunSessionOpen(*f, global); });

  CLI::App* list = NewCommand(*session, "list", "List a cell's sessions, newest first.");
  list->add_option("--cell", f->cell, "cell id")->required();
  list->callback([f, &global, &exit_code] { exit_code = RunSessionList(*f, global); });

  CLI::App* get = NewCommand(*session, "get", "Show one session.");
  get->add_option("--cell", f->cell, "cell id")->required();
  get->add_option("--session", f->session, "session id or name")->required();
  get->callback([f, &global, &exit_code] { exit_code = RunSessionGetOrClose(*f, global, false); });

  CLI::App* close = NewCommand(*session, "close", "Close a session (OPEN -> CLOSED).");
  close->add_option("--cell", f->cell, "cell id")->required();
  close->add_option("--session", f->session, "session id or name")->required();
  close->callback([f, &global, &exit_code] { exit_code = RunSessionGetOrClose(*f, global, true); });
}

// ---------------------------------------------------------------------------
// point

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
      return ReportGrpcError("point add to " + request.parent(), added.status(), global);
    }
    std::cerr << "handclasp: server unreachable (" << added.status().error_message()
              << "); the point is spooled in " << path << " and will be sent later" << std::endl;
    return Emit(global,
                {{"spooled", true},
                 {"spool_file", path},
                 {"request_id", request.request_id()},
                 {"session", request.parent()},
                 {"error", added.status().error_message()}},
                "spooled (server unreachable): request id " + request.request_id() + " in " + path +
                    "; sent by the next command or `handclasp spool flush`\n");
  }
  if (!added.ok())
    return ReportGrpcError("point add to " + request.parent(), added.status(), global);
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
                const std::vector<v1::AddPointsRequest>& spool, const grpc::Status& reason) {
  const std::string parent = SessionName(f.cell, f.session);
  size_t spooled_points = 0;
  for (size_t i = 0; i < spool.size(); ++i) {
    std::string path, error;
    if (!SpoolAppend(global.spool, spool[i], &path, &error)) {
      PrintError("cannot spool the import: " + error + "; " + std::to_string(i) + " of " +
                 std::to_string(spool.size()) + " batches spooled");
      return ReportGrpcError("point import " + file.source + " into " + parent, reason, global);
    }
    spooled_points += static_cast<size_t>(spool[i].points_size());
  }
  std::cerr << "handclasp: server unreachable (" << reason.error_message() << "); " << spool.size()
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
                      {"error", reason.error_message()}};
  return Emit(global, j,
              "spooled (server unreachable): " + std::to_string(spooled_points) + " points of " +
                  file.source + " for " + parent + " in " + std::to_string(spool.size()) +
                  " batch(es) in " + global.spool +
                  "; sent by the next command or `handclasp spool flush`\n");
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
  // The request ids derive from the file's points (not its name or comments),
  // so importing the same points again is a replay that stores nothing.
  std::string content;
  for (const auto& p : file->points) {
    char line[256];
    std::snprintf(line, sizeof(line), "%.17g,%.17g,%.17g,%.17g,%.17g,%.17g\n", p.b1_p_mm.x(),
                  p.b1_p_mm.y(), p.b1_p_mm.z(), p.b2_p_mm.x(), p.b2_p_mm.y(), p.b2_p_mm.z());
    content += line;
  }
  content += PoseHashText(*file);  // "" for a file without poses
  const std::string base_id = "import-" + ContentHash(content);
  constexpr size_t kBatch = 1000;
  const size_t batches = (file->points.size() + kBatch - 1) / kBatch;

  client::Client client(Connection(global));
  const std::string parent = SessionName(f.cell, f.session);
  std::vector<v1::Point> stored;
  size_t replayed_points = 0;
  size_t replayed_batches = 0;
  ProgressBar progress(batches, "batches", ProgressBar::ShouldShow(batches));
  std::vector<v1::AddPointsRequest> spool;  // batches b.. when the server is unreachable
  grpc::Status spool_reason;
  for (size_t b = 0; b < batches; ++b) {
    progress.Update(b);
    v1::AddPointsRequest request;
    request.set_parent(parent);
    request.set_request_id(batches == 1 ? base_id
                                        : base_id + "-" + std::to_string(b + 1) + "of" +
                                              std::to_string(batches));
    request.set_source(f.source.empty() ? "handclasp point import " + file->source : f.source);
    for (size_t i = b * kBatch; i < std::min(file->points.size(), (b + 1) * kBatch); ++i) {
      v1::Point* point = request.add_points();
      const auto& p = file->points[i];
      point->mutable_b1_p_mm()->set_x(p.b1_p_mm.x());
      point->mutable_b1_p_mm()->set_y(p.b1_p_mm.y());
      point->mutable_b1_p_mm()->set_z(p.b1_p_mm.z());
      point->mutable_b2_p_mm()->set_x(p.b2_p_mm.x());
      point->mutable_b2_p_mm()->set_y(p.b2_p_mm.y());
      point->mutable_b2_p_mm()->set_z(p.b2_p_mm.z());
      SetImportPoses(*file, i, point);
    }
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
      return ReportGrpcError(what, added.status(), global);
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
    if (!page.ok()) return ReportGrpcError("point list " + request.parent(), page.status(), global);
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
  auto point = client.ExcludePoint(name, f.reason);
  if (!point.ok()) return ReportGrpcError("point exclude " + name, point.status(), global);
  return Emit(global, PointToJson(*point),
              "excluded " + point->name() + "\n\n" + PointTable({*point}));
}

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
  add->add_option("--request-id", f->request_id,
                  "idempotency key: a retry with the same id stores nothing new (default: random)");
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
exclude->callback([f, &global, &exit_code] { exit_code = RunPointExclude(*f, global); });
}  // namespace

// ---------------------------------------------------------------------------
// history, show, activate, reject, compare

struct CalibrationFlags {
  std::string cell, since, until, state, at, reason, from, to;
  int64_t version = 0;
  bool active = false;
  double radius_mm = 0;
  CLI::Option* version_option = nullptr;
  CLI::Option* at_option = nullptr;
};

int RunHistory(const CalibrationFlags& f, const GlobalOptions& global) {
  v1::ListCalibrationsRequest request;
  request.set_parent(CellName(f.cell));
  request.set_page_size(1000);
  request.set_view(v1::FULL);
  if (!f.since.empty() && !ParseTime(f.since, request.mutable_since_time())) {
    PrintError("--since \"" + f.since + "\": expected an RFC 3339 time, e.g. 2024-05-01T12:00:00Z");
    return kExitInvalidArgument;
  }
  if (!f.until.empty() && !ParseTime(f.until, request.mutable_until_time())) {
    PrintError("--until \"" + f.until + "\": expected an RFC 3339 time, e.g. 2024-05-01T12:00:00Z");
    return kExitInvalidArgument;
  }
  if (!f.state.empty()) {
    std::string upper;
    for (char c : f.state) upper += static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
    v1::CalibrationState state;
    if (!v1::CalibrationState_Parse(upper, &state) || state == v1::CALIBRATION_STATE_UNSPECIFIED) {
      PrintError("--state " + f.state + ": expected candidate, active, superseded or rejected");
      return kExitInvalidArgument;
    }
    request.set_state(state);
  }
  client::Client client(Connection(global));
  std::vector<v1::Calibration> calibrations;
  do {
    auto page = client.ListCalibrations(request);
    if (!page.ok()) return ReportGrpcError("history " + f.cell, page.status(), global);
    calibrations.insert(calibrations.end(), page->calibrations().begin(),
                        page->calibrations().end());
    request.set_page_token(page->next_page_token());
  } while (!request.page_token().empty());
  nlohmann::json list = nlohmann::json::array();
  for (const auto& c : calibrations) list.push_back(CalibrationToJson(c));
  return Emit(global, {{"calibrations", list}},
              calibrations.empty() ? "no calibrations\n" : HistoryTable(calibrations));
}

int RunShow(const CalibrationFlags& f, const GlobalOptions& global) {
  const bool by_version = f.version_option->count() > 0;
  if (by_version == f.active) {
    PrintError("show needs exactly one of --version N and --active");
    return kExitInvalidArgument;
  }
  if (f.at_option->count() > 0 && !f.active) {
    PrintError("--at is only meaningful with --active");
    return kExitInvalidArgument;
  }
  v1::GetCalibrationRequest request;
  request.set_name(CalibrationName(f.cell, by_version ? std::to_string(f.version) : "active"));
  if (!f.at.empty() && !ParseTime(f.at, request.mutable_active_time())) {
    PrintError("--at \"" + f.at + "\": expected an RFC 3339 time, e.g. 2024-05-01T12:00:00Z");
    return kExitInvalidArgument;
  }
  client::Client client(Connection(global));
  auto calibration = client.GetCalibration(request);
  if (!calibration.ok()) {
    return ReportGrpcError("show " + request.name() + (f.at.empty() ? "" : " at " + f.at),
                           calibration.status(), global);
  }
  return Emit(global, CalibrationToJson(*calibration), FormatCalibrationTable(*calibration));
}

int RunActivateOrReject(const CalibrationFlags& f, const GlobalOptions& global, bool activate) {
  const std::string name = CalibrationName(f.cell, std::to_string(f.version));
  client::Client client(Connection(global));
  auto calibration = activate ? client.ActivateCalibration(name, f.reason)
                              : client.RejectCalibration(name, f.reason);
  if (!calibration.ok()) {
    return ReportGrpcError(std::string(activate ? "activate " : "reject ") + name,
                           calibration.status(), global);
  }
  return Emit(global, CalibrationToJson(*calibration),
              calibration->name() + " is now " + StateName(calibration->state()) + "\n");
}

int RunCompare(const CalibrationFlags& f, const GlobalOptions& global) {
  if (!std::isfinite(f.radius_mm) || f.radius_mm < 0) {
    PrintError("--radius-mm must be a finite radius >= 0 (0 = the server default, 2000 mm)");
    return kExitInvalidArgument;
  }
  v1::CompareCalibrationsRequest request;
  request.set_name_a(CalibrationName(f.cell, f.from));
  request.set_name_b(CalibrationName(f.cell, f.to));
  request.set_workspace_radius_mm(f.radius_mm);
  client::Client client(Connection(global));
  auto response = client.CompareCalibrations(request);
  if (!response.ok()) {
    return ReportGrpcError("compare " + request.name_a() + " with " + request.name_b(),
                           response.status(), global);
  }
  const auto& r = *response;
  const std::vector<std::vector<std::string>> rows = {
      {"from", r.name_a()},
      {"to", r.name_b()},
      {"translation change (mm)", Xyz(r.delta_translation_mm())},
      {"translation distance (mm)", Fixed(r.translation_distance_mm(), 3)},
      {"e_tran (mm)", Fixed(r.e_tran_mm(), 3)},
      {"rotation change (deg)", Fixed(r.delta_rotation_deg(), 5)},
      {"e_rot (deg)", Fixed(r.e_rot_deg(), 5)},
      {"workspace radius (mm)", Fixed(r.workspace_radius_mm(), 1)},
      {"max displacement (mm)", Fixed(r.max_displacement_mm(), 3)},
      {"  at p (mm)", Xyz(r.max_displacement_point_mm(), 1)},
  };
  return Emit(global, CompareToJson(r), FormatTable({"quantity", "value"}, rows));
}

void AddCalibrationCommands(CLI::App& app, GlobalOptions& global, int& exit_code) {
  {
    auto f = std::make_shared<CalibrationFlags>();
    CLI::App* history =
        NewCommand(app, "history", "A cell's calibrations, newest first, optionally filtered.");
    history->add_option("--cell", f->cell, "cell id")->required();
    history->add_option("--since", f->since, "only calibrations created at or after (RFC 3339)");
    history->add_option("--until", f->until, "only calibrations created before (RFC 3339)");
    history->add_option("--state", f->state, "candidate|active|superseded|rejected");
    history->callback([f, &global, &exit_code] { exit_code = RunHistory(*f, global); });
  }
  {
    auto f = std::make_shared<CalibrationFlags>();
    CLI::App* show = NewCommand(app, "show", "One calibration: by version, or the active one.");
    show->add_option("--cell", f->cell, "cell id")->required();
    f->version_option = show->add_option("--version", f->version, "version number 1, 2, ...");
    show->add_flag("--active", f->active, "the active calibration (now, or --at)");
    f->at_option =
        show->add_option("--at", f->at, "with --active: the one active at this time (RFC 3339)");
    show->callback([f, &global, &exit_code] { exit_code = RunShow(*f, global); });
  }
  for (const bool activate : {true, false}) {
    auto f = std::make_shared<CalibrationFlags>();
    CLI::App* command = NewCommand(app, activate ? "activate" : "reject",
                                   activate ? "Make a version ACTIVE (an older version: rollback)."
                                            : "Reject a version (it can then never be activated).");
    command->add_option("--cell", f->cell, "cell id")->required();
    command->add_option("--version", f->version, "version number")->required();
    command->add_option("--reason", f->reason, "why, recorded in the log")->required();
    command->callback([f, &global, &exit_code, activate] {
      exit_code = RunActivateOrReject(*f, global, activate);
    });
  }
  {
    auto f = std::make_shared<CalibrationFlags>();
    CLI::App* compare = NewCommand(
        app, "compare",
        "Compare two calibrations: translation and rotation change, and the largest displacement "
        "of a point within a workspace sphere.");
    compare->add_option("--cell", f->cell, "cell id")->required();
    compare->add_option("--from", f->from, "version N or \"active\"")->required();
    compare->add_option("--to", f->to, "version M or \"active\"")->required();
    compare->add_option("--radius-mm", f->radius_mm,
                        "workspace sphere radius about the base origin, mm (0 = 2000)");
    compare->callback([f, &global, &exit_code] { exit_code = RunCompare(*f, global); });
  }
}

// ---------------------------------------------------------------------------
// watch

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

  std::string tls_error;
  auto credentials =
      client::MakeChannelCredentials({global.ca, global.cert, global.key}, &tls_error);
  if (credentials == nullptr) {
    PrintError(tls_error);
    return kExitInvalidArgument;
  }
  auto channel = grpc::CreateChannel(global.server, credentials);
  auto stub = v1::HandclaspService::NewStub(channel);
  grpc::ClientContext context;
  const std::string actor = Actor();
  if (!actor.empty()) context.AddMetadata("x-handclasp-actor", actor);
  if (!global.token.empty()) context.AddMetadata("authorization", "Bearer " + global.token);
  v1::WatchCalibrationsRequest request;
  request.set_parent(CellName(f.cell));
  if (f.after_option->count() > 0) request.set_after_sequence(f.after_sequence);

  std::atomic<bool> done{false};
  std::atomic<bool> interrupted{false};
  std::thread signal_thread([&] {
    const timespec tick{0, 100 * 1000 * 1000};
    while (!done.load()) {
      if (sigtimedwait(&signals, nullptr, &tick) > 0) {
        interrupted = true;
        context.TryCancel();
        return;
      }
    }
  });

  auto reader = stub->WatchCalibrations(&context, request);
  reader->WaitForInitialMetadata();
  if (!interrupted.load()) {
    // The server sends its initial metadata once it is subscribed: events
    // from now on are seen. Scripts may wait for this line.
    std::cerr << "watching " << request.parent() << " on " << global.server << " (Ctrl-C to stop)"
              << std::endl;
  }
  v1::ActivationEvent event;
  int64_t seen = 0;
  bool write_failed = false;
  while (reader->Read(&event)) {
    if (global.json()) {
      std::cout << EventToJson(event).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace)
                << std::endl;
    } else {
      std::cout << EventLine(event) << std::flush;
    }
    if (!std::cout) {
      write_failed = true;
      context.TryCancel();
      break;
    }
    if (f.count > 0 && ++seen >= f.count) {
      context.TryCancel();
      break;
    }
  }
  const grpc::Status status = reader->Finish();
  done = true;
  signal_thread.join();
  if (write_failed) {
    PrintError("cannot write the events to stdout");
    return kExitOther;
  }
  if (interrupted.load() || (f.count > 0 && seen >= f.count) || status.ok()) return kExitOk;
  return ReportGrpcError("watch " + request.parent(), status, global);
}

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

// ---------------------------------------------------------------------------
// solve --cell --session

int RunServiceSolve(const ServiceSolveArgs& args, const GlobalOptions& global) {
  if (args.cell.empty() || args.session.empty()) {
    PrintError("a server solve needs both --cell ID and --session SID");
    return kExitInvalidArgument;
  }
  v1::SolveSessionRequest request;
  request.set_name(SessionName(args.cell, args.session));
  request.set_validate_only(args.validate_only);
  request.set_label(args.label);
  v1::Estimator estimator;
  std::string upper;
  for (char c : args.method)
    upper += static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  if (!v1::Estimator_Parse(upper, &estimator) || estimator == v1::ESTIMATOR_UNSPECIFIED) {
    PrintError("--method " + args.method + ": expected optimal, paper, robust or auto");
    return kExitInvalidArgument;
  }
  request.mutable_options()->set_estimator(estimator);
  if (args.tilt_deg) request.mutable_options()->set_tilt_deg_override(*args.tilt_deg);
  if (args.sigma_mm) request.mutable_options()->set_prior_sigma_mm(*args.sigma_mm);
  if (args.tilt_sigma_deg) request.mutable_options()->set_tilt_sigma_deg(*args.tilt_sigma_deg);
  client::Client client(Connection(global));
  auto calibration = client.SolveSession(request);
  if (!calibration.ok()) {
    return ReportGrpcError("solve " + request.name(), calibration.status(), global);
  }
  return Emit(global, CalibrationToJson(*calibration),
              "handclasp solve: " + request.name() + "\n\n" + FormatCalibrationTable(*calibration));
}

void AddServiceCommands(CLI::App& app, GlobalOptions& global, int& exit_code) {
  AddCellCommands(app, global, exit_code);
  AddSessionCommands(app, global, exit_code);
  AddPointCommands(app, global, exit_code);
  AddCalibrationCommands(app, global, exit_code);
  AddWatchCommand(app, global, exit_code);
  AddAuditCommand(app, global, exit_code);
  AddSpoolCommands(app, global, exit_code);
}

}  // namespace handclasp::cli
