// End-to-end tests of handclaspd's transport security and tokens: the real
// server on loopback, driven by the client library. TLS certificates are made
// with the openssl CLI at test time in a temp folder (never committed).
#include <grpcpp/generic/generic_stub.h>
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <Eigen/Core>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <future>
#include <iostream>
#include <iterator>
#include <map>
#include <memory>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "client/lib/client.h"
#include "core/rotation.h"
#include "tests/e2e/server_process.h"

namespace handclasp {
namespace {

using client::Client;
using client::ConnectionOptions;
using handclasp::StatusCode;
using testing::ServerProcess;

bool Shell(const std::string& command) { return std::system(command.c_str()) == 0; }

void WriteFile(const std::string& path, const std::string& text) {
  std::ofstream out(path);
  out << text;
}

// A CA, a server certificate for 127.0.0.1/localhost and a client
// certificate, all signed by the CA; plus a second CA that signed nothing the
// server trusts (for an untrusted client certificate).
struct Certs {
  std::string dir;
  std::string ca, server_cert, server_key, client_cert, client_key;
  std::string rogue_cert, rogue_key;

  bool Make(std::string* error) {
    dir = testing::MakeTempDir();
    if (dir.empty()) return false;
    const std::string d = dir + "/";
    WriteFile(d + "server.ext",
              "subjectAltName=IP:127.0.0.1,DNS:localhost\nextendedKeyUsage=serverAuth\n");
    WriteFile(d + "client.ext", "extendedKeyUsage=clientAuth\n");
    const std::string ec = "-newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes";
    const std::string q = " >>" + d + "openssl.log 2>&1";
    const std::vector<std::string> steps = {
        "openssl req -x509 " + ec + " -keyout " + d + "ca.key -out " + d +
            "ca.pem -days 2 -subj /CN=handclasp-test-ca -addext basicConstraints=critical,CA:TRUE "
            "-addext keyUsage=critical,keyCertSign,cRLSign" +
            q,
        "openssl req -x509 " + ec + " -keyout " + d + "rogue-ca.key -out " + d +
            "rogue-ca.pem -days 2 -subj /CN=rogue-ca -addext basicConstraints=critical,CA:TRUE "
            "-addext keyUsage=critical,keyCertSign,cRLSign" +
            q,
        "openssl req " + ec + " -keyout " + d + "server.key -out " + d +
            "server.csr -subj /CN=localhost" + q,
        "openssl x509 -req -in " + d + "server.csr -CA " + d + "ca.pem -CAkey " + d +
            "ca.key -CAcreateserial -days 2 -extfile " + d + "server.ext -out " + d + "server.pem" +
            q,
        "openssl req " + ec + " -keyout " + d + "client.key -out " + d +
            "client.csr -subj /CN=cell-pc-1" + q,
        "openssl x509 -req -in " + d + "client.csr -CA " + d + "ca.pem -CAkey " + d +
            "ca.key -CAcreateserial -days 2 -extfile " + d + "client.ext -out " + d + "client.pem" +
            q,
        "openssl req " + ec + " -keyout " + d + "rogue.key -out " + d +
            "rogue.csr -subj /CN=rogue" + q,
        "openssl x509 -req -in " + d + "rogue.csr -CA " + d + "rogue-ca.pem -CAkey " + d +
            "rogue-ca.key -CAcreateserial -days 2 -extfile " + d + "client.ext -out " + d +
            "rogue.pem" + q,
    };
    for (const std::string& step : steps) {
      if (!Shell(step)) {
        *error = "openssl failed: " + step;
        return false;
      }
    }
    ca = d + "ca.pem";
    server_cert = d + "server.pem";
    server_key = d + "server.key";
    client_cert = d + "client.pem";
    client_key = d + "client.key";
    rogue_cert = d + "rogue.pem";
    rogue_key = d + "rogue.key";
    return true;
  }
};

v1::Cell TestCell() {
  v1::Cell cell;
  cell.set_display_name("test cell");
  cell.mutable_robot1()->set_mount("floor");
  cell.mutable_robot2()->set_mount("wall");
  return cell;
}

class SecurityTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    certs_ = new Certs();
    std::string error;
    if (!certs_->Make(&error)) {
      cert_error_ = new std::string(error.empty() ? "cannot make a temp dir" : error);
    }
  }
  static void TearDownTestSuite() {
    testing::RemoveDir(certs_->dir);
    delete certs_;
    certs_ = nullptr;
    delete cert_error_;
    cert_error_ = nullptr;
  }

  void SetUp() override {
    ASSERT_EQ(cert_error_, nullptr) << *cert_error_;
    dir_ = testing::MakeTempDir();
    ASSERT_FALSE(dir_.empty());
    server_ = std::make_unique<ServerProcess>(dir_, dir_ + "/var/handclasp.db");
  }

  void TearDown() override {
    server_.reset();
    if (!HasFailure()) testing::RemoveDir(dir_);
  }

  // Starts the server with `args` and waits for it to serve (health checked
  // over `health_credentials`).
  void Start(std::vector<std::string> args,
             std::shared_ptr<grpc::ChannelCredentials> health_credentials = nullptr) {
    server_->set_extra_args(std::move(args));
    server_->set_credentials(std::move(health_credentials));
    std::string error;
    ASSERT_TRUE(server_->Start(&error)) << error;
    ASSERT_TRUE(server_->WaitServing()) << server_->stderr_text();
  }

  ConnectionOptions Options(client::TlsOptions tls = {}, std::string token = {}) const {
    ConnectionOptions options;
    options.target = server_->target();
    options.timeout = std::chrono::seconds(5);
    options.retry.max_attempts = 1;
    options.tls = std::move(tls);
    options.token = std::move(token);
    return options;
  }

  std::shared_ptr<grpc::ChannelCredentials> MtlsCredentials() const {
    std::string error;
    return client::MakeChannelCredentials({certs_->ca, certs_->client_cert, certs_->client_key},
                                          &error);
  }

