// Size limits: messages over the receive limit, a million points, and more
// watch streams than the server has threads (hostile_fixture.h).
#include <grpcpp/grpcpp.h>

#include <chrono>
#include <functional>
#include <iostream>
#include <limits>
#include <memory>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "tests/e2e/hostile_fixture.h"

namespace handclasp::hostile {
namespace {

// --- size limits -------------------------------------------------------------------------

TEST_F(HostileTest, MessagesOverTheReceiveLimitAreResourceExhausted) {
  std::vector<Case> cases;
  // gRPC refuses these before any handler runs.
  cases.push_back({"CreateCell with a description of 16 MiB + 1 KiB",
                   [this] {
                     v1::Cell cell;
                     cell.set_description(std::string(kMaxReceive_bytes + 1024, 'd'));
                     return client_->CreateCell("c9", cell).status();
                   },
                   StatusCode::kResourceExhausted, "larger than max"});
  cases.push_back(
      {"GetCell with a 17 MiB name",
       [this] { return client_->GetCell("cells/" + std::string(17u << 20, 'n')).status(); },
       StatusCode::kResourceExhausted, "larger than max"});
  cases.push_back({"AddPoints of 40 MiB (unknown field)",
                   [this] {
                     return Raw("AddPoints", PointsRequest(s1_, 2, 120).SerializeAsString() +
                                                 LenField(99, std::string(40u << 20, 'p')));
                   },
                   StatusCode::kResourceExhausted, "larger than max"});
  // Under 16 MiB the server reads the request and refuses it itself (this
  // pins the limit: gRPC's default is 4 MiB).
  cases.push_back({"CreateCell with a description of 15 MiB",
                   [this] {
                     v1::Cell cell;
                     cell.set_description(std::string(15u << 20, 'd'));
                     return client_->CreateCell("c9", cell).status();
                   },
                   StatusCode::kInvalidArgument, "cell.description"});
  cases.push_back({"ListCells with a page_token of 8 MiB",
                   [this] {
                     v1::ListCellsRequest r;
                     r.set_page_token(std::string(8u << 20, 'a'));
                     return client_->ListCells(r).status();
                   },
                   StatusCode::kInvalidArgument, "page_token"});
  CheckAll(cases);
}

TEST_F(HostileTest, AMillionPoints) {
  // One request of a million points (~60 MB): over the receive limit.
  {
    v1::Point point;
    point.mutable_b1_p_mm()->set_x(1000.5);
    point.mutable_b1_p_mm()->set_y(-200.25);
    point.mutable_b1_p_mm()->set_z(800.125);
    point.mutable_b2_p_mm()->set_x(-300.5);
    point.mutable_b2_p_mm()->set_y(400.75);
    point.mutable_b2_p_mm()->set_z(1200.0);
    const std::string one = LenField(2, point.SerializeAsString());
    std::string bytes = LenField(1, s1_) + LenField(3, "a-million");
    bytes.reserve(bytes.size() + one.size() * 1'000'000);
    for (int i = 0; i < 1'000'000; ++i) bytes += one;
    ASSERT_TRUE(
        Check(RawCase("AddPoints with 1,000,000 points in one request", "AddPoints",
                      std::move(bytes), StatusCode::kResourceExhausted, "larger than max")));
  }
  ASSERT_TRUE(Check(
      {"AddPoints with 10,001 points in one request",
       [this] {
         return client_->AddPoints(PointsRequest(s1_, kMaxPointsPerRequest + 1, 130)).status();
       },
       StatusCode::kInvalidArgument, "points"}));

  // As many 10,000-point batches into one session: up to the limit, then over.
  auto session = client_->CreateSession("cells/c1", v1::Session());
  ASSERT_TRUE(session.ok());
  const std::string big = session->name();
  auto add = [&](int n, const std::string& id) {
    return client_->AddPoints(
        PointsRequest(big, n, 1000 + static_cast<int>(std::hash<std::string>()(id) % 100000), id));
  };
  int stored = 0;
  for (int b = 1; stored + kMaxPointsPerRequest <= kMaxPointsPerSession - 5000; ++b) {
    auto r = add(kMaxPointsPerRequest, "batch-" + std::to_string(b));
    ASSERT_TRUE(r.ok()) << "batch " << b << ": " << r.status().message();
    stored += kMaxPointsPerRequest;
  }
  ASSERT_TRUE(add(5000, "batch-half").ok());
  stored += 5000;
  ASSERT_EQ(stored, kMaxPointsPerSession - 5000);
  before_ = Snapshot();

  // 95,000 + 10,000 would exceed: refused whole, not cut at the limit.
  std::string limit = std::to_string(kMaxPointsPerSession);
  ASSERT_TRUE(Check({"AddPoints of 10,000 into a session of 95,000",
                     [&] { return add(kMaxPointsPerRequest, "batch-over").status(); },
                     StatusCode::kResourceExhausted, limit}));
  auto last = add(5000, "batch-last");
  ASSERT_TRUE(last.ok()) << "filling the session up to the limit exactly: "
                         << last.status().message();
  before_ = Snapshot();
  ASSERT_TRUE(Check({"AddPoints of 1 into a full session",
                     [&] { return add(1, "batch-one-more").status(); },
                     StatusCode::kResourceExhausted, limit}));
  // A retry of the batch that filled the session stores nothing: it is
  // replayed (exactly-once), not refused for the limit.
  ASSERT_TRUE(Check({"AddPoints retry of the last accepted batch",
                     [&] {
                       auto r = add(5000, "batch-last");
                       if (r.ok()) {
                         EXPECT_TRUE(r->replayed());
                       }
                       return r.status();
                     },
                     StatusCode::kOk, ""}));
  EXPECT_EQ(client_->GetSession(big)->point_count(), kMaxPointsPerSession);
  // page_size above 1000 is clamped.
  v1::ListPointsRequest list;
  list.set_parent(big);
  list.set_page_size(std::numeric_limits<int32_t>::max());
  auto page = client_->ListPoints(list);
  ASSERT_TRUE(page.ok()) << page.status().message();
  EXPECT_EQ(page->points_size(), 1000);
  EXPECT_FALSE(page->next_page_token().empty());
}

// --- many streams ------------------------------------------------------------------------

// Each watch stream holds one of the server's threads for its whole life
// (--max-threads, default 256). One client opening more watches than that
// must not take the service away from everyone else: the extra watches may
// be refused (RESOURCE_EXHAUSTED), but health and ordinary calls on other
// connections must keep working -- and health must not say SERVING while
// ordinary calls are refused.
TEST_F(HostileTest, ManyWatchStreamsLeaveRoomForOtherCalls) {
  constexpr int kWatches = 300;
  auto channel = grpc::CreateCustomChannel(server_->target(), grpc::InsecureChannelCredentials(),
                                           FreshChannelArgs());
  auto stub = v1::HandclaspService::NewStub(channel);
  struct Stream {
    grpc::ClientContext context;
    std::unique_ptr<grpc::ClientReader<v1::ActivationEvent>> reader;
  };
  std::vector<std::unique_ptr<Stream>> streams;
  v1::WatchCalibrationsRequest request;
  request.set_parent("cells/c1");
  for (int i = 0; i < kWatches; ++i) {
    auto s = std::make_unique<Stream>();
    s->context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    s->reader = stub->WatchCalibrations(&s->context, request);
    streams.push_back(std::move(s));
  }
  // Every stream is either established (its initial metadata arrives) or
  // refused; wait for that before probing.
  for (auto& s : streams) s->reader->WaitForInitialMetadata();
  int refused = 0;
  const Status health = Health(health_.get());
  EXPECT_TRUE(health.ok()) << "health with " << kWatches
                           << " watch streams open: " << handclasp::StatusCodeName(health.code())
                           << " \"" << health.message() << "\"";
  auto cell = client_->GetCell("cells/c1");
  EXPECT_TRUE(cell.ok()) << "GetCell with " << kWatches << " watch streams open: "
                         << handclasp::StatusCodeName(cell.status().code()) << " \""
                         << cell.status().message() << "\"";
  std::cout << "[hostile] with " << kWatches << " watches open: health -> "
            << handclasp::StatusCodeName(health.code()) << ", GetCell -> "
            << handclasp::StatusCodeName(cell.status().code()) << "\n";
  for (auto& s : streams) s->context.TryCancel();
  for (auto& s : streams) {
    v1::ActivationEvent e;
    while (s->reader->Read(&e)) {
    }
    const Status status = client::FromGrpcStatus(s->reader->Finish());
    if (status.code() == StatusCode::kResourceExhausted) ++refused;
    EXPECT_TRUE(status.code() == StatusCode::kCancelled ||
                status.code() == StatusCode::kResourceExhausted)
        << handclasp::StatusCodeName(status.code()) << " " << status.message();
  }
  std::cout << "[hostile] " << refused << " of " << kWatches << " watches refused\n";
  // The server notices a cancelled watch within its poll interval (150 ms),
  // and holds the slot until then: wait until a new watch is taken again
  // (the snapshot at the end reads the log through one).
  bool accepted = false;
  for (int attempt = 0; attempt < 100 && !accepted; ++attempt) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(300));
    auto reader = stub->WatchCalibrations(&context, request);
    v1::ActivationEvent e;
    while (reader->Read(&e)) {
    }
    accepted = client::FromGrpcStatus(reader->Finish()).code() != StatusCode::kResourceExhausted;
    if (!accepted) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_TRUE(accepted) << "watch slots were not released after the streams were cancelled";
  EXPECT_TRUE(ExpectServing("after " + std::to_string(kWatches) + " watch streams"));
}

}  // namespace
}  // namespace handclasp::hostile
