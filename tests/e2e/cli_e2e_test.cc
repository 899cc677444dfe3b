// End-to-end tests of the `handclasp` CLI's service commands: the real
// handclaspd on a loopback port chosen by the OS with a fresh database, driven
// by the real `handclasp` binary (--format json), checking JSON, exit
// statuses and messages.
#include <arpa/inet.h>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "tests/e2e/cli_process.h"
#include "tests/e2e/server_fixture.h"
#include "tests/e2e/server_process.h"

#ifndef HANDCLASP_CLI_PATH
#error "HANDCLASP_CLI_PATH must name the handclasp binary"
#endif
#ifndef HANDCLASP_EXAMPLE_CSV
#error "HANDCLASP_EXAMPLE_CSV must name deploy/examples/floor_wall_12.csv"
#endif

namespace handclasp {
namespace {

using nlohmann::json;
using testing::CliProcess;
using testing::ReadAll;
using testing::RunResult;
using testing::ServerProcess;
using Clock = std::chrono::steady_clock;

constexpr const char* kExample = HANDCLASP_EXAMPLE_CSV;

// A loopback port nothing listens on (bound, read, closed).
int UnusedPort() {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = 0;
  socklen_t len = sizeof(addr);
  if (fd < 0 || bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0 ||
      getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) != 0) {
    ADD_FAILURE() << "no free loopback port: " << std::strerror(errno);
    if (fd >= 0) close(fd);
    return 0;
  }
  const int port = ntohs(addr.sin_port);
  close(fd);
  return port;
}

std::string RfcNow() {
  const auto now = std::chrono::system_clock::now();
  const auto us =
      std::chrono::duration_cast<std::chrono::microseconds>(now.time_since_epoch()).count();
  const std::time_t seconds = static_cast<std::time_t>(us / 1000000);
  std::tm utc{};
  gmtime_r(&seconds, &utc);
  char text[64];
  std::strftime(text, sizeof(text), "%Y-%m-%dT%H:%M:%S", &utc);
  char fraction[16];
  std::snprintf(fraction, sizeof(fraction), ".%06lldZ", static_cast<long long>(us % 1000000));
  return std::string(text) + fraction;
}

class CliE2e : public testing::ServerFixture {
 protected:
  CliE2e() : ServerFixture("cli-e2e") {}

  // handclasp --server S --format json ARGS... (global flags first).
  RunResult Cli(const std::vector<std::string>& args) {
    std::vector<std::string> all = {"--server", server_->target(), "--format", "json"};
    all.insert(all.end(), args.begin(), args.end());
    return CliProcess(dir_, all).Wait();
  }
  // handclasp ARGS... --format json --server S (global flags after).
  RunResult CliAfter(const std::vector<std::string>& args) {
    std::vector<std::string> all = args;
    all.insert(all.end(), {"--format", "json", "--server", server_->target()});
    return CliProcess(dir_, all).Wait();
  }
  // Runs and parses stdout as JSON, expecting exit 0.
  json Json(const std::vector<std::string>& args) {
    const RunResult r = Cli(args);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    json j = json::parse(r.out, nullptr, false);
    EXPECT_FALSE(j.is_discarded()) << r.out;
    return j;
  }

  // Creates cell c1 (floor:wall) with an open session; its id.
  std::string CellWithSession() {
    json cell = Json({"cell", "create", "--cell", "c1", "--mount1", "floor", "--mount2", "wall",
                      "--model1", "IRB 6700", "--model2", "IRB 4600"});
    EXPECT_EQ(cell.value("name", ""), "cells/c1");
    json session = Json({"session", "open", "--cell", "c1"});
    return session.value("session", "");
  }
};

void ExpectSameTransform(const json& a, const json& b, double tol) {
  for (int i = 0; i < 3; ++i) {
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(a["rotation"][i][k].get<double>(), b["rotation"][i][k].get<double>(), tol);
    }
    EXPECT_NEAR(a["translation_mm"][i].get<double>(), b["translation_mm"][i].get<double>(), tol);
  }
}