  static Certs* certs_;
  static std::string* cert_error_;
  std::string dir_;
  std::unique_ptr<ServerProcess> server_;
};

Certs* SecurityTest::certs_ = nullptr;
std::string* SecurityTest::cert_error_ = nullptr;

// --- TLS ----------------------------------------------------------------------

TEST_F(SecurityTest, TlsServesAClientThatTrustsTheCa) {
  std::string error;
  Start({"--tls-cert", certs_->server_cert, "--tls-key", certs_->server_key},
        client::MakeChannelCredentials({certs_->ca, "", ""}, &error));
  Client client(Options({certs_->ca, "", ""}));
  auto created = client.CreateCell("c1", TestCell());
  ASSERT_TRUE(created.ok()) << created.status().message();
  auto got = client.GetCell("cells/c1");
  ASSERT_TRUE(got.ok()) << got.status().message();
  EXPECT_EQ(got->display_name(), "test cell");
  EXPECT_NE(server_->stderr_text().find("TLS on"), std::string::npos);
}

TEST_F(SecurityTest, PlaintextClientToTlsServerFailsCleanly) {
  std::string error;
  Start({"--tls-cert", certs_->server_cert, "--tls-key", certs_->server_key},
        client::MakeChannelCredentials({certs_->ca, "", ""}, &error));
  Client plaintext(Options());
  auto got = plaintext.ListCells(v1::ListCellsRequest());
  ASSERT_FALSE(got.ok());
  EXPECT_EQ(got.status().code(), StatusCode::kUnavailable) << got.status().message();
  // The server is still there and serves a TLS client.
  Client tls(Options({certs_->ca, "", ""}));
  EXPECT_TRUE(tls.ListCells(v1::ListCellsRequest()).ok());
  EXPECT_TRUE(server_->running());
}

TEST_F(SecurityTest, TlsClientThatDoesNotTrustTheServerFails) {
  std::string error;
  Start({"--tls-cert", certs_->server_cert, "--tls-key", certs_->server_key},
        client::MakeChannelCredentials({certs_->ca, "", ""}, &error));
  // Trusts only the rogue CA, which did not sign the server's certificate.
  Client client(Options({certs_->dir + "/rogue-ca.pem", "", ""}));
  auto got = client.ListCells(v1::ListCellsRequest());
  ASSERT_FALSE(got.ok());
  EXPECT_EQ(got.status().code(), StatusCode::kUnavailable) << got.status().message();
}

TEST_F(SecurityTest, MutualTlsAcceptsOnlyClientsWithATrustedCertificate) {
  Start({"--tls-cert", certs_->server_cert, "--tls-key", certs_->server_key, "--tls-client-ca",
         certs_->ca},
        MtlsCredentials());
  Client good(Options({certs_->ca, certs_->client_cert, certs_->client_key}));
  auto created = good.CreateCell("c1", TestCell());
  ASSERT_TRUE(created.ok()) << created.status().message();

  Client no_cert(Options({certs_->ca, "", ""}));
  auto denied = no_cert.GetCell("cells/c1");
  ASSERT_FALSE(denied.ok());
  EXPECT_EQ(denied.status().code(), StatusCode::kUnavailable) << denied.status().message();

  Client rogue(Options({certs_->ca, certs_->rogue_cert, certs_->rogue_key}));
  auto rogue_got = rogue.GetCell("cells/c1");
  ASSERT_FALSE(rogue_got.ok());
  EXPECT_EQ(rogue_got.status().code(), StatusCode::kUnavailable) << rogue_got.status().message();

  // No crash: the server still serves the good client.
  EXPECT_TRUE(good.GetCell("cells/c1").ok());
  EXPECT_TRUE(server_->running());
}

TEST_F(SecurityTest, ClientWithUnreadableTlsFilesFailsWithInvalidArgument) {
  Start({});
  Client client(Options({dir_ + "/no-such-ca.pem", "", ""}));
  auto got = client.ListCells(v1::ListCellsRequest());
  ASSERT_FALSE(got.ok());
  EXPECT_EQ(got.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(got.status().message().find("--ca"), std::string::npos);
}

TEST_F(SecurityTest, NonLoopbackAddressWithoutTlsIsRefusedBeforeBinding) {
  std::string error;
  // Refused at start-up, before the database is opened or anything bound.
  EXPECT_FALSE(server_->Start(&error, "0.0.0.0:0", std::chrono::seconds(10)));
  EXPECT_NE(error.find("status 2"), std::string::npos) << error;
  EXPECT_NE(error.find("refusing to listen on 0.0.0.0:0"), std::string::npos) << error;
  EXPECT_NE(error.find("--allow-insecure"), std::string::npos) << error;

  // TLS but no tokens: still refused (anyone could change calibrations).
  server_->set_extra_args({"--tls-cert", certs_->server_cert, "--tls-key", certs_->server_key});
  EXPECT_FALSE(server_->Start(&error, "0.0.0.0:0", std::chrono::seconds(10)));
  EXPECT_NE(error.find("tokens (--tokens)"), std::string::npos) << error;
}

TEST_F(SecurityTest, LoopbackPlaintextIsAllowedAndSaysAuthenticationIsOff) {
  Start({});
  Client client(Options());
  EXPECT_TRUE(client.ListCells(v1::ListCellsRequest()).ok());
  EXPECT_NE(server_->stderr_text().find("authentication is OFF"), std::string::npos);
}

// --- tokens -------------------------------------------------------------------

// Runs `command`; its stdout, and its exit status in *status.
std::string Capture(const std::string& command, int* status) {
  std::string out;
  FILE* pipe = popen(command.c_str(), "r");
  if (pipe == nullptr) {
    *status = -1;
    return out;
  }
  char buf[256];
  while (fgets(buf, sizeof buf, pipe) != nullptr) out += buf;
  const int rc = pclose(pipe);
  *status = WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
  return out;
}

// The tokens file line's hash, from `handclaspd hash-token` (token on stdin).
std::string HashToken(const std::string& token) {
  int status = 0;
  std::string out = Capture(
      "printf '%s\\n' '" + token + "' | " + std::string(HANDCLASPD_PATH) + " hash-token", &status);
  EXPECT_EQ(status, 0);
  while (!out.empty() && out.back() == '\n') out.pop_back();
  EXPECT_EQ(out.size(), 64u) << out;
  return out;
}

const Eigen::Matrix3d kTrueR = Rz(DegToRad(30.0)) * Ry(DegToRad(90.0)) * Rz(DegToRad(-50.0));
const Eigen::Vector3d kTrueT(1500.0, -200.0, 800.0);

v1::AddPointsRequest PointsFor(const std::string& session, int n = 12) {
  std::mt19937 rng(77);
  std::uniform_real_distribution<double> pos(-800.0, 800.0);
  std::normal_distribution<double> noise(0.0, 0.05);
  v1::AddPointsRequest request;
  request.set_parent(session);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d p2(pos(rng), pos(rng), pos(rng) + 1000.0);
    const Eigen::Vector3d p1 =
        kTrueR * p2 + kTrueT + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    v1::Point* out = request.add_points();
    out->mutable_b1_p_mm()->set_x(p1.x());
    out->mutable_b1_p_mm()->set_y(p1.y());
    out->mutable_b1_p_mm()->set_z(p1.z());
    out->mutable_b2_p_mm()->set_x(p2.x());
    out->mutable_b2_p_mm()->set_y(p2.y());
    out->mutable_b2_p_mm()->set_z(p2.z());
  }
  return request;
}

