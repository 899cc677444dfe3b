#include "server/metrics.h"

#include <prometheus/client_metric.h>
#include <prometheus/collectable.h>
#include <prometheus/counter.h>
#include <prometheus/exposer.h>
#include <prometheus/gauge.h>
#include <prometheus/histogram.h>
#include <prometheus/metric_family.h>
#include <prometheus/registry.h>
#include <sys/stat.h>

#include <atomic>
#include <chrono>
#include <exception>
#include <string>
#include <utility>
#include <vector>

namespace handclasp::server {
namespace {

// go-grpc-prometheus' (and Prometheus' client_golang) default buckets, s.
const prometheus::Histogram::BucketBoundaries kCallBuckets_s = {0.005, 0.01, 0.025, 0.05, 0.1, 0.25,
                                                                0.5,   1,    2.5,   5,    10};
// A durable SQLite commit is one or two fsyncs: 0.5 ms on fast disks, up to
// seconds when another writer holds the lock.
const prometheus::Histogram::BucketBoundaries kCommitBuckets_s = {
    0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5};
// AddPoints batches hold 1 to 10,000 points.
const prometheus::Histogram::BucketBoundaries kBatchBuckets_points = {1,   2,   5,    10,   50,
                                                                      100, 500, 1000, 5000, 10000};
// Closed forms take microseconds, robust solves of large sessions seconds.
const prometheus::Histogram::BucketBoundaries kSolveBuckets_s = {
    0.0005, 0.001, 0.005, 0.01, 0.05, 0.1, 0.5, 1, 5, 10, 30};

int64_t NowUs() {
  return std::chrono::duration_cast<std::chrono::microseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

double FileBytes(const std::string& path) {
  struct stat st {};
  return stat(path.c_str(), &st) == 0 ? static_cast<double>(st.st_size) : 0.0;
}

prometheus::ClientMetric GaugeSample(double value, std::vector<prometheus::ClientMetric::Label> l) {
  prometheus::ClientMetric m;
  m.label = std::move(l);
  m.gauge.value = value;
  return m;
}

// The gauges read from the store at scrape time: nothing to keep up to date
// on every write, and never stale.
class StoreGauges final : public prometheus::Collectable {
 public:
  StoreGauges(db::Store* store, std::string db_path)
      : store_(store), db_path_(std::move(db_path)) {}

  std::vector<prometheus::MetricFamily> Collect() const override {
    std::vector<prometheus::MetricFamily> out;
    prometheus::MetricFamily size{"handclasp_database_bytes",
                                  "Size of the SQLite database file and of its write-ahead log.",
                                  prometheus::MetricType::Gauge,
                                  {}};
    if (!db_path_.empty()) {  // a SQLite store
      size.metric.push_back(GaugeSample(FileBytes(db_path_), {{"file", "db"}}));
      size.metric.push_back(GaugeSample(FileBytes(db_path_ + "-wal"), {{"file", "wal"}}));
      out.push_back(std::move(size));
    }

    // Group commit: writes per transaction is the ratio of the two counters.
    const db::WriteStats writes = store_->GetWriteStats();
    auto counter = [](const char* name, const char* help, int64_t value) {
      prometheus::MetricFamily family{name, help, prometheus::MetricType::Counter, {}};
      prometheus::ClientMetric m;
      m.counter.value = static_cast<double>(value);
      family.metric.push_back(std::move(m));
      return family;
    };
    out.push_back(counter("handclasp_store_write_transactions_total",
                          "Write transactions the store committed or rolled back (group commit: "
                          "one carries one or more writes).",
                          writes.transactions));
    out.push_back(counter("handclasp_store_writes_total",
                          "Write calls the store ran inside those transactions.", writes.writes));
    out.push_back(counter("handclasp_store_wal_checkpoints_total",
                          "WAL checkpoints run by the store's background thread (never inside a "
                          "write's COMMIT).",
                          writes.checkpoints));
    out.push_back(counter("handclasp_store_wal_checkpoint_failures_total",
                          "Background WAL checkpoints that could not run (busy or I/O error); "
                          "the next one tries again.",
                          writes.checkpoint_failures));
    prometheus::MetricFamily largest{"handclasp_store_largest_write_group",
                                     "The most writes one transaction carried since the start.",
                                     prometheus::MetricType::Gauge,
                                     {}};
    largest.metric.push_back(GaugeSample(static_cast<double>(writes.largest_group), {}));
    out.push_back(std::move(largest));

    prometheus::MetricFamily version{
        "handclasp_active_calibration_version",
        "Version of the cell's active calibration; 0 when none was ever activated.",
        prometheus::MetricType::Gauge,
        {}};
    prometheus::MetricFamily age{
        "handclasp_active_calibration_age_seconds",
        "Seconds since the cell's active calibration was computed (absent when none is active).",
        prometheus::MetricType::Gauge,
        {}};
    int64_t cells = 0;
    std::string token;
    const int64_t now_us = NowUs();
    do {
      auto page = store_->ListCells(db::kMaxPageSize, token);
      if (!page.ok()) break;  // a scrape never fails on a busy store: fewer series
      for (const db::Cell& cell : page->items) {
        if (++cells > kMaxCellsScraped) continue;  // counted, not exported
        auto active = store_->GetActiveCalibration(cell.id, std::nullopt);
        const std::vector<prometheus::ClientMetric::Label> labels = {{"cell", cell.id}};
        if (!active.ok()) {
          if (active.status().code() == StatusCode::kNotFound) {
            version.metric.push_back(GaugeSample(0, labels));
          }
          continue;
        }
        version.metric.push_back(
            GaugeSample(static_cast<double>(active->calibration.version), labels));
        age.metric.push_back(GaugeSample(
            static_cast<double>(now_us - active->calibration.create_time_us) * 1e-6, labels));
      }
      token = page->next_page_token;
    } while (!token.empty());
    prometheus::MetricFamily count{
        "handclasp_cells", "Number of cells in the store.", prometheus::MetricType::Gauge, {}};
    count.metric.push_back(GaugeSample(static_cast<double>(cells), {}));
    out.push_back(std::move(count));
    out.push_back(std::move(version));
    out.push_back(std::move(age));
    return out;
  }

 private:
  db::Store* store_;
  std::string db_path_;
};

}  // namespace

struct Metrics::Impl {
  std::shared_ptr<prometheus::Registry> registry = std::make_shared<prometheus::Registry>();
  prometheus::Family<prometheus::Counter>& started =
      prometheus::BuildCounter()
          .Name("grpc_server_started_total")
          .Help("Total number of RPCs started on the server.")
          .Register(*registry);
  prometheus::Family<prometheus::Counter>& handled =
      prometheus::BuildCounter()
          .Name("grpc_server_handled_total")
          .Help("Total number of RPCs completed on the server, regardless of success or failure.")
          .Register(*registry);
  prometheus::Family<prometheus::Histogram>& handling =
      prometheus::BuildHistogram()
          .Name("grpc_server_handling_seconds")
          .Help(
              "Histogram of response latency (seconds) of gRPC that had been application-level "
              "handled by the server.")
          .Register(*registry);
  prometheus::Family<prometheus::Histogram>& commit_seconds =
      prometheus::BuildHistogram()
          .Name("handclasp_store_commit_seconds")
          .Help("One write transaction of the store, BEGIN IMMEDIATE to durable COMMIT, seconds.")
          .Register(*registry);
  prometheus::Histogram& commit_points = prometheus::BuildHistogram()
                                             .Name("handclasp_store_commit_points")
                                             .Help("Points per stored AddPoints batch.")
                                             .Register(*registry)
                                             .Add({}, kBatchBuckets_points);
  prometheus::Family<prometheus::Histogram>& solve_seconds =
      prometheus::BuildHistogram()
          .Name("handclasp_solve_seconds")
          .Help("Time of one solve by the calibration core, by estimator and rotation family.")
          .Register(*registry);
  prometheus::Gauge& solve_queue_depth =
      prometheus::BuildGauge()
          .Name("handclasp_solve_queue_depth")
          .Help("Solves waiting for a solver thread (0 while solves run on the call's thread).")
          .Register(*registry)
          .Add({});
  prometheus::Gauge& watch_streams = prometheus::BuildGauge()
                                         .Name("handclasp_watch_streams")
                                         .Help("Open WatchCalibrations streams.")
                                         .Register(*registry)
                                         .Add({});
  std::shared_ptr<StoreGauges> store_gauges;
  std::unique_ptr<prometheus::Exposer> exposer;
};

namespace {

std::atomic<Metrics::Impl*> g_metrics{nullptr};

const char* TypeLabel(grpc::experimental::ServerRpcInfo::Type type) {
  switch (type) {
    case grpc::experimental::ServerRpcInfo::Type::UNARY:
      return "unary";
    case grpc::experimental::ServerRpcInfo::Type::CLIENT_STREAMING:
      return "client_stream";
    case grpc::experimental::ServerRpcInfo::Type::SERVER_STREAMING:
      return "server_stream";
    case grpc::experimental::ServerRpcInfo::Type::BIDI_STREAMING:
      return "bidi_stream";
  }
  return "unknown";
}

// Counts one call: started when its initial metadata arrived, handled with
// the status it sends (after the parse-error interceptor replaced it).
class MetricsInterceptor final : public grpc::experimental::Interceptor {
 public:
  MetricsInterceptor(Metrics::Impl* m, grpc::experimental::ServerRpcInfo* info)
      : m_(m), start_(std::chrono::steady_clock::now()) {
    // "/handclasp.v1.HandclaspService/GetCell" -> service and method.
    const std::string full = info->method() != nullptr ? info->method() : "";
    const size_t slash = full.rfind('/');
    const std::string service = slash == std::string::npos ? "" : full.substr(1, slash - 1);
    const std::string method = slash == std::string::npos ? full : full.substr(slash + 1);
    labels_ = {
        {"grpc_service", service}, {"grpc_method", method}, {"grpc_type", TypeLabel(info->type())}};
    watch_ = service == "handclasp.v1.HandclaspService" && method == "WatchCalibrations";
  }

