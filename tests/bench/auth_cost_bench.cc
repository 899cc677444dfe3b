// auth_cost_bench: what a call refused for its token costs handclaspd, now
// that the token is checked from the metadata before the request is decoded
// (server/call_gate.h). Three rows, each run one call after the other on one
// connection:
//
//   valid small    GetCell with the admin's token (the ordinary call)
//   refused 15MiB  AddPoints with a 15 MiB body (about 250,000 full points)
//                  and a wrong token: UNAUTHENTICATED
//   decoded 15MiB  the same body with the admin's token: decoded, then refused
//                  by the handler (more than 10,000 points): INVALID_ARGUMENT.
//                  What a refused call would cost if the token were checked
//                  after the decode, as before the gate.
//
// Prints per row: calls, calls/s, p50 and p99 latency in ms, and the server's
// CPU time per call (utime + stime of /proc/<pid>/stat, before and after the
// row, so it counts only the server process, whatever else loads the
// machine); then the ratios refused/valid (p50) and refused/decoded (CPU).
//
// Usage: auth_cost_bench [--refused N (1000)] [--valid N (1000)] [--decoded N (20)] [--check]
// It starts build's handclaspd on 127.0.0.1:0 with --tokens and a fresh
// database in a temp folder (removed at the end). Built by
// tests/bench/auth_cost.cmake (target auth_cost_bench).
//
// --check (ctest bench.auth_cost_check): 100 refused, 200 valid, 10 decoded by
// default; every call must get its expected code, and a refused call must
// cost the server at most 0.75 of the CPU of a decoded one (kCheckMaxCpuRatio).
// The bound is loose on purpose: measured on the 2-core test machine a
// refused call costs 0.35-0.5 of a decoded one (the receive of 15 MiB
// stays), and a server that decodes before it checks the token costs the
// same for both (measured 1.4). Exit 1 when it fails.
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <future>
#include <iterator>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "client/lib/client.h"
#include "handclasp/v1/handclasp.pb.h"
#include "tests/bench/quantile.h"
#include "tests/e2e/server_process.h"

namespace {

namespace v1 = ::handclasp::v1;
using Clock = std::chrono::steady_clock;

constexpr const char* kAdminToken = "auth-cost-bench-admin-token";
constexpr size_t kBodyBytes = size_t{15} << 20;
// --check: a refused 15 MiB call may cost the server at most this share of
// the CPU of decoding the same body.
constexpr double kCheckMaxCpuRatio = 0.75;

struct Flags {
  int refused = 1000;
  int valid = 1000;
  int decoded = 20;
  bool check = false;
};

bool ParseFlags(int argc, char** argv, Flags* flags) {
  bool refused = false, valid = false, decoded = false;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    const bool has_value = i + 1 < argc;
    if (arg == "--refused" && has_value) {
      flags->refused = std::atoi(argv[++i]);
      refused = true;
    } else if (arg == "--valid" && has_value) {
      flags->valid = std::atoi(argv[++i]);
      valid = true;
    } else if (arg == "--decoded" && has_value) {
      flags->decoded = std::atoi(argv[++i]);
      decoded = true;
    } else if (arg == "--check") {
      flags->check = true;
    } else {
      return false;
    }
  }
  if (flags->check) {
    if (!refused) flags->refused = 100;
    if (!valid) flags->valid = 200;
    if (!decoded) flags->decoded = 10;
  }
  return flags->refused > 0 && flags->valid > 0 && flags->decoded > 0;
}

// The tokens file line's hash, from `handclaspd hash-token` (token on stdin).
std::string HashToken(const std::string& token) {
  FILE* pipe =
      popen(("printf '%s\\n' '" + token + "' | " HANDCLASPD_PATH " hash-token").c_str(), "r");
  if (pipe == nullptr) return {};
  char buf[128] = {};
  std::string out = fgets(buf, sizeof buf, pipe) != nullptr ? buf : "";
  pclose(pipe);
  while (!out.empty() && (out.back() == '\n' || out.back() == '\r')) out.pop_back();
  return out;
}

