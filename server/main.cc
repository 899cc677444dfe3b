// handclaspd: the handclasp gRPC service.
//
//   handclaspd --listen 127.0.0.1:50051 --db ./var/handclasp.db [--log-level info]
//              [--db postgresql://USER@HOST:PORT/DB [--db-password-file F] [--db-pool-size 16]]
//              [--shutdown-grace 5] [--max-message-mib 16] [--max-threads 256]
//              [--solve-threads CORES] [--solve-queue 2xTHREADS] [--solve-priority idle]
//              [--tls-cert FILE --tls-key FILE [--tls-client-ca FILE]]
//              [--tokens FILE] [--allow-insecure] [--config FILE]
//              [--max-calls-per-token MAX_THREADS/4] [--max-watches-per-token MAX_THREADS/16]
//              [--metrics-listen HOST:PORT] [--log-format text|json]
//   handclaspd hash-token < token.txt     (prints the SHA-256 for --tokens)
//   handclaspd backup --db FILE --to OUT.db | verify-store --db FILE  (backup.h)
//   handclaspd migrate-store --from FILE.db --to postgresql://...  (migrate_store.h)
//
// Security: --tls-cert/--tls-key serve TLS; --tls-client-ca also requires and
// verifies a client certificate (mutual TLS). --tokens FILE (server/auth.h)
// requires a bearer token on every call, checked from the metadata before the
// request is decoded (server/call_gate.h), and holds each token to its share
// of the server (--max-calls-per-token, --max-watches-per-token). Without TLS
// or without tokens only a loopback address may be bound, unless
// --allow-insecure is given (logged as a warning); the refusal happens before
// anything is bound (exit 2).
//
// Prints "listening on HOST:PORT" on stdout once it serves (with the port the
// OS chose for --listen HOST:0), after "metrics at http://HOST:PORT/metrics"
// with --metrics-listen (metrics.h). Logs go to stderr (log_format.h). SIGTERM / SIGINT: health
// NOT_SERVING, then a graceful Shutdown with a grace period, after which the
// running solves are stopped instead of waited for; exit 0.
// Exit 1 when the database cannot be opened or the address cannot be bound.
//
// --config FILE sets any of the flags from a TOML file, flags win; SIGHUP
// re-reads it and the tokens file (server/config.h). Under systemd
// (Type=notify) it reports READY=1 once it serves, RELOADING=1, STOPPING=1,
// and pings the watchdog (server/systemd.h).
#include <absl/synchronization/mutex.h>
#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <signal.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <mutex>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "db/store.h"
#include "server/auth.h"
#include "server/backup.h"
#include "server/call_gate.h"
#include "server/config.h"
#include "server/failpoints.h"
#include "server/log_format.h"
#include "server/metered_store.h"
#include "server/metrics.h"
#include "server/migrate_command.h"
#include "server/parse_error_interceptor.h"
#include "server/service.h"
#include "server/sha256.h"
#include "server/solve_pool.h"
#include "server/store_health.h"
#include "server/store_open.h"
#include "server/systemd.h"

