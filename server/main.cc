// handclaspd: the handclasp gRPC service.
//
//   handclaspd --listen 127.0.0.1:50051 --db ./var/handclasp.db [--log-level info]
//              [--tls-cert FILE --tls-key FILE [--tls-client-ca FILE]]
//              [--tokens FILE] [--allow-insecure]
//   handclaspd hash-token < token.txt     (prints the SHA-256 for --tokens)
//
// Security: --tls-cert/--tls-key serve TLS; --tls-client-ca also requires and
// verifies a client certificate (mutual TLS). --tokens FILE (server/auth.h)
// requires a bearer token on every call. Without TLS or without tokens only a
// loopback address may be bound, unless --allow-insecure is given (logged as
// a warning); the refusal happens before anything is bound (exit 2).
//
// Prints "listening on HOST:PORT" on stdout once it serves (with the port the
// OS chose for --listen HOST:0). Logs go to stderr. SIGTERM / SIGINT: health
// NOT_SERVING, then a graceful Shutdown with a grace period; exit 0.
// Exit 1 when the database cannot be opened or the address cannot be bound.
#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <signal.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "db/store.h"
#include "server/auth.h"
#include "server/parse_error_interceptor.h"
#include "server/service.h"
#include "server/sha256.h"

namespace {

constexpr const char* kServiceName = "handclasp.v1.HandclaspService";

std::string HostOf(const std::string& address) {
  const size_t colon = address.rfind(':');
  return colon == std::string::npos ? address : address.substr(0, colon);
}

bool ReadWholeFile(const std::string& path, std::string* out) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return false;
  std::stringstream ss;
  ss << in.rdbuf();
  *out = ss.str();
  return true;
}

// `handclaspd hash-token`: the token is the first line of stdin (so that it
// stays out of the shell history and of `ps`).
int HashToken() {
  std::string token;
  std::getline(std::cin, token);
  if (!token.empty() && token.back() == '\r') token.pop_back();
  if (token.empty()) {
    std::cerr << "handclaspd hash-token: give the token on stdin, e.g.\n"
                 "  openssl rand -hex 32 > token.txt; handclaspd hash-token < token.txt\n";
    return 2;
  }
  std::cout << handclasp::server::Sha256Hex(token) << "\n";
  return 0;
}

}  // namespace

