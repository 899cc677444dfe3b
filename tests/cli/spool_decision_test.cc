// The spool's decision table (client/cli/spool.h DecideSpooledEntry;
// client/README.md "The spool"): every reason of core/error_reason.h, and
// the fallback on the code for every gRPC code when an error carries no
// reason or one this client does not know. In process, no server.
#include <gtest/gtest.h>

#include <iterator>
#include <string>

#include "client/cli/spool.h"
#include "core/error_reason.h"

namespace handclasp::cli {
namespace {

using D = SpoolDecision;

struct ReasonCase {
  const char* reason;
  StatusCode code;  // the code the server sends it with
  D expected;
};

// The reason decides, whatever the code: a reason the server attaches to an
// unusual code (RESOURCE_EXHAUSTED for both SESSION_FULL and DISK_FULL) must
// still land in its own row.
const ReasonCase kReasons[] = {
    {reason::kInvalidField, StatusCode::kInvalidArgument, D::kReject},
    {reason::kRequestIdReused, StatusCode::kInvalidArgument, D::kReject},
    {reason::kNotFound, StatusCode::kNotFound, D::kReject},
    {reason::kAlreadyExists, StatusCode::kAlreadyExists, D::kReject},
    {reason::kSessionFull, StatusCode::kResourceExhausted, D::kReject},
    {reason::kSessionClosed, StatusCode::kFailedPrecondition, D::kReject},
    {reason::kFailedPrecondition, StatusCode::kFailedPrecondition, D::kReject},
    {reason::kPermissionDenied, StatusCode::kPermissionDenied, D::kKeepAndGoOn},
    {reason::kDiskFull, StatusCode::kResourceExhausted, D::kKeepAndStop},
    {reason::kStoreUnavailable, StatusCode::kUnavailable, D::kKeepAndStop},
    {reason::kServerOverloaded, StatusCode::kResourceExhausted, D::kKeepAndStop},
    {reason::kTokenLimit, StatusCode::kResourceExhausted, D::kKeepAndStop},
    {reason::kUnauthenticated, StatusCode::kUnauthenticated, D::kKeepAndStop},
    {reason::kCancelled, StatusCode::kCancelled, D::kKeepAndStop},
    {reason::kDeadlineExceeded, StatusCode::kDeadlineExceeded, D::kKeepAndStop},
    {reason::kAborted, StatusCode::kAborted, D::kKeepAndStop},
    {reason::kUnimplemented, StatusCode::kUnimplemented, D::kKeepAndStop},
    {reason::kDataLoss, StatusCode::kDataLoss, D::kKeepAndStop},
    {reason::kInternal, StatusCode::kInternal, D::kKeepAndGoOn},
};

TEST(SpoolDecision, EveryReasonWithItsCode) {
  for (const ReasonCase& c : kReasons) {
    const Status status = Status(c.code, "message").set_reason(c.reason);
    EXPECT_EQ(DecideSpooledEntry(status), c.expected)
        << c.reason << ": " << SpoolDecisionName(DecideSpooledEntry(status)) << ", expected "
        << SpoolDecisionName(c.expected);
  }
}

// The same reasons under a code that would decide otherwise: the reason wins.
TEST(SpoolDecision, TheReasonWinsOverTheCode) {
  for (const ReasonCase& c : kReasons) {
    for (StatusCode other :
         {StatusCode::kUnavailable, StatusCode::kInvalidArgument, StatusCode::kResourceExhausted}) {
      const Status status = Status(other, "message").set_reason(c.reason);
      EXPECT_EQ(DecideSpooledEntry(status), c.expected) << c.reason << " with code " << other;
    }
  }
}

struct CodeCase {
  StatusCode code;
  D expected;
};

// No reason: gRPC's own errors (the server away, a deadline), an older
// server, or a reason newer than this client.
const CodeCase kCodes[] = {
    {StatusCode::kCancelled, D::kKeepAndStop},
    {StatusCode::kUnknown, D::kKeepAndGoOn},
    {StatusCode::kInvalidArgument, D::kReject},
    {StatusCode::kDeadlineExceeded, D::kKeepAndStop},
    {StatusCode::kNotFound, D::kReject},
    {StatusCode::kAlreadyExists, D::kReject},
    {StatusCode::kPermissionDenied, D::kKeepAndGoOn},
    {StatusCode::kResourceExhausted, D::kKeepAndGoOn},  // SESSION_FULL or DISK_FULL: unknown
    {StatusCode::kFailedPrecondition, D::kReject},
    {StatusCode::kAborted, D::kKeepAndStop},
    {StatusCode::kOutOfRange, D::kReject},
    {StatusCode::kUnimplemented, D::kKeepAndStop},
    {StatusCode::kInternal, D::kKeepAndGoOn},
    {StatusCode::kUnavailable, D::kKeepAndStop},
    {StatusCode::kDataLoss, D::kKeepAndStop},
    {StatusCode::kUnauthenticated, D::kKeepAndStop},
};

TEST(SpoolDecision, WithoutAReasonTheCodeDecides) {
  ASSERT_EQ(std::size(kCodes), 16u);  // every code but OK
  for (const CodeCase& c : kCodes) {
    EXPECT_EQ(DecideSpooledEntry(Status(c.code, "message")), c.expected)
        << c.code << ": " << SpoolDecisionName(DecideSpooledEntry(Status(c.code, "message")));
  }
}

TEST(SpoolDecision, AnUnknownReasonFallsBackOnTheCode) {
  for (const CodeCase& c : kCodes) {
    const Status status = Status(c.code, "message").set_reason("SOMETHING_NEWER");
    EXPECT_EQ(DecideSpooledEntry(status), c.expected) << c.code;
  }
}

// A code outside gRPC's table (a newer or broken peer) neither drops the
// batch nor jams the queue.
TEST(SpoolDecision, ACodeOutsideTheTableKeepsTheEntryAndGoesOn) {
  EXPECT_EQ(DecideSpooledEntry(Status(static_cast<StatusCode>(99), "message")), D::kKeepAndGoOn);
}

TEST(SpoolDecision, Names) {
  EXPECT_STREQ(SpoolDecisionName(D::kReject), "reject");
  EXPECT_STREQ(SpoolDecisionName(D::kKeepAndStop), "keep-and-stop");
  EXPECT_STREQ(SpoolDecisionName(D::kKeepAndGoOn), "keep-and-go-on");
}

}  // namespace
}  // namespace handclasp::cli