TEST_F(CliE2e, WholeWorkflowThroughTheCli) {
  // Global flags after the subcommand.
  RunResult created = CliAfter({"cell", "create", "--cell", "c1", "--mount1", "floor", "--mount2",
                                "wall", "--model1", "IRB 6700"});
  ASSERT_EQ(created.exit_code, 0) << created.err;
  json cell = json::parse(created.out);
  EXPECT_EQ(cell["name"], "cells/c1");
  EXPECT_EQ(cell["cell"], "c1");
  EXPECT_EQ(cell["robot1"]["mount"], "floor");
  EXPECT_EQ(cell["robot1"]["model"], "IRB 6700");
  EXPECT_EQ(cell["robot2"]["mount"], "wall");
  EXPECT_EQ(Json({"cell", "get", "--cell", "c1"})["name"], "cells/c1");
  EXPECT_EQ(Json({"cell", "list"})["cells"].size(), 1u);

  json session = Json({"session", "open", "--cell", "c1"});
  const std::string sid = session.value("session", "");
  ASSERT_FALSE(sid.empty());
  EXPECT_EQ(session["name"], "cells/c1/sessions/" + sid);
  EXPECT_EQ(session["state"], "OPEN");

  // Import twice: the second is a replay that stores nothing.
  json first = Json({"point", "import", "--cell", "c1", "--session", sid, kExample});
  EXPECT_EQ(first["new_points"], 12);
  EXPECT_EQ(first["replayed"], false);
  json second = Json({"point", "import", "--cell", "c1", "--session", sid, kExample});
  EXPECT_EQ(second["new_points"], 0);
  EXPECT_EQ(second["replayed"], true);
  EXPECT_EQ(second["points"].size(), 12u);
  EXPECT_EQ(second["points"][0]["name"], first["points"][0]["name"]);
  json points = Json({"point", "list", "--cell", "c1", "--session", sid});
  ASSERT_EQ(points["points"].size(), 12u);
  EXPECT_EQ(Json({"session", "get", "--cell", "c1", "--session", sid})["point_count"], 12);

  // The server solve gives the offline solve's result on the same file.
  json offline =
      Json({"solve", "--points", kExample, "--mount", "floor:wall", "--method", "optimal"});
  json v1 = Json({"solve", "--cell", "c1", "--session", sid, "--method", "optimal"});
  EXPECT_EQ(v1["version"], 1);
  EXPECT_EQ(v1["state"], "CANDIDATE");
  EXPECT_EQ(v1["name"], "cells/c1/calibrations/1");
  EXPECT_EQ(v1["author"], "cli-e2e");
  EXPECT_EQ(v1["points_used"], 12);
  ExpectSameTransform(v1, offline, 1e-9);
  const std::set<std::string> offline_only = {"input", "outlier_lines"};
  for (const auto& item : offline.items()) {
    if (offline_only.count(item.key()) > 0) continue;
    EXPECT_TRUE(v1.contains(item.key())) << "service solve JSON lacks key " << item.key();
  }
  EXPECT_NEAR(v1["rms_residual_mm"].get<double>(), offline["rms_residual_mm"].get<double>(), 1e-9);
  EXPECT_EQ(v1["estimator"], offline["estimator"]);

  // validate-only stores nothing.
  json dry =
      Json({"solve", "--cell", "c1", "--session", sid, "--method", "optimal", "--validate-only"});
  EXPECT_EQ(dry["version"], 0);
  EXPECT_TRUE(dry["state"].is_null());

  json activated = Json({"activate", "--cell", "c1", "--version", "1", "--reason", "first"});
  EXPECT_EQ(activated["state"], "ACTIVE");
  std::this_thread::sleep_for(std::chrono::milliseconds(30));
  const std::string between = RfcNow();
  std::this_thread::sleep_for(std::chrono::milliseconds(30));

  json v2 = Json({"solve", "--cell", "c1", "--session", sid, "--method", "paper"});
  EXPECT_EQ(v2["version"], 2);
  EXPECT_EQ(v2["estimator"], "paper");

  json history = Json({"history", "--cell", "c1"});
  ASSERT_EQ(history["calibrations"].size(), 2u);
  EXPECT_EQ(history["calibrations"][0]["version"], 2);
  EXPECT_EQ(history["calibrations"][1]["version"], 1);
  EXPECT_EQ(history["calibrations"][1]["state"], "ACTIVE");
  EXPECT_EQ(Json({"history", "--cell", "c1", "--state", "active"})["calibrations"].size(), 1u);
  EXPECT_EQ(Json({"history", "--cell", "c1", "--since", between})["calibrations"].size(), 1u);
  EXPECT_EQ(Json({"history", "--cell", "c1", "--until", between})["calibrations"].size(), 1u);

  json active = Json({"show", "--cell", "c1", "--active"});
  EXPECT_EQ(active["version"], 1);
  ExpectSameTransform(active, v1, 0);
  EXPECT_EQ(Json({"show", "--cell", "c1", "--version", "2"})["version"], 2);

  json compare =
      Json({"compare", "--cell", "c1", "--from", "1", "--to", "2", "--radius-mm", "1000"});
  ASSERT_TRUE(compare["delta_translation_mm"].is_array());
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(compare["delta_translation_mm"][i].get<double>(),
                v2["translation_mm"][i].get<double>() - v1["translation_mm"][i].get<double>(),
                1e-9);
  }
  EXPECT_GE(compare["delta_rotation_deg"].get<double>(), 0.0);
  EXPECT_GE(compare["max_displacement_mm"].get<double>(),
            compare["translation_distance_mm"].get<double>() - 1e-9);
  EXPECT_EQ(compare["workspace_radius_mm"], 1000.0);

  json rejected = Json({"reject", "--cell", "c1", "--version", "2", "--reason", "paper only"});
  EXPECT_EQ(rejected["state"], "REJECTED");
  EXPECT_EQ(rejected["rejection"]["reason"], "paper only");
  RunResult reactivate = Cli({"activate", "--cell", "c1", "--version", "2", "--reason", "x"});
  EXPECT_EQ(reactivate.exit_code, 3) << reactivate.err;
  EXPECT_NE(reactivate.err.find("rejected"), std::string::npos) << reactivate.err;

  // Exclude two points, by full name and by --cell/--session/--point.
  const std::string p1 = points["points"][0]["name"];
  json excluded = Json({"point", "exclude", "--point", p1, "--reason", "bumped"});
  EXPECT_EQ(excluded["excluded"], true);
  EXPECT_EQ(excluded["exclude_reason"], "bumped");
  const std::string p2 = points["points"][1]["point"];
  EXPECT_EQ(Json({"point", "exclude", "--cell", "c1", "--session", sid, "--point", p2, "--reason",
                  "slipped"})["excluded"],
            true);

  json v3 = Json({"solve", "--cell", "c1", "--session", sid, "--method", "optimal"});
  EXPECT_EQ(v3["version"], 3);
  EXPECT_EQ(v3["points_used"], 10);
  EXPECT_EQ(v3["point_set"]["points"].size(), 10u);

  // A watcher started before the activation sees it.
  CliProcess watch(dir_, {"watch", "--cell", "c1", "--count", "1", "--format", "json", "--server",
                          server_->target()});
  ASSERT_TRUE(watch.WaitStderr("watching", std::chrono::seconds(20)));
  json v3_active = Json({"activate", "--cell", "c1", "--version", "3", "--reason", "recal"});
  EXPECT_EQ(v3_active["state"], "ACTIVE");
  RunResult watched = watch.Wait(std::chrono::seconds(30));
  ASSERT_EQ(watched.exit_code, 0) << watched.err;
  std::istringstream lines(watched.out);
  std::string line;
  ASSERT_TRUE(std::getline(lines, line));
  json event = json::parse(line);
  EXPECT_EQ(event["version"], 3);
  EXPECT_EQ(event["previous_version"], 1);
  EXPECT_EQ(event["reason"], "recal");
  EXPECT_EQ(event["actor"], "cli-e2e");
  EXPECT_FALSE(std::getline(lines, line) && !line.empty());

  EXPECT_EQ(Json({"show", "--cell", "c1", "--active"})["version"], 3);
  EXPECT_EQ(Json({"show", "--cell", "c1", "--active", "--at", between})["version"], 1);
  json final_history = Json({"history", "--cell", "c1"});
  ASSERT_EQ(final_history["calibrations"].size(), 3u);
  EXPECT_EQ(final_history["calibrations"][1]["state"], "REJECTED");
  EXPECT_EQ(final_history["calibrations"][2]["state"], "SUPERSEDED");

  // Session close; the table form works too.
  EXPECT_EQ(Json({"session", "close", "--cell", "c1", "--session", sid})["state"], "CLOSED");
  RunResult table =
      CliProcess(dir_, {"--server", server_->target(), "history", "--cell", "c1"}).Wait();
  EXPECT_EQ(table.exit_code, 0);
  EXPECT_NE(table.out.find("rms (mm)"), std::string::npos) << table.out;
  EXPECT_NE(table.out.find("SUPERSEDED"), std::string::npos) << table.out;

  // The audit log saw every change of the workflow, newest first.
  json audit = Json({"audit", "--cell", "c1", "--limit", "0"});
  ASSERT_FALSE(audit["events"].empty());
  EXPECT_EQ(audit["events"][0]["action"], "CloseSession");
  EXPECT_EQ(audit["events"].back()["action"], "CreateCell");
  for (const auto& e : audit["events"]) {
    EXPECT_EQ(e["actor"], "cli-e2e");
    EXPECT_EQ(e["peer"].get<std::string>().rfind("ipv4:127.0.0.1:", 0), 0u) << e.dump();
  }
  json activations = Json({"audit", "--cell", "c1", "--action", "activatecalibration"});
  ASSERT_EQ(activations["events"].size(), 2u);
  EXPECT_EQ(activations["events"][0]["details"]["version"], 3);
  EXPECT_EQ(activations["events"][0]["details"]["previous_version"], 1);
  EXPECT_EQ(activations["events"][0]["details"]["reason"], "recal");
  EXPECT_EQ(Json({"audit", "--cell", "c1", "--limit", "2"})["events"].size(), 2u);
  RunResult audit_table =
      CliProcess(dir_, {"--server", server_->target(), "audit", "--cell", "c1"}).Wait();
  EXPECT_EQ(audit_table.exit_code, 0) << audit_table.err;
  EXPECT_NE(audit_table.out.find("ActivateCalibration"), std::string::npos) << audit_table.out;
  EXPECT_NE(audit_table.out.find("peer"), std::string::npos) << audit_table.out;
}