constexpr const char* kAdmin = "admin-token-5f1e0c";
constexpr const char* kEngineer = "engineer-token-93b2aa";
constexpr const char* kJob = "job-token-0d7c41";
constexpr const char* kCellPc = "cellpc-token-c1-6ab0f2";

class TokensTest : public SecurityTest {
 protected:
  void SetUp() override {
    SecurityTest::SetUp();
    if (HasFatalFailure()) return;
    tokens_path_ = dir_ + "/tokens";
    WriteFile(tokens_path_, "# handclasp tokens: sha256 role [cells=...] [name=...]\n" +
                                HashToken(kAdmin) + " admin name=alice\n" + HashToken(kEngineer) +
                                " engineer name=bob   # the cell engineer\n" + HashToken(kJob) +
                                " job name=recalibration-job\n\n" + HashToken(kCellPc) +
                                " cell-pc cells=c1 name=pc-c1\n");
    std::vector<std::string> args = {"--tokens", tokens_path_};
    for (std::string& arg : ServerArgs()) args.push_back(std::move(arg));
    Start(std::move(args));
    admin_ = std::make_unique<Client>(Options({}, kAdmin));
    for (const char* cell : {"c1", "c2"}) {
      auto created = admin_->CreateCell(cell, TestCell());
      ASSERT_TRUE(created.ok()) << created.status().message();
    }
  }
  void TearDown() override {
    admin_.reset();
    SecurityTest::TearDown();
  }
  // Flags the server gets besides --tokens.
  virtual std::vector<std::string> ServerArgs() const { return {}; }

  // Public: used by the table's lambdas.
 public:
  // A session with 12 points on `cell`, made by the admin.
  std::string NewSession(const std::string& cell) {
    auto session = admin_->CreateSession("cells/" + cell, v1::Session());
    EXPECT_TRUE(session.ok()) << session.status().message();
    if (!session.ok()) return {};
    auto added = admin_->AddPoints(PointsFor(session->name()));
    EXPECT_TRUE(added.ok()) << added.status().message();
    return session->name();
  }
  std::string FirstPoint(const std::string& session) {
    v1::ListPointsRequest request;
    request.set_parent(session);
    auto points = admin_->ListPoints(request);
    EXPECT_TRUE(points.ok() && points->points_size() > 0);
    return points.ok() && points->points_size() > 0 ? points->points(0).name() : std::string();
  }
  // A solved (not yet active) calibration of `cell`, made by the admin.
  std::string NewCalibration(const std::string& cell) {
    v1::SolveSessionRequest request;
    request.set_name(NewSession(cell));
    auto c = admin_->SolveSession(request);
    EXPECT_TRUE(c.ok()) << c.status().message();
    return c.ok() ? c->name() : std::string();
  }

  std::string tokens_path_;
  std::unique_ptr<Client> admin_;
};

TEST_F(TokensTest, MissingOrWrongTokenIsUnauthenticated) {
  for (const std::string& token :
       {std::string(), std::string("not-a-token"), HashToken(kAdmin), std::string(kAdmin) + "x"}) {
    Client client(Options({}, token));
    auto got = client.GetCell("cells/c1");
    ASSERT_FALSE(got.ok()) << "token '" << token << "'";
    EXPECT_EQ(got.status().code(), StatusCode::kUnauthenticated) << got.status().message();
  }
  // Another scheme than Bearer.
  auto channel = grpc::CreateChannel(server_->target(), grpc::InsecureChannelCredentials());
  auto stub = v1::HandclaspService::NewStub(channel);
  grpc::ClientContext context;
  context.AddMetadata("authorization", std::string("Basic ") + kAdmin);
  v1::GetCellRequest request;
  request.set_name("cells/c1");
  v1::Cell cell;
  EXPECT_EQ(client::FromGrpcStatus(stub->GetCell(&context, request, &cell)).code(),
            StatusCode::kUnauthenticated);
}

struct Case {
  const char* token;
  const char* what;
  StatusCode expected;
  // Prepares as admin (through the fixture) and acts with `as`.
  std::function<handclasp::Status(TokensTest&, Client& as)> act;
};