  ~MetricsInterceptor() override {
    // A call torn down without sending a status (the client went away).
    if (started_ && !handled_) Handled(grpc::StatusCode::CANCELLED);
  }

  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    using grpc::experimental::InterceptionHookPoints;
    if (!started_ &&
        methods->QueryInterceptionHookPoint(InterceptionHookPoints::POST_RECV_INITIAL_METADATA)) {
      started_ = true;
      m_->started.Add(labels_).Increment();
      if (watch_) m_->watch_streams.Increment();
    }
    if (started_ && !handled_ &&
        methods->QueryInterceptionHookPoint(InterceptionHookPoints::PRE_SEND_STATUS)) {
      Handled(methods->GetSendStatus().error_code());
    }
    methods->Proceed();
  }

 private:
  void Handled(grpc::StatusCode code) {
    handled_ = true;
    if (watch_) m_->watch_streams.Decrement();
    prometheus::Labels with_code = labels_;
    with_code["grpc_code"] = StatusCodeName(static_cast<StatusCode>(code));
    m_->handled.Add(with_code).Increment();
    m_->handling.Add(labels_, kCallBuckets_s)
        .Observe(std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count());
  }

  Metrics::Impl* m_;
  const std::chrono::steady_clock::time_point start_;
  prometheus::Labels labels_;
  bool watch_ = false;
  bool started_ = false;
  bool handled_ = false;
};

}  // namespace

Metrics::Metrics(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

Metrics::~Metrics() {
  Impl* expected = impl_.get();
  g_metrics.compare_exchange_strong(expected, nullptr);
}

StatusOr<std::unique_ptr<Metrics>> Metrics::Start(const std::string& listen, db::Store* store,
                                                  const std::string& db_path) {
  auto impl = std::make_unique<Impl>();
  impl->store_gauges = std::make_shared<StoreGauges>(store, db_path);
  try {
    impl->exposer = std::make_unique<prometheus::Exposer>(listen, 2);
  } catch (const std::exception& e) {
    return Status(StatusCode::kUnavailable,
                  "--metrics-listen " + listen +
                      ": cannot serve metrics there (the address is invalid or the port is in "
                      "use): " +
                      e.what());
  }
  impl->exposer->RegisterCollectable(impl->registry);
  impl->exposer->RegisterCollectable(impl->store_gauges);
  return std::unique_ptr<Metrics>(new Metrics(std::move(impl)));
}

int Metrics::port() const {
  const std::vector<int> ports = impl_->exposer->GetListeningPorts();
  return ports.empty() ? 0 : ports.front();
}

void InstallMetrics(Metrics* metrics) {
  g_metrics.store(metrics != nullptr ? metrics->impl_.get() : nullptr);
}

grpc::experimental::Interceptor* MetricsInterceptorFactory::CreateServerInterceptor(
    grpc::experimental::ServerRpcInfo* info) {
  Metrics::Impl* m = g_metrics.load();
  return m == nullptr ? nullptr : new MetricsInterceptor(m, info);
}

void ObserveStoreCommit(std::string_view operation, double seconds) {
  if (Metrics::Impl* m = g_metrics.load()) {
    m->commit_seconds.Add({{"operation", std::string(operation)}}, kCommitBuckets_s)
        .Observe(seconds);
  }
}

void ObserveStoredBatch(size_t points) {
  if (Metrics::Impl* m = g_metrics.load()) m->commit_points.Observe(static_cast<double>(points));
}

namespace {

template <typename SolveFn>
StatusOr<Solution> TimedSolve(const RotationFamily& family, EstimatorKind kind,
                              const SolveFn& solve) {
  const auto start = std::chrono::steady_clock::now();
  StatusOr<Solution> solution = solve();
  if (Metrics::Impl* m = g_metrics.load()) {
    const EstimatorKind ran = solution.ok() ? solution->estimator : kind;
    m->solve_seconds
        .Add({{"estimator", std::string(EstimatorName(ran))},
              {"family", std::string(FamilyLabel(family.kind))}},
             kSolveBuckets_s)
        .Observe(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  }
  return solution;
}

}  // namespace

StatusOr<Solution> MeteredSolve(const Problem& problem, EstimatorKind kind) {
  return TimedSolve(problem.model.family, kind, [&] { return Solve(problem, kind); });
}

StatusOr<Solution> MeteredToolSolve(const ToolProblem& problem, EstimatorKind kind) {
  return TimedSolve(problem.model.family, kind, [&] { return SolveWithTools(problem, kind); });
}

void SetSolveQueueDepth(int depth) {
  if (Metrics::Impl* m = g_metrics.load()) m->solve_queue_depth.Set(depth);
}

std::string_view FamilyLabel(FamilyKind kind) {
  switch (kind) {
    case FamilyKind::kAboutZ:
      return "about_z";
    case FamilyKind::kKnownTilt:
      return "known_tilt";
    case FamilyKind::kFree:
      return "free";
  }
  return "unknown";
}

}  // namespace handclasp::server