TEST_F(CliE2e, PointAddIsExactlyOnceWithARequestId) {
  const std::string sid = CellWithSession();
  const std::vector<std::string> add = {"point",        "add",
                                        "--cell",       "c1",
                                        "--session",    sid,
                                        "--p1",         "-812.5,40.25,630",
                                        "--p2",         "1034.1,77.9,-25.5",
                                        "--request-id", "r-1"};
  json a = Json(add);
  json b = Json(add);
  EXPECT_EQ(a["replayed"], false);
  EXPECT_EQ(b["replayed"], true);
  EXPECT_EQ(a["name"], b["name"]);
  EXPECT_EQ(a["b1_p_mm"]["x"], -812.5);
  // Without --request-id every add is new.
  json c =
      Json({"point", "add", "--cell", "c1", "--session", sid, "--p1", "1,2,3", "--p2", "4,5,6"});
  json d =
      Json({"point", "add", "--cell", "c1", "--session", sid, "--p1", "1,2,3", "--p2", "4,5,6"});
  EXPECT_NE(c["name"], d["name"]);
  EXPECT_EQ(Json({"point", "list", "--cell", "c1", "--session", sid})["points"].size(), 3u);
}

TEST_F(CliE2e, ExitStatuses) {
  const std::string sid = CellWithSession();

  RunResult bad_p1 =
      Cli({"point", "add", "--cell", "c1", "--session", sid, "--p1", "1,2", "--p2", "1,2,3"});
  EXPECT_EQ(bad_p1.exit_code, 2) << bad_p1.err;
  EXPECT_NE(bad_p1.err.find("--p1"), std::string::npos) << bad_p1.err;
  RunResult nan_p2 =
      Cli({"point", "add", "--cell", "c1", "--session", sid, "--p1", "1,2,3", "--p2", "1,nan,3"});
  EXPECT_EQ(nan_p2.exit_code, 2) << nan_p2.err;
  RunResult bad_time = Cli({"history", "--cell", "c1", "--since", "yesterday"});
  EXPECT_EQ(bad_time.exit_code, 2) << bad_time.err;
  RunResult missing_flag = Cli({"cell", "create", "--cell", "c2", "--mount1", "floor"});
  EXPECT_EQ(missing_flag.exit_code, 2) << missing_flag.err;
  RunResult bad_mount =
      Cli({"cell", "create", "--cell", "c2", "--mount1", "floor", "--mount2", "sideways"});
  EXPECT_EQ(bad_mount.exit_code, 2) << bad_mount.err;

  // One point is too few to solve.
  Json({"point", "add", "--cell", "c1", "--session", sid, "--p1", "1,2,3", "--p2", "4,5,6"});
  RunResult one_point = Cli({"solve", "--cell", "c1", "--session", sid});
  EXPECT_EQ(one_point.exit_code, 3) << one_point.err;
  EXPECT_NE(one_point.err.find("FAILED_PRECONDITION"), std::string::npos) << one_point.err;

  RunResult unknown_cell = Cli({"cell", "get", "--cell", "nope"});
  EXPECT_EQ(unknown_cell.exit_code, 4) << unknown_cell.err;
  EXPECT_NE(unknown_cell.err.find("nope"), std::string::npos) << unknown_cell.err;
  EXPECT_EQ(Cli({"history", "--cell", "nope"}).exit_code, 4);
  EXPECT_EQ(Cli({"session", "get", "--cell", "c1", "--session", "999"}).exit_code, 4);
  EXPECT_EQ(Cli({"show", "--cell", "c1", "--active"}).exit_code, 4);

  // Nothing listens: unavailable, quickly.
  const auto start = Clock::now();
  RunResult down = CliProcess(dir_, {"--server", "127.0.0.1:" + std::to_string(UnusedPort()),
                                     "--timeout", "2", "cell", "list"})
                       .Wait();
  EXPECT_EQ(down.exit_code, 5) << down.err;
  EXPECT_NE(down.err.find("is handclaspd running"), std::string::npos) << down.err;
  EXPECT_LT(Clock::now() - start, std::chrono::seconds(10));
  RunResult watch_down = CliProcess(dir_, {"watch", "--cell", "c1", "--timeout", "2", "--server",
                                           "127.0.0.1:" + std::to_string(UnusedPort())})
                             .Wait(std::chrono::seconds(30));
  EXPECT_EQ(watch_down.exit_code, 5) << watch_down.err;
}