TEST_F(TokensTest, EachRoleIsAllowedAndDeniedAsSpecified) {
  using TT = TokensTest;
  const StatusCode kOk = StatusCode::kOk;
  const StatusCode kDenied = StatusCode::kPermissionDenied;
  int serial = 0;
  const auto create_cell = [&serial](TT&, Client& as) {
    return as.CreateCell("x" + std::to_string(++serial), TestCell()).status();
  };
  const auto list_cells = [](TT&, Client& as) {
    return as.ListCells(v1::ListCellsRequest()).status();
  };
  const auto get_cell = [](const char* cell) {
    return [cell](TT&, Client& as) { return as.GetCell(std::string("cells/") + cell).status(); };
  };
  const auto create_session = [](const char* cell) {
    return [cell](TT&, Client& as) {
      return as.CreateSession(std::string("cells/") + cell, v1::Session()).status();
    };
  };
  const auto add_points = [](const char* cell) {
    return [cell](TT& t, Client& as) {
      auto session = t.admin_->CreateSession(std::string("cells/") + cell, v1::Session());
      return as.AddPoints(PointsFor(session.ok() ? session->name() : "")).status();
    };
  };
  const auto list_points = [](const char* cell) {
    return [cell](TT& t, Client& as) {
      v1::ListPointsRequest request;
      request.set_parent(t.NewSession(cell));
      return as.ListPoints(request).status();
    };
  };
  const auto exclude_point = [](TT& t, Client& as) {
    return as.ExcludePoint(t.FirstPoint(t.NewSession("c1")), "outlier").status();
  };
  const auto solve = [](const char* cell) {
    return [cell](TT& t, Client& as) {
      v1::SolveSessionRequest request;
      request.set_name(t.NewSession(cell));
      return as.SolveSession(request).status();
    };
  };
  const auto activate = [](TT& t, Client& as) {
    return as.ActivateCalibration(t.NewCalibration("c1"), "test").status();
  };
  const auto reject = [](TT& t, Client& as) {
    return as.RejectCalibration(t.NewCalibration("c1"), "test").status();
  };
  const auto compare = [](const char* a, const char* b) {
    return [a, b](TT& t, Client& as) {
      v1::CompareCalibrationsRequest request;
      request.set_name_a(t.NewCalibration(a));
      request.set_name_b(t.NewCalibration(b));
      return as.CompareCalibrations(request).status();
    };
  };
  const auto watch = [](const char* cell) {
    return [cell](TT&, Client& as) {
      v1::WatchCalibrationsRequest request;
      request.set_parent(std::string("cells/") + cell);
      auto stream = as.WatchCalibrations(request, std::chrono::milliseconds(500));
      v1::ActivationEvent event;
      while (stream->Next(&event)) {
      }
      const handclasp::Status s = stream->Finish();
      // A stream allowed to run ends by its deadline.
      return s.code() == StatusCode::kDeadlineExceeded ? handclasp::OkStatus() : s;
    };
  };

  const auto audit = [](const char* cell) {
    return [cell](TT&, Client& as) {
      v1::ListAuditEventsRequest request;
      request.set_parent(std::string("cells/") + cell);
      return as.ListAuditEvents(request).status();
    };
  };

  const std::vector<Case> cases = {
      // Cells: only the admin creates them; ListCells spans cells.
      {kAdmin, "CreateCell", kOk, create_cell},
      {kEngineer, "CreateCell", kDenied, create_cell},
      {kJob, "CreateCell", kDenied, create_cell},
      {kCellPc, "CreateCell", kDenied, create_cell},
      {kAdmin, "ListCells", kOk, list_cells},
      {kEngineer, "ListCells", kOk, list_cells},
      {kJob, "ListCells", kOk, list_cells},
      {kCellPc, "ListCells", kDenied, list_cells},
      {kEngineer, "GetCell c2", kOk, get_cell("c2")},
      {kCellPc, "GetCell c1", kOk, get_cell("c1")},
      {kCellPc, "GetCell c2 (foreign)", kDenied, get_cell("c2")},
      {kJob, "GetCell c1", kOk, get_cell("c1")},
      // Sessions and points: the cell PC on its own cells (and the admin).
      {kCellPc, "CreateSession c1", kOk, create_session("c1")},
      {kCellPc, "CreateSession c2 (foreign)", kDenied, create_session("c2")},
      {kAdmin, "CreateSession c2", kOk, create_session("c2")},
      {kEngineer, "CreateSession c1", kDenied, create_session("c1")},
      {kJob, "CreateSession c1", kDenied, create_session("c1")},
      {kCellPc, "AddPoints c1", kOk, add_points("c1")},
      {kCellPc, "AddPoints c2 (foreign)", kDenied, add_points("c2")},
      {kEngineer, "AddPoints c1", kDenied, add_points("c1")},
      {kJob, "AddPoints c1", kDenied, add_points("c1")},
      {kCellPc, "ListPoints c1", kOk, list_points("c1")},
      {kCellPc, "ListPoints c2 (foreign)", kDenied, list_points("c2")},
      {kEngineer, "ListPoints c2", kOk, list_points("c2")},
      // Excluding points, solving, activating, rejecting.
      {kEngineer, "ExcludePoint", kOk, exclude_point},
      {kCellPc, "ExcludePoint", kDenied, exclude_point},
      {kJob, "ExcludePoint", kDenied, exclude_point},
      {kEngineer, "SolveSession c1", kOk, solve("c1")},
      {kJob, "SolveSession c2", kOk, solve("c2")},
      {kCellPc, "SolveSession c1", kDenied, solve("c1")},
      {kJob, "ActivateCalibration", kOk, activate},
      {kEngineer, "ActivateCalibration", kOk, activate},
      {kCellPc, "ActivateCalibration", kDenied, activate},
      {kEngineer, "RejectCalibration", kOk, reject},
      {kJob, "RejectCalibration", kOk, reject},
      {kCellPc, "RejectCalibration", kDenied, reject},
      {kEngineer, "CompareCalibrations c1 c2", kOk, compare("c1", "c2")},
      {kCellPc, "CompareCalibrations c1 c1", kOk, compare("c1", "c1")},
      {kCellPc, "CompareCalibrations c1 c2 (foreign)", kDenied, compare("c1", "c2")},
      {kCellPc, "WatchCalibrations c1", kOk, watch("c1")},
      {kCellPc, "WatchCalibrations c2 (foreign)", kDenied, watch("c2")},
      {kJob, "WatchCalibrations c1", kOk, watch("c1")},
      // The audit log: read access.
      {kEngineer, "ListAuditEvents c2", kOk, audit("c2")},
      {kAdmin, "ListAuditEvents c1", kOk, audit("c1")},
      {kCellPc, "ListAuditEvents c1", kOk, audit("c1")},
      {kCellPc, "ListAuditEvents c2 (foreign)", kDenied, audit("c2")},
      {kJob, "ListAuditEvents c1", kOk, audit("c1")},
  };
  for (const Case& c : cases) {
    Client as(Options({}, c.token));
    const handclasp::Status status = c.act(*this, as);
    EXPECT_EQ(status.code(), c.expected) << c.token << " " << c.what << ": " << status.message();
  }
  // The tokens themselves never reach the log.
  const std::string log = server_->stderr_text();
  for (const char* token : {kAdmin, kEngineer, kJob, kCellPc}) {
    EXPECT_EQ(log.find(token), std::string::npos) << token;
  }
  EXPECT_NE(log.find("token=pc-c1"), std::string::npos);
}