// CPU time (user + system) of process `pid` so far, in ms.
double CpuMs(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  const std::string stat((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::istringstream fields(stat.substr(stat.rfind(')') + 2));  // after "(comm) "
  std::string field;
  double ticks = 0;
  for (int i = 3; i <= 15 && fields >> field; ++i) {
    if (i >= 14) ticks += std::stod(field);  // utime, stime
  }
  return ticks * 1000.0 / static_cast<double>(sysconf(_SC_CLK_TCK));
}

// An AddPointsRequest for `session` of just under 15 MiB of full points.
std::string BigAddPointsBody(const std::string& session) {
  v1::Point point;
  for (v1::Vector3* p : {point.mutable_b1_p_mm(), point.mutable_b2_p_mm()}) {
    p->set_x(1234.5678);
    p->set_y(-876.54321);
    p->set_z(1500.125);
  }
  v1::AddPointsRequest request;
  request.set_parent(session);
  const size_t per_point = point.ByteSizeLong() + 2;  // tag and one-byte length
  const size_t n = (kBodyBytes - request.ByteSizeLong()) / per_point;
  for (size_t i = 0; i < n; ++i) *request.add_points() = point;
  return request.SerializeAsString();
}

struct Row {
  std::string name;
  std::vector<double> ms;
  double cpu_ms_per_call = 0;
  double seconds = 0;
  int unexpected = 0;
};

Row Run(const std::string& name, int n, pid_t server, const std::function<grpc::StatusCode()>& call,
        grpc::StatusCode expected) {
  Row row;
  row.name = name;
  row.ms.reserve(n);
  const double cpu_before = CpuMs(server);
  const auto start = Clock::now();
  for (int i = 0; i < n; ++i) {
    const auto t0 = Clock::now();
    const grpc::StatusCode code = call();
    row.ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
    if (code != expected) {
      if (row.unexpected++ < 3) {
        std::fprintf(stderr, "%s: call %d answered code %d, expected %d\n", name.c_str(), i,
                     static_cast<int>(code), static_cast<int>(expected));
      }
    }
  }
  row.seconds = std::chrono::duration<double>(Clock::now() - start).count();
  row.cpu_ms_per_call = (CpuMs(server) - cpu_before) / n;
  std::sort(row.ms.begin(), row.ms.end());
  return row;
}

grpc::StatusCode RawCall(grpc::GenericStub& stub, const std::string& method,
                         const grpc::ByteBuffer& request, const std::string& token) {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  context.AddMetadata("authorization", "Bearer " + token);
  grpc::ByteBuffer reply;
  std::promise<grpc::Status> done;
  stub.UnaryCall(&context, "/handclasp.v1.HandclaspService/" + method, grpc::StubOptions(),
                 &request, &reply, [&done](grpc::Status s) { done.set_value(std::move(s)); });
  return done.get_future().get().error_code();
}

grpc::ByteBuffer AsByteBuffer(const std::string& bytes) {
  grpc::Slice slice(bytes);
  return grpc::ByteBuffer(&slice, 1);
}

}  // namespace

int main(int argc, char** argv) {
  Flags flags;
  if (!ParseFlags(argc, argv, &flags)) {
    std::fprintf(stderr,
                 "usage: auth_cost_bench [--refused N (1000; 100 with --check)]\n"
                 "                       [--valid N (1000; 200 with --check)]\n"
                 "                       [--decoded N (20; 10 with --check)] [--check]\n");
    return 2;
  }
  const std::string dir = handclasp::testing::MakeTempDir();
  if (dir.empty()) {
    std::fprintf(stderr, "cannot make a temp folder\n");
    return 1;
  }
  const std::string hash = HashToken(kAdminToken);
  {
    std::ofstream tokens(dir + "/tokens");
    tokens << hash << " admin name=bench-admin\n";
  }
  int exit_code = 0;
  {
    handclasp::testing::ServerProcess server(dir, dir + "/var/handclasp.db");
    server.set_extra_args({"--tokens", dir + "/tokens"});
    server.set_log_level("warn");  // no log line per call in the measured CPU
    std::string error;
    if (hash.size() != 64 || !server.Start(&error) || !server.WaitServing()) {
      std::fprintf(stderr, "cannot start handclaspd: %s\n%s\n", error.c_str(),
                   server.stderr_text().c_str());
      handclasp::testing::RemoveDir(dir);
      return 1;
    }
    handclasp::client::ConnectionOptions options;
    options.target = server.target();
    options.token = kAdminToken;
    handclasp::client::Client admin(options);
    v1::Cell cell;
    cell.mutable_robot1()->set_mount("floor");
    cell.mutable_robot2()->set_mount("wall");
    auto created = admin.CreateCell("c1", cell);
    auto session = admin.CreateSession("cells/c1", v1::Session());
    if (!created.ok() || !session.ok()) {
      std::fprintf(stderr, "cannot set up the cell and session\n");
      handclasp::testing::RemoveDir(dir);
      return 1;
    }

    grpc::ChannelArguments args;
    args.SetMaxSendMessageSize(-1);
    auto channel =
        grpc::CreateCustomChannel(server.target(), grpc::InsecureChannelCredentials(), args);
    grpc::GenericStub stub(channel);
    const grpc::ByteBuffer big = AsByteBuffer(BigAddPointsBody(session->name()));
    v1::GetCellRequest get;
    get.set_name("cells/c1");
    const grpc::ByteBuffer small = AsByteBuffer(get.SerializeAsString());
    std::printf("auth_cost_bench: handclaspd %s, body %.1f MiB\n", server.target().c_str(),
                static_cast<double>(big.Length()) / (1 << 20));

    std::vector<Row> rows;
    rows.push_back(Run(
        "valid small", flags.valid, server.pid(),
        [&] { return RawCall(stub, "GetCell", small, kAdminToken); }, grpc::StatusCode::OK));
    rows.push_back(Run(
        "refused 15MiB", flags.refused, server.pid(),
        [&] { return RawCall(stub, "AddPoints", big, "not-the-token"); },
        grpc::StatusCode::UNAUTHENTICATED));
    rows.push_back(Run(
        "decoded 15MiB", flags.decoded, server.pid(),
        [&] { return RawCall(stub, "AddPoints", big, kAdminToken); },
        grpc::StatusCode::INVALID_ARGUMENT));

    std::printf("%-14s %7s %9s %9s %9s %14s\n", "row", "calls", "calls/s", "p50 ms", "p99 ms",
                "server CPU ms");
    for (const Row& r : rows) {
      std::printf("%-14s %7zu %9.1f %9.2f %9.2f %14.2f\n", r.name.c_str(), r.ms.size(),
                  static_cast<double>(r.ms.size()) / r.seconds,
                  handclasp::testing::QuantileOfSorted(r.ms, 0.50),
                  handclasp::testing::QuantileOfSorted(r.ms, 0.99), r.cpu_ms_per_call);
      if (r.unexpected > 0) {
        std::printf("  %d call(s) of %s got an unexpected code\n", r.unexpected, r.name.c_str());
        exit_code = 1;
      }
    }
    const Row& valid = rows[0];
    const Row& refused = rows[1];
    const Row& decoded = rows[2];
    const double latency_ratio = handclasp::testing::QuantileOfSorted(refused.ms, 0.50) /
                                 handclasp::testing::QuantileOfSorted(valid.ms, 0.50);
    const double cpu_ratio =
        decoded.cpu_ms_per_call > 0 ? refused.cpu_ms_per_call / decoded.cpu_ms_per_call : 0;
    const double cpu_vs_valid =
        valid.cpu_ms_per_call > 0 ? refused.cpu_ms_per_call / valid.cpu_ms_per_call : 0;
    std::printf("refused/valid: p50 %.1fx, server CPU %.1fx\n", latency_ratio, cpu_vs_valid);
    std::printf("refused/decoded: server CPU %.2f (--check: at most %.2f)\n", cpu_ratio,
                kCheckMaxCpuRatio);
    if (flags.check && !(decoded.cpu_ms_per_call > 0 && cpu_ratio <= kCheckMaxCpuRatio)) {
      std::printf(
          "CHECK FAILED: a refused 15 MiB call cost the server %.2f ms of CPU, %.2f of "
          "the %.2f ms a decoded one costs (at most %.2f allowed): is the token checked "
          "after the decode?\n",
          refused.cpu_ms_per_call, cpu_ratio, decoded.cpu_ms_per_call, kCheckMaxCpuRatio);
      exit_code = 1;
    }
    if (server.Terminate() != 0) {
      std::fprintf(stderr, "handclaspd did not exit 0 on SIGTERM\n");
      exit_code = 1;
    }
  }
  handclasp::testing::RemoveDir(dir);
  return exit_code;
}