// A small well-formedness check of an HTML document: every non-void element
// is closed in order, self-closing ("/>") elements only inside <svg>. Empty
// when fine, else what is wrong.
std::string TagBalanceProblem(const std::string& html) {
  static const std::set<std::string> kVoid = {"meta", "br", "hr", "img", "input", "link", "wbr"};
  std::vector<std::string> open;
  size_t at = 0;
  while ((at = html.find('<', at)) != std::string::npos) {
    if (html.compare(at, 4, "<!--") == 0) {
      at = html.find("-->", at);
      if (at == std::string::npos) return "unterminated comment";
      continue;
    }
    const size_t end = html.find('>', at);
    if (end == std::string::npos) return "unterminated tag at " + std::to_string(at);
    const std::string tag = html.substr(at + 1, end - at - 1);
    at = end + 1;
    if (tag.empty()) return "empty tag";
    if (tag[0] == '!') continue;  // <!DOCTYPE html>
    const bool closing = tag[0] == '/';
    const size_t name_start = closing ? 1 : 0;
    const size_t name_end = tag.find_first_of(" \t\n/", name_start);
    const std::string name = tag.substr(
        name_start, name_end == std::string::npos ? std::string::npos : name_end - name_start);
    if (closing) {
      if (open.empty() || open.back() != name) {
        return "</" + name + "> closes <" + (open.empty() ? std::string("nothing") : open.back()) +
               ">";
      }
      open.pop_back();
    } else if (tag.back() == '/') {
      if (std::find(open.begin(), open.end(), "svg") == open.end()) {
        return "<" + name + "/> outside <svg>";
      }
    } else if (kVoid.count(name) == 0) {
      open.push_back(name);
      if (name == "style") {  // raw text up to </style>
        at = html.find("</style>", at);
        if (at == std::string::npos) return "unterminated <style>";
      }
    }
  }
  if (!open.empty()) return "<" + open.back() + "> never closed";
  return {};
}