TEST_F(TokensTest, TheTokenNameIsTheRecordedActor) {
  ConnectionOptions options = Options({}, kCellPc);
  options.actor = "mallory";  // ignored: the token names the caller
  Client pc(options);
  auto session = pc.CreateSession("cells/c1", v1::Session());
  ASSERT_TRUE(session.ok()) << session.status().message();
  EXPECT_EQ(session->opened_by(), "pc-c1");
  auto added = pc.AddPoints(PointsFor(session->name()));
  ASSERT_TRUE(added.ok()) << added.status().message();
  EXPECT_EQ(added->points(0).actor(), "pc-c1");
  auto cell = admin_->GetCell("cells/c1");
  ASSERT_TRUE(cell.ok());
  EXPECT_EQ(cell->created_by(), "alice");
  // The audit log records the token's name, never what the client claims.
  v1::ListAuditEventsRequest request;
  request.set_parent("cells/c1");
  auto events = admin_->ListAuditEvents(request);
  ASSERT_TRUE(events.ok()) << events.status().message();
  ASSERT_EQ(events->events_size(), 3);
  EXPECT_EQ(events->events(0).action(), "AddPoints");
  EXPECT_EQ(events->events(0).actor(), "pc-c1");
  EXPECT_EQ(events->events(1).action(), "CreateSession");
  EXPECT_EQ(events->events(1).actor(), "pc-c1");
  EXPECT_EQ(events->events(2).action(), "CreateCell");
  EXPECT_EQ(events->events(2).actor(), "alice");
  for (const auto& e : events->events()) {
    EXPECT_EQ(e.peer().rfind("ipv4:127.0.0.1:", 0), 0u) << e.peer();
  }
}

TEST_F(TokensTest, ServerRefusesATokensFileWithAPlainToken) {
  ServerProcess other(dir_, dir_ + "/var/other.db");
  WriteFile(dir_ + "/bad-tokens", std::string(kAdmin) + " admin\n");
  other.set_extra_args({"--tokens", dir_ + "/bad-tokens"});
  std::string error;
  EXPECT_FALSE(other.Start(&error));
  EXPECT_NE(error.find("status 2"), std::string::npos) << error;
  EXPECT_NE(error.find("never the token itself"), std::string::npos) << error;
  EXPECT_EQ(error.find(kAdmin), std::string::npos) << "the token is echoed: " << error;
}

TEST_F(TokensTest, TlsAndTokensTogether) {
  // A second server with mTLS and the same tokens: both layers apply.
  ServerProcess tls(dir_, dir_ + "/var/tls.db");
  tls.set_extra_args({"--tls-cert", certs_->server_cert, "--tls-key", certs_->server_key,
                      "--tls-client-ca", certs_->ca, "--tokens", tokens_path_});
  tls.set_credentials(MtlsCredentials());
  std::string error;
  ASSERT_TRUE(tls.Start(&error)) << error;
  ASSERT_TRUE(tls.WaitServing()) << tls.stderr_text();
  ConnectionOptions options = Options({certs_->ca, certs_->client_cert, certs_->client_key});
  options.target = tls.target();
  Client anonymous(options);
  EXPECT_EQ(anonymous.ListCells(v1::ListCellsRequest()).status().code(),
            StatusCode::kUnauthenticated);
  options.token = kEngineer;
  Client engineer(options);
  EXPECT_TRUE(engineer.ListCells(v1::ListCellsRequest()).ok());
}

#ifdef HANDCLASP_CLI_PATH
TEST_F(TokensTest, CliTakesTokenFlagOrEnvironmentAndExits6WhenDenied) {
  const std::string cli = std::string(HANDCLASP_CLI_PATH) + " --server " + server_->target();
  int status = 0;
  Capture(cli + " --format json cell get --cell c1 2>/dev/null", &status);
  EXPECT_EQ(status, 6);  // UNAUTHENTICATED
  Capture(cli + " --token " + kCellPc + " --format json cell get --cell c2 2>/dev/null", &status);
  EXPECT_EQ(status, 6);  // PERMISSION_DENIED: a foreign cell
  const std::string out = Capture(
      "HANDCLASP_TOKEN=" + std::string(kCellPc) + " " + cli + " --format json cell get --cell c1",
      &status);
  EXPECT_EQ(status, 0) << out;
  EXPECT_NE(out.find("c1"), std::string::npos) << out;
}

