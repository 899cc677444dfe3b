// What every engine of db::Store shares, written once: argument checks,
// page tokens, the stored form of point-id lists, the record checks made
// before a write, and the store's limits. No engine code here.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/status.h"
#include "db/store.h"

namespace handclasp::db::internal {

constexpr int64_t kMaxInt64 = std::numeric_limits<int64_t>::max();
constexpr int kDefaultActivationLimit = 1000;

int64_t SystemClockUs();

Status NotFound(const std::string& name);

Status CheckCellId(const std::string& id);

bool IsLowerHex64(const std::string& s);

StatusOr<int> EffectivePageSize(int page_size);

std::string HexEncode(const std::string& raw);

bool HexDecode(const std::string& hex, std::string* raw);

std::string MakePageToken(const std::string& fingerprint, const std::string& cursor);

// The cursor of a token made for the same fingerprint; kInvalidArgument
// otherwise.
StatusOr<std::string> ParsePageToken(const std::string& token, const std::string& fingerprint);

StatusOr<int64_t> ParseIntCursor(const std::string& token, const std::string& fingerprint);

// A list call's arguments, checked: the page size to use, the list's
// fingerprint (what its page tokens are bound to: the list, its parent and
// filter) and the integer cursor, from the token or `start` on the first page.
struct ListPosition {
  int page_size = 0;
  std::string fingerprint;
  int64_t cursor = 0;
};
StatusOr<ListPosition> StartList(std::string fingerprint, int page_size,
                                 const std::string& page_token, int64_t start);

// The fingerprint of a ListCalibrations call: its cell and its filter.
std::string CalibrationListFingerprint(const std::string& cell_id, const CalibrationFilter& filter);

// The state the queries derive from the logs, as they return it (2 ACTIVE,
// 3 SUPERSEDED, 4 REJECTED, anything else CANDIDATE); both engines' SQL
// computes the same code.
CalibrationState CalibrationStateFromCode(int64_t code);

// A new session as stored: a robot whose mount is empty takes the cell's
// mount and tool offset.
Session WithCellSetup(Session session, const Cell& cell);

std::string PointIdsJson(const std::vector<int64_t>& ids);

// Parses the "[1,2,3]" this file writes.
StatusOr<std::vector<int64_t>> ParsePointIds(const std::string& json);

Status ValidateCalibration(const Calibration& r);

// Strict RFC 8259 JSON (what SQLite's json_valid and PostgreSQL's json
// type accept), so both engines refuse the same texts with a message naming
// the field. Empty text is "not given" and valid.
bool IsValidJson(std::string_view text);
Status CheckJsonField(const std::string& text, const std::string& field);

// A flat JSON object of strings and integers, for an audit event's details.
class JsonObject {
 public:
  JsonObject& Add(std::string_view key, std::string_view text);
  JsonObject& Add(std::string_view key, int64_t number);
  // nullopt is written as null.
  JsonObject& Add(std::string_view key, std::optional<int64_t> number);
  std::string str() const { return body_ + "}"; }

 private:
  void Key(std::string_view key);
  std::string body_ = "{";
};

// One change as the audit log keeps it (each engine appends it in the
// change's own transaction).
struct AuditRecord {
  std::string_view cell_id;
  int64_t time_us = 0;
  std::string_view actor;
  std::string_view peer;
  const char* action = "";
  std::string resource;
  std::string details_json = "{}";
};

// Adds "request_id" to an event's details when the change carried one.
void AddRequestId(JsonObject& details, const RequestKey& request);

// Per cell, calibration create times and activation times never decrease:
// when the clock stepped back, the new record takes the previous one's time.
inline int64_t NotBeforeUs(int64_t now_us, int64_t previous_us) {
  return now_us < previous_us ? previous_us : now_us;
}

// --- the checks made before a write's transaction ----------------------------

Status CheckNewCell(const Cell& cell);
Status CheckNewSession(const Session& session);
// AddPoints: request id length, batch size, finite coordinates, raw poses
// valid JSON (all before any lock or transaction).
Status CheckPointBatch(const std::string& request_id, const std::vector<NewPoint>& points);

// --- the request log, engine-independent half --------------------------------

// Outside any transaction: a request id of at most kMaxRequestIdLength
// characters and, with an id, a content hash of 64 lowercase hex digits and
// field names that are not empty.
Status CheckRequestKey(const RequestKey& key);

StatusOr<RequestMethod> ParseRequestMethod(const std::string& name);

// `logged` is the request the log holds under key.request_id in the cell.
// OK when `key` is a replay of it (same method, same content hash);
// otherwise kInvalidArgument naming the id, the first call and what
// differs. `logged_fields` reads the logged per-field digests (only called
// when the hashes differ).
Status CheckReplay(
    const std::string& cell_id, RequestMethod method, const RequestKey& key,
    const LoggedRequest& logged,
    const std::function<StatusOr<std::map<std::string, std::string>>()>& logged_fields);

// The JSON object of per-field digests the log stores (content_fields).
std::string FieldDigestsJson(const RequestKey& key);

// --- the store's own refusals, one wording for every engine ---------------------

Status AddPointsReusedIdError(const std::string& cell, int64_t session,
                              const std::string& request_id);
Status SessionClosedForPointsError(const std::string& cell, int64_t session);
Status SessionFullError(const std::string& cell, int64_t session, int64_t point_count,
                        size_t adding);
Status SessionAlreadyClosedError(const std::string& cell, int64_t session);
Status PointAlreadyExcludedError(const std::string& cell, int64_t session, int64_t point);
Status PointNotInSessionError(const std::string& cell, int64_t session, int64_t point);
Status NoActiveCalibrationError(const std::string& cell);
Status NothingActiveAtError(const std::string& cell, int64_t at_time_us);
Status RejectedCannotBeActivatedError(const std::string& cell, int64_t version);
Status AlreadyActiveError(const std::string& cell, int64_t version);
Status AlreadyRejectedError(const std::string& cell, int64_t version);
Status ActiveCannotBeRejectedError(const std::string& cell, int64_t version);
Status ActivationNotFoundError(const std::string& cell, int64_t seq);
// ListActivations: 0 or more than 1000 = 1000; negative = kInvalidArgument.
StatusOr<int> EffectiveActivationLimit(int limit);

template <size_t N>
Status CheckFinite(const std::array<double, N>& values, const std::string& what) {
  for (size_t i = 0; i < N; ++i) {
    if (!std::isfinite(values[i])) {
      return InvalidArgumentError(what + "[" + std::to_string(i) + "] is not a finite number");
    }
  }
  return OkStatus();
}

}  // namespace handclasp::db::internal