// The function-try-block: an exception that escapes start-up or shutdown
// (std::bad_alloc, std::system_error from a thread, spdlog) is logged and is
// exit status 1, not std::terminate.
int main(int argc, char** argv) try {
  if (argc >= 2 && std::string(argv[1]) == "hash-token") return HashToken();
  CLI::App app{"handclaspd: the handclasp calibration service"};
  std::string listen = "127.0.0.1:50051";
  std::string db_path = "./var/handclasp.db";
  std::string log_level = "info";
  double grace_s = 5.0;
  app.add_option("--listen", listen, "address to listen on, HOST:PORT (PORT 0 = any free port)")
      ->capture_default_str();
  app.add_option("--db", db_path, "SQLite database file (its folder is created)")
      ->capture_default_str();
  app.add_option("--log-level", log_level, "trace|debug|info|warn|error|critical|off")
      ->capture_default_str()
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "critical", "off"}));
  app.add_option("--shutdown-grace", grace_s, "seconds in-flight calls get on SIGTERM")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 600.0));
  std::string tls_cert, tls_key, tls_client_ca, tokens_path;
  bool allow_insecure = false;
  auto* cert_opt =
      app.add_option("--tls-cert", tls_cert, "PEM server certificate (chain): serve TLS")
          ->check(CLI::ExistingFile);
  auto* key_opt = app.add_option("--tls-key", tls_key, "PEM private key of --tls-cert")
                      ->check(CLI::ExistingFile);
  cert_opt->needs(key_opt);
  key_opt->needs(cert_opt);
  app.add_option("--tls-client-ca", tls_client_ca,
                 "PEM CA bundle: require and verify client certificates (mutual TLS)")
      ->check(CLI::ExistingFile)
      ->needs(cert_opt);
  app.add_option("--tokens", tokens_path,
                 "tokens file (hashes, roles, cells): every call needs a bearer token")
      ->check(CLI::ExistingFile);
  // Limits that bound what one client can make the server allocate: a request
  // larger than this is refused by gRPC with RESOURCE_EXHAUSTED before any
  // handler runs (10,000 points with poses take about 2 MiB).
  int max_message_mib = 16;
  app.add_option("--max-message-mib", max_message_mib, "largest request accepted, MiB")
      ->capture_default_str()
      ->check(CLI::Range(1, 1024));
  // Each call in flight holds a thread (a watch stream for its whole life);
  // beyond this, new calls get RESOURCE_EXHAUSTED instead of new threads.
  int max_threads = 256;
  app.add_option("--max-threads", max_threads, "most calls served at once (watch streams count)")
      ->capture_default_str()
      ->check(CLI::Range(4, 100000));
  app.add_flag("--allow-insecure", allow_insecure,
               "allow a non-loopback address without TLS or without --tokens (warned)");
  CLI11_PARSE(app, argc, argv);

  auto logger = spdlog::stderr_color_mt("handclaspd");
  spdlog::set_default_logger(logger);
  spdlog::set_level(spdlog::level::from_str(log_level));
  spdlog::flush_on(spdlog::level::info);

  // Refuse an insecure non-loopback address before opening or binding anything.
  const bool tls = !tls_cert.empty();
  const bool loopback = handclasp::server::IsLoopbackAddress(listen);
  if (!loopback && (!tls || tokens_path.empty())) {
    const std::string missing = !tls && tokens_path.empty() ? "TLS (--tls-cert/--tls-key) and "
                                                              "tokens (--tokens)"
                                : !tls                      ? "TLS (--tls-cert/--tls-key)"
                                                            : "tokens (--tokens)";
    if (!allow_insecure) {
      spdlog::critical(
          "refusing to listen on {}: it is not a loopback address and {} {} not configured; "
          "configure {}, listen on 127.0.0.1, or pass --allow-insecure",
          listen, missing, missing.find(" and ") != std::string::npos ? "are" : "is", missing);
      return 2;
    }
    spdlog::warn(
        "--allow-insecure: listening on the non-loopback address {} without {}; anyone on the "
        "network can {} calibrations",
        listen, missing, tokens_path.empty() ? "change" : "read the traffic and tokens of");
  }

  std::optional<handclasp::server::TokenStore> tokens;
  if (!tokens_path.empty()) {
    std::string error;
    tokens = handclasp::server::TokenStore::Load(tokens_path, &error);
    if (!tokens) {
      spdlog::critical("bad --tokens file: {}", error);
      return 2;
    }
    spdlog::info("authentication: {} token(s) from {}", tokens->size(), tokens_path);
  } else {
    spdlog::warn(
        "authentication is OFF (no --tokens): any local process can read and change "
        "calibrations; run with --tokens FILE outside of development");
  }

  std::shared_ptr<grpc::ServerCredentials> credentials = grpc::InsecureServerCredentials();
  if (tls) {
    grpc::SslServerCredentialsOptions ssl(
        tls_client_ca.empty() ? GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE
                              : GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY);
    grpc::SslServerCredentialsOptions::PemKeyCertPair pair;
    if (!ReadWholeFile(tls_key, &pair.private_key) || !ReadWholeFile(tls_cert, &pair.cert_chain) ||
        (!tls_client_ca.empty() && !ReadWholeFile(tls_client_ca, &ssl.pem_root_certs))) {
      spdlog::critical("cannot read the TLS files (--tls-cert, --tls-key, --tls-client-ca)");
      return 2;
    }
    ssl.pem_key_cert_pairs.push_back(std::move(pair));
    credentials = grpc::SslServerCredentials(ssl);
    spdlog::info("TLS on{}", tls_client_ca.empty() ? "" : ", client certificates required (mTLS)");
  } else {
    spdlog::info("TLS off: plaintext{}", loopback ? " on loopback" : "");
  }

  // Block the termination signals in every thread (gRPC's threads inherit
  // this mask); the main thread takes them synchronously with sigwait().
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  std::error_code ec;
  const auto db_dir = std::filesystem::path(db_path).parent_path();
  if (!db_dir.empty()) {
    std::filesystem::create_directories(db_dir, ec);
    if (ec) {
      spdlog::critical("cannot create the database folder {}: {}", db_dir.string(), ec.message());
      return 1;
    }
  }
  auto store = handclasp::db::Store::OpenSqlite(db_path);
  if (!store.ok()) {
    spdlog::critical("cannot open the database {}: {}", db_path, store.status().ToString());
    return 1;
  }
  spdlog::info("store: {}", (*store)->Describe());

  handclasp::server::ServiceOptions service_options;
  service_options.tokens = tokens ? &*tokens : nullptr;
  service_options.max_watches = max_threads / 4;
  handclasp::server::HandclaspServiceImpl service(store->get(), service_options);
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  int selected_port = 0;
  // gRPC enables SO_REUSEPORT by default, which would let a second daemon
  // bind the same port silently; a busy port must be an error instead.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  builder.SetMaxReceiveMessageSize(max_message_mib * 1024 * 1024);
  grpc::ResourceQuota quota("handclaspd");
  quota.SetMaxThreads(max_threads);
  builder.SetResourceQuota(quota);
  builder.AddListeningPort(listen, credentials, &selected_port);
  builder.RegisterService(&service);
  std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>> interceptors;
  interceptors.push_back(std::make_unique<handclasp::server::ParseErrorInterceptorFactory>());
  builder.experimental().SetInterceptorCreators(std::move(interceptors));
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (server == nullptr || selected_port == 0) {
    spdlog::critical(
        "cannot listen on {}: the address is invalid or the port is already in use "
        "(pick another with --listen HOST:PORT)",
        listen);
    return 1;
  }
  grpc::HealthCheckServiceInterface* health = server->GetHealthCheckService();
  if (health != nullptr) {
    health->SetServingStatus(true);
    health->SetServingStatus(kServiceName, true);
  }
  const std::string bound = HostOf(listen) + ":" + std::to_string(selected_port);
  spdlog::info("listening on {} (db {})", bound, db_path);
  std::printf("listening on %s\n", bound.c_str());
  std::fflush(stdout);

  int sig = 0;
  while (sigwait(&signals, &sig) != 0) {
  }
  spdlog::info("received {}; shutting down (grace {} s)", sig == SIGTERM ? "SIGTERM" : "SIGINT",
               grace_s);
  if (health != nullptr) health->SetServingStatus(false);
  service.BeginShutdown();
  const auto deadline = std::chrono::system_clock::now() +
                        std::chrono::milliseconds(static_cast<int64_t>(grace_s * 1000.0));
  server->Shutdown(deadline);
  server->Wait();
  spdlog::info("stopped");
  return 0;
} catch (const std::exception& e) {
  std::fprintf(stderr, "handclaspd: fatal: %s\n", e.what());
  return 1;
}