TEST_F(TokensTest, RecalibrateRunsWithAJobToken) {
  // The points come from the cell PC; the nightly job solves, checks the
  // drift against the active version and activates, with its token only.
  const std::string session = NewSession("c1");
  ASSERT_FALSE(session.empty());
  const std::string cli = "HANDCLASP_TOKEN=" + std::string(kJob) + " " +
                          std::string(HANDCLASP_CLI_PATH) + " --server " + server_->target() +
                          " --format json recalibrate --cell c1 --session " +
                          session.substr(session.rfind('/') + 1) + " --activate --max-rms-mm 5";
  for (const char* verdict : {"ACTIVATED", "ACTIVATED"}) {
    int status = -1;
    const std::string out = Capture(cli, &status);
    EXPECT_EQ(status, 0) << out;
    EXPECT_NE(out.find(std::string("\"verdict\": \"") + verdict + "\""), std::string::npos) << out;
  }
  v1::ListAuditEventsRequest request;
  request.set_parent("cells/c1");
  auto events = admin_->ListAuditEvents(request);
  ASSERT_TRUE(events.ok()) << events.status().message();
  ASSERT_GE(events->events_size(), 2);
  EXPECT_EQ(events->events(0).action(), "ActivateCalibration");
  EXPECT_EQ(events->events(0).actor(), "recalibration-job");
  EXPECT_EQ(events->events(1).action(), "CreateCalibration");
  EXPECT_EQ(events->events(1).actor(), "recalibration-job");
}
#endif

// --- authentication before the request is decoded (server/call_gate.h) -----

constexpr size_t kBigBodyBytes = size_t{15} << 20;  // 15 MiB, under --max-message-mib 16

// 15 MiB of AddPointsRequest.points (field 2), each a full point (both
// positions): about 250,000 of them. Valid protobuf; decoded, it is refused
// by the handler (at most 10,000 points per batch).
std::string CostlyToDecodeBody() {
  v1::Point point;
  for (v1::Vector3* p : {point.mutable_b1_p_mm(), point.mutable_b2_p_mm()}) {
    p->set_x(1234.5678);
    p->set_y(-876.54321);
    p->set_z(1500.125);
  }
  const std::string one = point.SerializeAsString();
  std::string field = "\x12";
  field.push_back(static_cast<char>(one.size()));  // < 128: a one-byte length
  field += one;
  std::string body;
  body.reserve(kBigBodyBytes + field.size());
  while (body.size() + field.size() <= kBigBodyBytes) body += field;
  return body;
}

// The same bytes, then one more field that claims 5 bytes that never come:
// not a valid message, which a decoder only finds out at the very end.
std::string UndecodableBody() { return CostlyToDecodeBody() + "\x12\x05"; }

// 15 MiB whose decode costs far more than its receive: 1.5 MiB of empty
// points (about 790,000 sub-messages to allocate) and 13.5 MiB in one unknown
// field (field 99, copied as it is). Valid protobuf; decoded, it is refused
// by the handler (at most 10,000 points per batch).
std::string ManySubMessagesBody() {
  constexpr size_t kPointBytes = size_t{3} << 19;  // 1.5 MiB
  std::string body;
  body.reserve(kBigBodyBytes);
  while (body.size() < kPointBytes) body.append("\x12\x00", 2);
  // Field 99, wire type 2: tag 99 << 3 | 2 = 794 = varint 0x9a 0x06.
  const size_t rest = kBigBodyBytes - body.size() - 2 - 4;
  body.append("\x9a\x06", 2);
  for (size_t v = rest, i = 0; i < 4; ++i, v >>= 7) {  // 4-byte varint length
    body.push_back(static_cast<char>((v & 0x7f) | (i < 3 ? 0x80 : 0)));
  }
  body.append(rest, 'u');
  return body;
}

// `bytes` as the request of /handclasp.v1.HandclaspService/`method`, with
// `authorization` (none when empty); the status as the client library sees it.
handclasp::Status RawCall(const std::string& target, const std::string& method,
                          const grpc::ByteBuffer& bytes, const std::string& authorization,
                          const std::shared_ptr<grpc::ChannelCredentials>& credentials =
                              grpc::InsecureChannelCredentials()) {
  grpc::ChannelArguments args;
  args.SetMaxSendMessageSize(-1);
  auto channel = grpc::CreateCustomChannel(target, credentials, args);
  grpc::GenericStub stub(channel);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
  if (!authorization.empty()) context.AddMetadata("authorization", authorization);
  grpc::ByteBuffer reply;
  std::promise<grpc::Status> done;
  stub.UnaryCall(&context, "/handclasp.v1.HandclaspService/" + method, grpc::StubOptions(), &bytes,
                 &reply, [&done](grpc::Status s) { done.set_value(std::move(s)); });
  return client::FromGrpcStatus(done.get_future().get());
}

grpc::ByteBuffer AsByteBuffer(const std::string& bytes) {
  grpc::Slice slice(bytes);
  return grpc::ByteBuffer(&slice, 1);
}