namespace {

constexpr const char* kServiceName = "handclasp.v1.HandclaspService";

// Between the end of the shutdown grace period, when the running solves are
// told to stop, and gRPC's cancellation of the calls left: time for a
// stopped solve (the core polls its stop check every few ms) to answer.
constexpr std::chrono::milliseconds kSolveCancelMargin{300};

// TEST ONLY failpoints, read once at start from the environment and
// compiled in only with -DHANDCLASP_TEST_FAILPOINTS=ON (the default of the
// test builds): the whole number in 0..max that variable `name` holds (0 when
// unset; `what` names its unit in the messages), nullopt after logging why on
// a bad value.
//   HANDCLASP_FAILPOINT_SOLVE_DELAY_MS=N: every solve first spends N ms
//     polling its stop check (server/solve_pool.h), so that the e2e tests
//     exercise deadlines, cancellation and SIGTERM independently of the
//     core's speed.
//   HANDCLASP_FAILPOINT_EXIT_AFTER_ADD_POINTS=N: the process exits after
//     every Nth committed AddPoints, before the answer (server/failpoints.h).
std::optional<long> Failpoint(const char* name, long max, const char* what) {
  const char* value = std::getenv(name);
  if (value == nullptr || *value == '\0') return 0;
#ifdef HANDCLASP_TEST_FAILPOINTS
  char* end = nullptr;
  const long number = std::strtol(value, &end, 10);
  if (*end != '\0' || number < 0 || number > max) {
    spdlog::critical("{} must be a whole number of {} in 0..{}, not '{:.32}'", name, what, max,
                     value);
    return std::nullopt;
  }
  if (number > 0) spdlog::warn("TEST-ONLY failpoint {}={} ({}) is on", name, number, what);
  return number;
#else
  (void)max;
  (void)what;
  spdlog::warn("{} is set but ignored: this build has no test failpoints", name);
  return 0;
#endif
}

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
  // Debian builds Abseil without NDEBUG, so every absl::Mutex (gRPC's locks)
  // keeps a global lock-order graph for deadlock detection: a global lock
  // and graph updates on every lock and every mutex destroyed. It is a
  // debugging aid for Abseil's own users; here it cost several percent of
  // the CPU of each call (perf, README "Write scaling").
  absl::SetMutexDeadlockDetectionMode(absl::OnDeadlockCycle::kIgnore);
  if (argc >= 2 && std::string(argv[1]) == "hash-token") return HashToken();
  if (argc >= 2 && std::string(argv[1]) == "backup") {
    return handclasp::server::RunBackupCommand(argc, argv);
  }
  if (argc >= 2 && std::string(argv[1]) == "verify-store") {
    return handclasp::server::RunVerifyStoreCommand(argc, argv);
  }
  if (argc >= 2 && std::string(argv[1]) == "migrate-store")
    return handclasp::server::RunMigrateStoreCommand(argc, argv);
  // Block the termination signals and SIGHUP (reload) in every thread; the
  // main thread takes them synchronously with sigwait(). First thing, before
  // any thread exists: threads inherit the mask, and gRPC starts its own as
  // soon as credentials are made; a signal delivered to one that does not
  // block it would end the process at once (SIGHUP's default action).
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGHUP);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  CLI::App app{"handclaspd: the handclasp calibration service"};
  std::string listen = "127.0.0.1:50051";
  std::string db_path = "./var/handclasp.db";
  std::string log_level = "info";
  double grace_s = 5.0;
  app.add_option("--listen", listen, "address to listen on, HOST:PORT (PORT 0 = any free port)")
      ->capture_default_str();
  app.add_option("--db", db_path,
                 "SQLite database file (its folder is created), or a PostgreSQL URI "
                 "postgresql://USER@HOST:PORT/DB (password: --db-password-file or PGPASSFILE)")
      ->capture_default_str();
  std::string db_password_file;
  app.add_option("--db-password-file", db_password_file,
                 "file whose first line is the PostgreSQL password (never on the command line)")
      ->check(CLI::ExistingFile);
  int db_pool_size = 16;
  app.add_option("--db-pool-size", db_pool_size,
                 "PostgreSQL connections this server keeps (calls beyond wait for one)")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000));
  int db_timeout_ms = 30000;
  app.add_option("--db-timeout-ms", db_timeout_ms,
                 "PostgreSQL: longest a statement may take (statement_timeout; a connection "
                 "that stops answering is cut after it), ms")
      ->capture_default_str()
      ->check(CLI::Range(100, 3600000));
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
  // One token's share of those threads and of the watch streams
  // (server/token_limits.h), so that one client cannot take them all; 0
  // derives them from --max-threads. Without --tokens there is no per-token
  // limit (every caller is the same loopback address; see README.md).
  int max_calls_per_token = 0;
  int max_watches_per_token = 0;
  auto* max_calls_per_token_opt =
      app.add_option("--max-calls-per-token", max_calls_per_token,
                     "most calls one token may have in progress, watch streams included; more "
                     "get RESOURCE_EXHAUSTED (0 = a quarter of --max-threads; needs --tokens)")
          ->capture_default_str()
          ->check(CLI::Range(0, 100000));
  auto* max_watches_per_token_opt =
      app.add_option("--max-watches-per-token", max_watches_per_token,
                     "most WatchCalibrations streams one token may have open (0 = a quarter of "
                     "the server's, which is a quarter of --max-threads; needs --tokens)")
          ->capture_default_str()
          ->check(CLI::Range(0, 100000));
  // Group commit: concurrent writes share one transaction and one flush, at
  // most this many; 1 commits each write alone. SQLite: all writes
  // (db/sqlite_store.h); PostgreSQL: AddPoints to one cell
  // (db/postgres_store.h).
  int max_group_writes = 256;
  app.add_option("--max-group-writes", max_group_writes,
                 "most writes one database commit carries (1: a commit per write; PostgreSQL: "
                 "AddPoints to one cell)")
      ->capture_default_str()
      ->check(CLI::Range(1, 4096));
  std::string metrics_listen, log_format = "text";
  app.add_option("--metrics-listen", metrics_listen,
                 "serve Prometheus metrics on HOST:PORT (/metrics); off when not given");
  app.add_option("--log-format", log_format, "text|json (json: one object per line)")
      ->capture_default_str()
      ->check(CLI::IsMember({"text", "json"}));
  // Solves run on a bounded pool (server/solve_pool.h), not on the RPC
  // threads; a solve beyond threads + queue is refused at once with
  // RESOURCE_EXHAUSTED, so solves never hold more than that many threads.
  int solve_threads = 0;
  int solve_queue = -1;
  auto* solve_threads_opt = app.add_option("--solve-threads", solve_threads,
                                           "solves run at once (0 = the number of cores)")
                                ->capture_default_str()
                                ->check(CLI::Range(0, 1024));
  auto* solve_queue_opt =
      app.add_option("--solve-queue", solve_queue,
                     "solves that may wait for a free solver; more get RESOURCE_EXHAUSTED "
                     "(-1 = twice --solve-threads)")
          ->capture_default_str()
          ->check(CLI::Range(-1, 100000));
  std::string solve_priority = "idle";
  app.add_option("--solve-priority", solve_priority,
                 "CPU policy of the solver threads: idle (SCHED_IDLE: the other calls always "
                 "come first) or normal (for a host shared with other CPU-heavy work)")
      ->capture_default_str()
      ->check(CLI::IsMember({"idle", "normal"}));
  app.add_flag("--allow-insecure", allow_insecure,
               "allow a non-loopback address without TLS or without --tokens (warned)");
  handclasp::server::DaemonConfig config;
  if (const auto exit_code = config.Parse(app, argc, argv)) return *exit_code;

  handclasp::server::SetUpLogging(*handclasp::server::ParseLogFormat(log_format),
                                  spdlog::level::from_str(log_level));
  if (!config.path().empty()) spdlog::info("{}", config.Summary());

  // Every RPC thread waiting for a solve is one of --max-threads; the solves
  // may hold at most half of them (the watch streams a quarter), so AddPoints
  // and the reads always find a thread.
  handclasp::server::SolvePoolOptions pool;
  pool.threads = solve_threads;
  pool.max_queued = solve_queue;
  pool = handclasp::server::ResolveSolvePoolOptions(pool);
  const int solve_budget = max_threads / 2;
  if (pool.threads + pool.max_queued > solve_budget) {
    if (solve_threads_opt->count() > 0 || solve_queue_opt->count() > 0) {
      spdlog::critical(
          "--solve-threads {} plus --solve-queue {} is more than half of --max-threads {}: "
          "solves waiting for a solver would take the threads AddPoints and the reads need; "
          "lower them or raise --max-threads",
          pool.threads, pool.max_queued, max_threads);
      return 2;
    }
    pool.threads = std::max(1, std::min(pool.threads, solve_budget / 3));
    pool.max_queued = std::max(0, std::min(2 * pool.threads, solve_budget - pool.threads));
  }
  const std::optional<long> solve_delay_ms =
      Failpoint("HANDCLASP_FAILPOINT_SOLVE_DELAY_MS", 600000, "milliseconds");
  if (!solve_delay_ms) return 2;
  pool.test_solve_delay = std::chrono::milliseconds(*solve_delay_ms);
  const std::optional<long> exit_every =
      Failpoint("HANDCLASP_FAILPOINT_EXIT_AFTER_ADD_POINTS", 1000000, "committed AddPoints calls");
  if (!exit_every) return 2;
  handclasp::server::SetExitAfterAddPointsEvery(*exit_every);
  pool.idle_priority = solve_priority == "idle";
  spdlog::info("solve pool: {} thread(s), at most {} waiting, {} priority", pool.threads,
               pool.max_queued, solve_priority);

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

  // Per-token limits: a quarter of the server's by default, so that at least
  // four tokens are needed to fill it. Asked for beyond the server's own
  // limit, they could never apply: refused rather than silently meaningless.
  const int max_watches = max_threads / 4;
  if (max_calls_per_token == 0) max_calls_per_token = std::max(1, max_threads / 4);
  if (max_watches_per_token == 0) max_watches_per_token = std::max(1, max_watches / 4);
  if (max_calls_per_token > max_threads) {
    spdlog::critical(
        "--max-calls-per-token {} is more than --max-threads {}, the calls the whole server "
        "serves at once; lower it or raise --max-threads",
        max_calls_per_token, max_threads);
    return 2;
  }
  if (max_watches_per_token > max_watches) {
    spdlog::critical(
        "--max-watches-per-token {} is more than the {} watch streams the whole server keeps "
        "open (a quarter of --max-threads {}); lower it or raise --max-threads",
        max_watches_per_token, max_watches, max_threads);
    return 2;
  }

  std::optional<handclasp::server::TokenStore> tokens;
  if (!tokens_path.empty()) {
    std::string error;
    tokens = handclasp::server::TokenStore::Load(tokens_path, &error);
    if (!tokens) {
      spdlog::critical("bad --tokens file: {}", error);
      return 2;
    }
    spdlog::info(
        "authentication: {} token(s) from {}; each token may have {} call(s) in progress and {} "
        "watch stream(s) open (--max-calls-per-token, --max-watches-per-token)",
        tokens->size(), tokens_path, max_calls_per_token, max_watches_per_token);
  } else {
    if (max_calls_per_token_opt->count() > 0 || max_watches_per_token_opt->count() > 0) {
      spdlog::warn(
          "--max-calls-per-token and --max-watches-per-token have no effect without --tokens: "
          "the limits are per token; --max-threads still bounds the server");
    }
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

  handclasp::server::StoreFlags store_flags;
  store_flags.db = db_path;
  store_flags.password_file = db_password_file;
  store_flags.pool_size = db_pool_size;
  store_flags.timeout_ms = db_timeout_ms;
  store_flags.max_group_writes = max_group_writes;
  if (auto s = handclasp::server::CheckStoreFlags(store_flags); !s.ok()) {
    spdlog::critical("{}", s.message());
    return 2;
  }
  const bool postgres = handclasp::db::Store::IsPostgresUri(db_path);
  const std::string db_shown = handclasp::server::DatabaseForLog(db_path);
  spdlog::info("store engine: {}, database {}", postgres ? "PostgreSQL" : "SQLite (embedded)",
               db_shown);
  auto store = handclasp::server::OpenStore(store_flags);
  if (!store.ok()) {
    spdlog::critical("cannot open the database {}: {}", db_shown, store.status().ToString());
    return 1;
  }
  spdlog::info("store: {}", (*store)->Describe());
  // With metrics, the service writes through a store that times its commits.
  handclasp::db::Store* served_store = store->get();
  std::unique_ptr<handclasp::server::MeteredStore> metered_store;
  std::unique_ptr<handclasp::server::Metrics> metrics;
  if (!metrics_listen.empty()) {
    metered_store = std::make_unique<handclasp::server::MeteredStore>(store->get());
    served_store = metered_store.get();
    // The file-size gauges are the SQLite file's; PostgreSQL reports its own.
    auto started = handclasp::server::Metrics::Start(metrics_listen, store->get(),
                                                     postgres ? std::string() : db_path);
    if (!started.ok()) {
      spdlog::critical("{}", started.status().message());
      return 1;
    }
    metrics = std::move(*started);
    handclasp::server::InstallMetrics(metrics.get());
    const std::string metrics_at = HostOf(metrics_listen) + ":" + std::to_string(metrics->port());
    spdlog::info("metrics at http://{}/metrics", metrics_at);
    std::printf("metrics at http://%s/metrics\n", metrics_at.c_str());
  }

  handclasp::server::ServiceOptions service_options;
  service_options.tokens = tokens ? &*tokens : nullptr;
  service_options.max_watches = max_watches;
  service_options.solve_pool = pool;
  handclasp::server::HandclaspServiceImpl service(served_store, service_options);
  // Watches wake on every activation the store hears of, also those made
  // through another server on the same database (PostgreSQL LISTEN/NOTIFY);
  // "" (the feed reconnected and may have missed some) wakes them as well.
  const bool activation_feed =
      (*store)->SubscribeActivations([&service](const std::string&) { service.NotifyWatchers(); });
  if (postgres) {
    spdlog::info("watches: {}", activation_feed
                                    ? "woken by the database's notifications (every instance)"
                                    : "polled");
  }
  // Registered instead of `service`: the same methods, each call
  // authenticated from its metadata and held to its token's share before its
  // request is decoded (server/call_gate.h).
  handclasp::server::TokenLimits token_limits(max_calls_per_token, max_watches_per_token);
  handclasp::server::GatedHandclaspService gated_service(&service, tokens ? &*tokens : nullptr,
                                                         tokens ? &token_limits : nullptr);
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
  // The synchronous server keeps at most MAX_POLLERS threads waiting for the
  // next call (gRPC's default: 2) and ends any thread beyond that when its
  // call returns. Calls that wait (a write waits for its group's fsync)
  // return together, so under concurrent writes nearly every call created
  // and ended a thread (clone, stack mmap/munmap, TLB shootdowns: a third
  // of the server's CPU at 32 writers). Threads stay instead, up to
  // --max-threads, which bounds them anyway.
  builder.SetSyncServerOption(grpc::ServerBuilder::SyncServerOption::MAX_POLLERS, max_threads);
  builder.AddListeningPort(listen, credentials, &selected_port);
  builder.RegisterService(&gated_service);
  std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>> interceptors;
  interceptors.push_back(std::make_unique<handclasp::server::ParseErrorInterceptorFactory>());
  if (metrics != nullptr) {
    interceptors.push_back(std::make_unique<handclasp::server::MetricsInterceptorFactory>());
  }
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
  // NOT_SERVING while the database cannot be reached, SERVING again after.
  std::optional<handclasp::server::StoreHealthMonitor> store_health;
  if (health != nullptr) {
    store_health.emplace(
        store->get(),
        [health](bool serving) {
          health->SetServingStatus(serving);
          health->SetServingStatus(kServiceName, serving);
        },
        std::chrono::seconds(1));
  }
  const std::string bound = HostOf(listen) + ":" + std::to_string(selected_port);
  spdlog::info("listening on {} (db {})", bound, db_shown);
  std::printf("listening on %s\n", bound.c_str());
  std::fflush(stdout);
  handclasp::server::NotifyReady("serving on " + bound);
  handclasp::server::Watchdog watchdog;

  handclasp::server::ReloadableSettings settings{log_level, tokens_path};
  int sig = 0;
  for (;;) {
    if (sigwait(&signals, &sig) != 0) continue;
    if (sig != SIGHUP) break;
    handclasp::server::NotifyReloading();
    handclasp::server::ApplyReload(config, &settings, tokens ? &*tokens : nullptr);
    handclasp::server::NotifyReady("serving on " + bound);
  }
  handclasp::server::NotifyStopping("shutting down");
  spdlog::info("received {}; shutting down (grace {} s)", sig == SIGTERM ? "SIGTERM" : "SIGINT",
               grace_s);
  store_health.reset();
  if (health != nullptr) health->SetServingStatus(false);
  service.BeginShutdown();
  // In-flight calls get the grace period. Then the running solves are
  // stopped through their stop checks (they answer CANCELLED, saying why,
  // and store nothing) and the queued ones withdrawn, instead of being
  // waited for; gRPC cancels what is left a moment later, so that those
  // answers still reach their callers.
  const auto grace = std::chrono::milliseconds(static_cast<int64_t>(grace_s * 1000.0));
  const auto grace_end = std::chrono::steady_clock::now() + grace;
  std::mutex stopped_mutex;
  std::condition_variable stopped_cv;
  bool stopped = false;
  std::thread solve_canceller([&] {
    std::unique_lock<std::mutex> lock(stopped_mutex);
    if (!stopped_cv.wait_until(lock, grace_end, [&] { return stopped; })) {
      spdlog::info("shutdown grace period over: stopping the running solves");
      service.CancelSolves();
    }
  });
  server->Shutdown(std::chrono::system_clock::now() + grace + kSolveCancelMargin);
  server->Wait();
  {
    std::lock_guard<std::mutex> lock(stopped_mutex);
    stopped = true;
  }
  stopped_cv.notify_all();
  solve_canceller.join();
  server.reset();
  handclasp::server::InstallMetrics(nullptr);
  spdlog::info("stopped");
  return 0;
} catch (const std::exception& e) {
  std::fprintf(stderr, "handclaspd: fatal: %s\n", e.what());
  return 1;
}
