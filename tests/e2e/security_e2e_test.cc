// End-to-end tests of handclaspd's transport security: the real server on
// loopback, driven by the client library. TLS certificates are made
// with the openssl CLI at test time in a temp folder (never committed).
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "client/lib/client.h"
#include "tests/e2e/server_process.h"

namespace handclasp {
namespace {

using client::Client;
using client::ConnectionOptions;
using grpc::StatusCode;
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

  ConnectionOptions Options(client::TlsOptions tls = {}) const {
    ConnectionOptions options;
    options.target = server_->target();
    options.timeout = std::chrono::seconds(5);
    options.retry.max_attempts = 1;
    options.tls = std::move(tls);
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
  ASSERT_TRUE(created.ok()) << created.status().error_message();
  auto got = client.GetCell("cells/c1");
  ASSERT_TRUE(got.ok()) << got.status().error_message();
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
  EXPECT_EQ(got.code(), StatusCode::UNAVAILABLE) << got.status().error_message();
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
  EXPECT_EQ(got.code(), StatusCode::UNAVAILABLE) << got.status().error_message();
}

TEST_F(SecurityTest, MutualTlsAcceptsOnlyClientsWithATrustedCertificate) {
  Start({"--tls-cert", certs_->server_cert, "--tls-key", certs_->server_key, "--tls-client-ca",
         certs_->ca},
        MtlsCredentials());
  Client good(Options({certs_->ca, certs_->client_cert, certs_->client_key}));
  auto created = good.CreateCell("c1", TestCell());
  ASSERT_TRUE(created.ok()) << created.status().error_message();

  Client no_cert(Options({certs_->ca, "", ""}));
  auto denied = no_cert.GetCell("cells/c1");
  ASSERT_FALSE(denied.ok());
  EXPECT_EQ(denied.code(), StatusCode::UNAVAILABLE) << denied.status().error_message();

  Client rogue(Options({certs_->ca, certs_->rogue_cert, certs_->rogue_key}));
  auto rogue_got = rogue.GetCell("cells/c1");
  ASSERT_FALSE(rogue_got.ok());
  EXPECT_EQ(rogue_got.code(), StatusCode::UNAVAILABLE) << rogue_got.status().error_message();

  // No crash: the server still serves the good client.
  EXPECT_TRUE(good.GetCell("cells/c1").ok());
  EXPECT_TRUE(server_->running());
}

TEST_F(SecurityTest, ClientWithUnreadableTlsFilesFailsWithInvalidArgument) {
  Start({});
  Client client(Options({dir_ + "/no-such-ca.pem", "", ""}));
  auto got = client.ListCells(v1::ListCellsRequest());
  ASSERT_FALSE(got.ok());
  EXPECT_EQ(got.code(), StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(got.status().error_message().find("--ca"), std::string::npos);
}

TEST_F(SecurityTest, NonLoopbackAddressWithoutTlsIsRefusedBeforeBinding) {
  std::string error;
  // Refused at start-up, before the database is opened or anything bound.
  EXPECT_FALSE(server_->Start(&error, "0.0.0.0:0", std::chrono::seconds(10)));
  EXPECT_NE(error.find("status 2"), std::string::npos) << error;
  EXPECT_NE(error.find("refusing to listen on 0.0.0.0:0"), std::string::npos) << error;
  EXPECT_NE(error.find("--allow-insecure"), std::string::npos) << error;
}

TEST_F(SecurityTest, LoopbackPlaintextIsAllowed) {
  Start({});
  Client client(Options());
  EXPECT_TRUE(client.ListCells(v1::ListCellsRequest()).ok());
  EXPECT_NE(server_->stderr_text().find("TLS off: plaintext on loopback"), std::string::npos);
}

}  // namespace
}  // namespace handclasp