// The CPU time (user + system) the process `pid` has used, in ms
// (/proc/<pid>/stat fields 14 and 15, in clock ticks).
double CpuMs(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string stat((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  // The fields after the command name, which is in parentheses and may hold spaces.
  std::istringstream fields(stat.substr(stat.rfind(')') + 2));
  std::string field;
  double ticks = 0;
  for (int i = 3; i <= 15 && fields >> field; ++i) {
    if (i >= 14) ticks += std::stod(field);
  }
  return ticks * 1000.0 / static_cast<double>(sysconf(_SC_CLK_TCK));
}

// No token, an unknown one, another scheme: UNAUTHENTICATED with today's
// messages and the reason, for a 15 MiB body that is not even a valid
// message. Had the server decoded it first, it would have answered
// INVALID_ARGUMENT, as it does to the admin sending the same bytes: so the
// metadata was judged before the body was decoded.
TEST_F(TokensTest, A15MiBBodyWithNoOrAWrongTokenIsRefusedBeforeItIsDecoded) {
  const grpc::ByteBuffer body = AsByteBuffer(UndecodableBody());
  struct Refusal {
    std::string authorization;
    std::string message;
  };
  const std::vector<Refusal> refusals = {
      {"", "this server requires a token: 'authorization: Bearer <token>'"},
      {"Bearer not-a-token", "the token is not valid"},
      {std::string("Bearer ") + kAdmin + "x", "the token is not valid"},
      {std::string("Basic ") + kAdmin, "the token is not valid"},
  };
  for (const Refusal& r : refusals) {
    const handclasp::Status status = RawCall(server_->target(), "AddPoints", body, r.authorization);
    EXPECT_EQ(status.code(), StatusCode::kUnauthenticated)
        << "'" << r.authorization << "': " << status.message();
    EXPECT_NE(status.message().find(r.message), std::string::npos) << status.message();
    EXPECT_EQ(status.reason(), "UNAUTHENTICATED") << r.authorization;
  }
  const handclasp::Status admitted =
      RawCall(server_->target(), "AddPoints", body, std::string("Bearer ") + kAdmin);
  EXPECT_EQ(admitted.code(), StatusCode::kInvalidArgument) << admitted.message();
  EXPECT_NE(admitted.message().find("is not a valid message of that method"), std::string::npos)
      << admitted.message();
  // A refused call is still logged, without a cell (nothing was decoded).
  EXPECT_NE(server_->stderr_text().find("AddPoints cell=- code=UNAUTHENTICATED"), std::string::npos)
      << server_->stderr_text().substr(0, 4000);
}

// The server's CPU time per refused 15 MiB call (receiving the bytes) against
// per admitted call that decodes the same bytes (790,000 sub-messages):
// refused calls must cost less than a quarter, which they could not if they
// decoded (see the [gate] line for the measured times).
TEST_F(TokensTest, ARefused15MiBBodyCostsTheServerNoDecode) {
  const grpc::ByteBuffer body = AsByteBuffer(ManySubMessagesBody());
  constexpr int kRefused = 10;
  constexpr int kDecoded = 3;
  const double before_refused = CpuMs(server_->pid());
  for (int i = 0; i < kRefused; ++i) {
    const handclasp::Status s = RawCall(server_->target(), "AddPoints", body, "Bearer wrong");
    ASSERT_EQ(s.code(), StatusCode::kUnauthenticated) << s.message();
  }
  const double refused_ms = (CpuMs(server_->pid()) - before_refused) / kRefused;
  const double before_decoded = CpuMs(server_->pid());
  for (int i = 0; i < kDecoded; ++i) {
    const handclasp::Status s =
        RawCall(server_->target(), "AddPoints", body, std::string("Bearer ") + kAdmin);
    // Decoded, then refused by the handler: far more than 10,000 points.
    ASSERT_EQ(s.code(), StatusCode::kInvalidArgument) << s.message();
  }
  const double decoded_ms = (CpuMs(server_->pid()) - before_decoded) / kDecoded;
  std::cout << "[gate] server CPU per 15 MiB call: refused " << refused_ms << " ms, decoded "
            << decoded_ms << " ms\n";
  EXPECT_LT(refused_ms, decoded_ms / 4)
      << "refused " << refused_ms << " ms, decoded " << decoded_ms << " ms";
}

// The TLS configuration (the production one) gates the same way.
TEST_F(TokensTest, TheTlsServerRefusesBeforeDecodingToo) {
  ServerProcess tls(dir_, dir_ + "/var/tls.db");
  tls.set_extra_args({"--tls-cert", certs_->server_cert, "--tls-key", certs_->server_key,
                      "--tokens", tokens_path_});
  std::string error;
  const auto credentials = client::MakeChannelCredentials({certs_->ca, "", ""}, &error);
  tls.set_credentials(credentials);
  ASSERT_TRUE(tls.Start(&error)) << error;
  ASSERT_TRUE(tls.WaitServing()) << tls.stderr_text();
  const grpc::ByteBuffer body = AsByteBuffer(UndecodableBody());
  const handclasp::Status refused = RawCall(tls.target(), "AddPoints", body, "", credentials);
  EXPECT_EQ(refused.code(), StatusCode::kUnauthenticated) << refused.message();
  EXPECT_EQ(refused.reason(), "UNAUTHENTICATED");
  const handclasp::Status admitted =
      RawCall(tls.target(), "AddPoints", body, std::string("Bearer ") + kAdmin, credentials);
  EXPECT_EQ(admitted.code(), StatusCode::kInvalidArgument) << admitted.message();
}

// --- per-token limits ------------------------------------------------------------

// A WatchCalibrations stream of cells/c1 made with `token`, through the
// generated stub: it holds one of the token's calls (and watches) while open.
struct RawWatch {
  grpc::ClientContext context;
  std::unique_ptr<v1::HandclaspService::Stub> stub;
  std::unique_ptr<grpc::ClientReader<v1::ActivationEvent>> reader;

  RawWatch(const std::string& target, const std::string& token, std::chrono::seconds deadline) {
    stub = v1::HandclaspService::NewStub(
        grpc::CreateChannel(target, grpc::InsecureChannelCredentials()));
    context.set_deadline(std::chrono::system_clock::now() + deadline);
    context.AddMetadata("authorization", "Bearer " + token);
    v1::WatchCalibrationsRequest request;
    request.set_parent("cells/c1");
    reader = stub->WatchCalibrations(&context, request);
    // Returns once the server opened the stream (it sends its initial
    // metadata after every check) or refused it.
    reader->WaitForInitialMetadata();
  }
  // Cancels (when still open) and returns how the stream ended.
  handclasp::Status End(bool cancel) {
    if (cancel) context.TryCancel();
    v1::ActivationEvent event;
    while (reader->Read(&event)) {
    }
    return client::FromGrpcStatus(reader->Finish());
  }
};

// Polls `call` for up to 5 s until it succeeds: the server notices a
// cancelled watch at its next poll (150 ms) and only then frees its slots.
bool SucceedsSoon(const std::function<handclasp::Status()>& call) {
  for (int attempt = 0; attempt < 50; ++attempt) {
    if (call().ok()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  return false;
}

class CallLimitTest : public TokensTest {
 protected:
  std::vector<std::string> ServerArgs() const override {
    return {"--max-calls-per-token", "2", "--max-watches-per-token", "4"};
  }
};

TEST_F(CallLimitTest, OneTokenOverItsCallLimitIsRefusedWhileAnotherTokensCallsSucceed) {
  // The admin holds both of its calls with two open streams.
  RawWatch first(server_->target(), kAdmin, std::chrono::seconds(30));
  RawWatch second(server_->target(), kAdmin, std::chrono::seconds(30));
  // A third call of the same token, on a connection of its own: refused.
  Client admin(Options({}, kAdmin));
  auto refused = admin.GetCell("cells/c1");
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), StatusCode::kResourceExhausted) << refused.status().message();
  EXPECT_EQ(refused.status().reason(), "TOKEN_LIMIT");
  EXPECT_NE(refused.status().message().find("token 'alice' already has 2 calls in progress"),
            std::string::npos)
      << refused.status().message();
  EXPECT_NE(refused.status().message().find("--max-calls-per-token 2"), std::string::npos)
      << refused.status().message();
  // Another token is not affected, for calls or streams.
  Client engineer(Options({}, kEngineer));
  auto got = engineer.GetCell("cells/c1");
  EXPECT_TRUE(got.ok()) << got.status().message();
  RawWatch engineers(server_->target(), kEngineer, std::chrono::seconds(30));
  EXPECT_TRUE(engineer.GetCell("cells/c1").ok());
  // The limit frees when a call ends.
  EXPECT_EQ(first.End(true).code(), StatusCode::kCancelled);
  EXPECT_TRUE(SucceedsSoon([&] { return admin.GetCell("cells/c1").status(); }))
      << "the admin's slot was not freed when its stream ended";
  EXPECT_EQ(second.End(true).code(), StatusCode::kCancelled);
  EXPECT_EQ(engineers.End(true).code(), StatusCode::kCancelled);
  EXPECT_NE(server_->stderr_text().find("each token may have 2 call(s) in progress and 4 watch"),
            std::string::npos);
}

class WatchLimitTest : public TokensTest {
 protected:
  std::vector<std::string> ServerArgs() const override { return {"--max-watches-per-token", "1"}; }
};

TEST_F(WatchLimitTest, OneTokenOverItsWatchLimitIsRefusedWhileAnotherTokensStreamsOpen) {
  RawWatch held(server_->target(), kCellPc, std::chrono::seconds(30));
  RawWatch over(server_->target(), kCellPc, std::chrono::seconds(5));
  const handclasp::Status refused = over.End(false);
  EXPECT_EQ(refused.code(), StatusCode::kResourceExhausted) << refused.message();
  EXPECT_EQ(refused.reason(), "TOKEN_LIMIT");
  EXPECT_NE(refused.message().find("token 'pc-c1' already has 1 watch streams open"),
            std::string::npos)
      << refused.message();
  EXPECT_NE(refused.message().find("--max-watches-per-token 1"), std::string::npos)
      << refused.message();
  // Ordinary calls of the same token still run (the call limit is 64).
  Client pc(Options({}, kCellPc));
  EXPECT_TRUE(pc.GetCell("cells/c1").ok());
  // Another token's stream opens.
  RawWatch other(server_->target(), kJob, std::chrono::seconds(30));
  // When the first stream ends, the token may open one again.
  EXPECT_EQ(held.End(true).code(), StatusCode::kCancelled);
  std::unique_ptr<RawWatch> again;
  EXPECT_TRUE(SucceedsSoon([&] {
    again = std::make_unique<RawWatch>(server_->target(), kCellPc, std::chrono::seconds(1));
    // Open: it runs until its deadline. Refused: RESOURCE_EXHAUSTED at once.
    const handclasp::Status s = again->End(false);
    return s.code() == StatusCode::kDeadlineExceeded ? handclasp::OkStatus() : s;
  })) << "the token's watch slot was not freed when its stream ended";
  EXPECT_EQ(other.End(true).code(), StatusCode::kCancelled);
}

// Without --tokens every caller is the same loopback address: the limits do
// not apply (said at start); --max-threads still bounds the server.
TEST_F(SecurityTest, WithoutTokensThereAreNoPerTokenLimits) {
  Start({"--max-calls-per-token", "1", "--max-watches-per-token", "1"});
  EXPECT_NE(server_->stderr_text().find("have no effect without --tokens"), std::string::npos);
  Client client(Options());
  ASSERT_TRUE(client.CreateCell("c1", TestCell()).ok());
  RawWatch first(server_->target(), "", std::chrono::seconds(30));
  RawWatch second(server_->target(), "", std::chrono::seconds(30));
  EXPECT_TRUE(client.GetCell("cells/c1").ok());
  EXPECT_EQ(first.End(true).code(), StatusCode::kCancelled);
  EXPECT_EQ(second.End(true).code(), StatusCode::kCancelled);
}

TEST_F(SecurityTest, PerTokenLimitsAboveTheServersOwnAreRefusedAtStart) {
  std::string error;
  server_->set_extra_args({"--max-threads", "16", "--max-calls-per-token", "17"});
  EXPECT_FALSE(server_->Start(&error));
  EXPECT_NE(error.find("status 2"), std::string::npos) << error;
  EXPECT_NE(error.find("--max-calls-per-token 17 is more than --max-threads 16"), std::string::npos)
      << error;
  server_->set_extra_args({"--max-threads", "16", "--max-watches-per-token", "5"});
  EXPECT_FALSE(server_->Start(&error));
  EXPECT_NE(error.find("--max-watches-per-token 5 is more than the 4 watch streams"),
            std::string::npos)
      << error;
}

}  // namespace
}  // namespace handclasp