size_t Occurrences(const std::string& text, const std::string& what) {
  size_t n = 0;
  for (size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

TEST_F(CliE2e, ReportWritesOneSelfContainedHtmlFile) {
  const std::string s1 = CellWithSession();
  Json({"point", "import", "--cell", "c1", "--session", s1, kExample});
  Json({"solve", "--cell", "c1", "--session", s1, "--method", "optimal", "--label", "first"});
  Json({"activate", "--cell", "c1", "--version", "1", "--reason", "commissioning"});
  // A second session: one point moved by 30 mm, solved robustly (an outlier).
  const std::string s2 = Json({"session", "open", "--cell", "c1"}).value("session", "");
  json points = Json({"point", "list", "--cell", "c1", "--session", s1});
  ASSERT_EQ(points["points"].size(), 12u);
  for (size_t i = 0; i < points["points"].size(); ++i) {
    const json& p = points["points"][i];
    const double dz = i == 4 ? 30.0 : 0.0;
    auto xyz = [](const json& v, double extra_z) {
      std::ostringstream s;
      s.precision(17);
      s << v["x"].get<double>() << "," << v["y"].get<double>() << ","
        << v["z"].get<double>() + extra_z;
      return s.str();
    };
    Json({"point", "add", "--cell", "c1", "--session", s2, "--p1", xyz(p["b1_p_mm"], dz), "--p2",
          xyz(p["b2_p_mm"], 0)});
  }
  Json({"solve", "--cell", "c1", "--session", s2, "--method", "robust"});
  Json({"solve", "--cell", "c1", "--session", s2, "--method", "paper"});
  Json({"activate", "--cell", "c1", "--version", "2", "--reason", "robust <b>recal</b>"});
  Json({"reject", "--cell", "c1", "--version", "3", "--reason", "paper only"});

  const std::string path = dir_ + "/report c1.html";
  json written = Json({"report", "--cell", "c1", "-o", path});
  EXPECT_EQ(written["versions"], 3);
  EXPECT_EQ(written["activation_events"], 2);
  const std::string html = ReadAll(path);
  ASSERT_FALSE(html.empty());
  EXPECT_EQ(html.rfind("<!DOCTYPE html>", 0), 0u);
  EXPECT_EQ(TagBalanceProblem(html), "");
  for (const char* id : {"timeline", "residuals", "layout"}) {
    EXPECT_NE(html.find(std::string("<svg id=\"") + id + "\""), std::string::npos) << id;
  }
  for (const char* v : {"1", "2", "3"}) {
    EXPECT_EQ(Occurrences(html, std::string("data-version=\"") + v + "\""), 2u) << v;
  }
  EXPECT_EQ(Occurrences(html, "class=\"event\""), 2u);
  EXPECT_NE(html.find("robust &lt;b&gt;recal&lt;/b&gt;"), std::string::npos);
  EXPECT_EQ(html.find("<b>recal"), std::string::npos);
  EXPECT_NE(html.find("commissioning"), std::string::npos);
  EXPECT_NE(html.find("REJECTED"), std::string::npos);
  EXPECT_NE(html.find("Active calibration"), std::string::npos);
  EXPECT_EQ(html.find("http://"), std::string::npos);
  EXPECT_EQ(html.find("https://"), std::string::npos);
  // The latest (v3, paper) has 12 residual bars and 12 points in each view.
  EXPECT_EQ(Occurrences(html, "<rect class=\"bar"), 12u);
  EXPECT_EQ(Occurrences(html, "<g class=\"point"), 24u);

  // Errors: an unknown cell, an unwritable file.
  EXPECT_EQ(Cli({"report", "--cell", "nope", "-o", dir_ + "/x.html"}).exit_code, 4);
  RunResult unwritable = Cli({"report", "--cell", "c1", "-o", dir_ + "/no/such/dir/r.html"});
  EXPECT_EQ(unwritable.exit_code, 1) << unwritable.err;
  EXPECT_NE(unwritable.err.find("cannot write"), std::string::npos) << unwritable.err;
}

TEST_F(CliE2e, WatchEndsWithStatusZeroOnSigint) {
  CellWithSession();
  CliProcess watch(dir_, {"--server", server_->target(), "watch", "--cell", "c1"});
  ASSERT_TRUE(watch.WaitStderr("watching", std::chrono::seconds(20)));
  watch.Signal(SIGINT);
  RunResult r = watch.Wait(std::chrono::seconds(20));
  EXPECT_EQ(r.exit_code, 0) << r.err;
}

}  // namespace
}  // namespace handclasp
