#include "db/store_contract.h"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cstdio>
#include <unordered_set>

#include "core/error_reason.h"
#include "core/resource_names.h"

namespace handclasp::db::internal {

int64_t SystemClockUs() {
  return std::chrono::duration_cast<std::chrono::microseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// --- names and validation --------------------------------------------------

Status NotFound(const std::string& name) { return NotFoundError(name + " does not exist"); }

Status CheckCellId(const std::string& id) {
  if (IsValidCellId(id)) return OkStatus();
  return InvalidArgumentError("invalid cell id '" + id +
                              "': use 1-63 characters a-z, 0-9 and '-', starting "
                              "with a letter and not ending with '-'");
}

bool IsLowerHex64(const std::string& s) {
  return s.size() == 64 && std::all_of(s.begin(), s.end(), [](char c) {
           return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f');
         });
}

StatusOr<int> EffectivePageSize(int page_size) {
  if (page_size < 0) {
    return InvalidArgumentError("page_size must not be negative");
  }
  if (page_size == 0) return kDefaultPageSize;
  return std::min(page_size, kMaxPageSize);
}

// --- page tokens: hex("<list kind>|<filter fingerprint>|<cursor>") ----------

std::string HexEncode(const std::string& raw) {
  static const char kDigits[] = "0123456789abcdef";
  std::string out;
  out.reserve(raw.size() * 2);
  for (unsigned char c : raw) {
    out.push_back(kDigits[c >> 4]);
    out.push_back(kDigits[c & 15]);
  }
  return out;
}

bool HexDecode(const std::string& hex, std::string* raw) {
  if (hex.size() % 2 != 0) return false;
  auto value = [](char c) -> int {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    return -1;
  };
  raw->clear();
  for (size_t i = 0; i < hex.size(); i += 2) {
    const int hi = value(hex[i]);
    const int lo = value(hex[i + 1]);
    if (hi < 0 || lo < 0) return false;
    raw->push_back(static_cast<char>(hi * 16 + lo));
  }
  return true;
}

std::string MakePageToken(const std::string& fingerprint, const std::string& cursor) {
  return HexEncode(fingerprint + "|" + cursor);
}

// The cursor of a token made for the same fingerprint; kInvalidArgument
// otherwise.
StatusOr<std::string> ParsePageToken(const std::string& token, const std::string& fingerprint) {
  std::string raw;
  const std::string prefix = fingerprint + "|";
  if (!HexDecode(token, &raw) || raw.compare(0, prefix.size(), prefix) != 0) {
    return InvalidArgumentError(
        "invalid page_token: it must come from the previous response of the "
        "same list call with the same filter");
  }
  return raw.substr(prefix.size());
}

StatusOr<int64_t> ParseIntCursor(const std::string& token, const std::string& fingerprint) {
  StatusOr<std::string> cursor = ParsePageToken(token, fingerprint);
  if (!cursor.ok()) return cursor.status();
  try {
    size_t used = 0;
    const long long value = std::stoll(*cursor, &used);
    if (used == cursor->size()) return static_cast<int64_t>(value);
  } catch (const std::exception&) {
  }
  return InvalidArgumentError("invalid page_token");
}

StatusOr<ListPosition> StartList(std::string fingerprint, int page_size,
                                 const std::string& page_token, int64_t start) {
  StatusOr<int> size = EffectivePageSize(page_size);
  if (!size.ok()) return size.status();
  ListPosition list;
  list.page_size = *size;
  list.fingerprint = std::move(fingerprint);
  list.cursor = start;
  if (!page_token.empty()) {
    StatusOr<int64_t> cursor = ParseIntCursor(page_token, list.fingerprint);
    if (!cursor.ok()) return cursor.status();
    list.cursor = *cursor;
  }
  return list;
}

std::string CalibrationListFingerprint(const std::string& cell_id,
                                       const CalibrationFilter& filter) {
  const int state = filter.state.has_value() ? static_cast<int>(*filter.state) : 0;
  auto opt = [](const std::optional<int64_t>& v) {
    return v.has_value() ? std::to_string(*v) : std::string("-");
  };
  return "calibrations|" + cell_id + "|" + opt(filter.since_us) + "|" + opt(filter.until_us) + "|" +
         std::to_string(state) + "|" + (filter.view == CalibrationView::kFull ? "full" : "basic");
}

CalibrationState CalibrationStateFromCode(int64_t code) {
  switch (code) {
    case 2:
      return CalibrationState::kActive;
    case 3:
      return CalibrationState::kSuperseded;
    case 4:
      return CalibrationState::kRejected;
    default:
      return CalibrationState::kCandidate;
  }
}

Session WithCellSetup(Session session, const Cell& cell) {
  if (session.mount1.empty()) {
    session.mount1 = cell.robot1.mount;
    session.tool_offset1_mm = cell.robot1.tool_offset_mm;
  }
  if (session.mount2.empty()) {
    session.mount2 = cell.robot2.mount;
    session.tool_offset2_mm = cell.robot2.tool_offset_mm;
  }
  return session;
}

std::string PointIdsJson(const std::vector<int64_t>& ids) {
  std::string out = "[";
  for (size_t i = 0; i < ids.size(); ++i) {
    if (i > 0) out += ",";
    out += std::to_string(ids[i]);
  }
  out += "]";
  return out;
}

// Parses the "[1,2,3]" this file writes.
StatusOr<std::vector<int64_t>> ParsePointIds(const std::string& json) {
  std::vector<int64_t> ids;
  size_t i = 0;
  auto skip = [&] {
    while (i < json.size() && json[i] == ' ') ++i;
  };
  skip();
  if (i >= json.size() || json[i] != '[') {
    return DataLossError("stored point_ids is not a list");
  }
  ++i;
  skip();
  if (i < json.size() && json[i] == ']') return ids;
  while (i < json.size()) {
    skip();
    size_t used = 0;
    try {
      ids.push_back(std::stoll(json.substr(i, 24), &used));
    } catch (const std::exception&) {
      return DataLossError("stored point_ids is damaged");
    }
    i += used;
    skip();
    if (i < json.size() && json[i] == ',') {
      ++i;
      continue;
    }
    if (i < json.size() && json[i] == ']') return ids;
    break;
  }
  return DataLossError("stored point_ids is damaged");
}

Status ValidateCalibration(const Calibration& r) {
  Status cell = CheckCellId(r.cell_id);
  if (!cell.ok()) return cell;
  Status finite = CheckFinite(r.b1_R_b2, "b1_R_b2");
  if (finite.ok()) finite = CheckFinite(r.b1_t_b2_mm, "b1_t_b2_mm");
  if (finite.ok()) finite = CheckFinite(r.quaternion_wxyz, "quaternion_wxyz");
  if (finite.ok()) finite = CheckFinite(r.euler_zyz_deg, "euler_zyz_deg");
  if (!finite.ok()) return finite;
  if (r.model.empty()) return InvalidArgumentError("model is empty");
  if (r.estimator.empty()) return InvalidArgumentError("estimator is empty");
  if (!IsLowerHex64(r.point_set_sha256)) {
    return InvalidArgumentError("point_set_sha256 must be 64 lowercase hexadecimal digits");
  }
  if (!r.session_id.has_value() && !r.point_ids.empty()) {
    return InvalidArgumentError("point_ids need a session_id");
  }
  std::unordered_set<int64_t> seen;
  for (int64_t id : r.point_ids) {
    if (!seen.insert(id).second) {
      return InvalidArgumentError("point " + std::to_string(id) + " appears twice in point_ids");
    }
  }
  return OkStatus();
}

// --- JSON --------------------------------------------------------------------

namespace {

// Recursive descent over RFC 8259; depth-limited like the engines' parsers.
class JsonValidator {
 public:
  explicit JsonValidator(std::string_view text) : s_(text) {}
  bool Valid() {
    Space();
    if (!Value(0)) return false;
    Space();
    return i_ == s_.size();
  }

 private:
  static constexpr int kMaxDepth = 1000;
  bool More() const { return i_ < s_.size(); }
  char Peek() const { return s_[i_]; }
  void Space() {
    while (More() && (Peek() == ' ' || Peek() == '\t' || Peek() == '\n' || Peek() == '\r')) ++i_;
  }
  bool Literal(std::string_view word) {
    if (s_.substr(i_, word.size()) != word) return false;
    i_ += word.size();
    return true;
  }
  bool Digits() {
    const size_t start = i_;
    while (More() && Peek() >= '0' && Peek() <= '9') ++i_;
    return i_ > start;
  }
  bool Number() {
    if (More() && Peek() == '-') ++i_;
    if (!More()) return false;
    if (Peek() == '0') {
      ++i_;
    } else if (!Digits()) {
      return false;
    }
    if (More() && Peek() == '.') {
      ++i_;
      if (!Digits()) return false;
    }
    if (More() && (Peek() == 'e' || Peek() == 'E')) {
      ++i_;
      if (More() && (Peek() == '+' || Peek() == '-')) ++i_;
      if (!Digits()) return false;
    }
    return true;
  }
  bool String() {
    ++i_;  // the opening quote
    while (More()) {
      const auto c = static_cast<unsigned char>(s_[i_++]);
      if (c == '"') return true;
      if (c < 0x20) return false;
      if (c != '\\') continue;
      if (!More()) return false;
      const char e = s_[i_++];
      if (e == 'u') {
        for (int k = 0; k < 4; ++k, ++i_) {
          if (!More() || !std::isxdigit(static_cast<unsigned char>(Peek()))) return false;
        }
      } else if (std::string_view("\"\\/bfnrt").find(e) == std::string_view::npos) {
        return false;
      }
    }
    return false;
  }
  bool Value(int depth) {
    if (!More() || depth > kMaxDepth) return false;
    switch (Peek()) {
      case '{':
        return Container(depth, '}', true);
      case '[':
        return Container(depth, ']', false);
      case '"':
        return String();
      case 't':
        return Literal("true");
      case 'f':
        return Literal("false");
      case 'n':
        return Literal("null");
      default:
        return Number();
    }
  }
  bool Container(int depth, char close, bool object) {
    ++i_;
    Space();
    if (More() && Peek() == close) {
      ++i_;
      return true;
    }
    while (true) {
      Space();
      if (object) {
        if (!More() || Peek() != '"' || !String()) return false;
        Space();
        if (!More() || Peek() != ':') return false;
        ++i_;
        Space();
      }
      if (!Value(depth + 1)) return false;
      Space();
      if (!More()) return false;
      const char c = s_[i_++];
      if (c == close) return true;
      if (c != ',') return false;
    }
  }

  std::string_view s_;
  size_t i_ = 0;
};

void AppendJsonString(std::string_view text, std::string* out) {
  out->push_back('"');
  for (const char ch : text) {
    const auto c = static_cast<unsigned char>(ch);
    switch (c) {
      case '"':
        *out += "\\\"";
        break;
      case '\\':
        *out += "\\\\";
        break;
      case '\n':
        *out += "\\n";
        break;
      case '\r':
        *out += "\\r";
        break;
      case '\t':
        *out += "\\t";
        break;
      default:
        if (c < 0x20) {
          char buf[8];
          std::snprintf(buf, sizeof(buf), "\\u%04x", c);
          *out += buf;
        } else {
          out->push_back(ch);
        }
    }
  }
  out->push_back('"');
}

}  // namespace

bool IsValidJson(std::string_view text) { return JsonValidator(text).Valid(); }

Status CheckJsonField(const std::string& text, const std::string& field) {
  if (text.empty() || IsValidJson(text)) return OkStatus();
  return InvalidArgumentError(field + " is not valid JSON");
}

void JsonObject::Key(std::string_view key) {
  if (body_.size() > 1) body_ += ",";
  AppendJsonString(key, &body_);
  body_ += ":";
}

JsonObject& JsonObject::Add(std::string_view key, std::string_view text) {
  Key(key);
  AppendJsonString(text, &body_);
  return *this;
}

JsonObject& JsonObject::Add(std::string_view key, int64_t number) {
  Key(key);
  body_ += std::to_string(number);
  return *this;
}

JsonObject& JsonObject::Add(std::string_view key, std::optional<int64_t> number) {
  if (number.has_value()) return Add(key, *number);
  Key(key);
  body_ += "null";
  return *this;
}

void AddRequestId(JsonObject& details, const RequestKey& request) {
  if (!request.request_id.empty()) details.Add("request_id", request.request_id);
}

// --- checks before a write ---------------------------------------------------

Status CheckNewCell(const Cell& cell) {
  Status id = CheckCellId(cell.id);
  if (!id.ok()) return id;
  if (cell.robot1.mount.empty() || cell.robot2.mount.empty()) {
    return InvalidArgumentError("both robots need a mount");
  }
  Status finite = CheckFinite(cell.robot1.tool_offset_mm, "robot1.tool_offset_mm");
  if (finite.ok()) finite = CheckFinite(cell.robot2.tool_offset_mm, "robot2.tool_offset_mm");
  return finite;
}

Status CheckNewSession(const Session& session) {
  Status finite = CheckFinite(session.tool_offset1_mm, "tool_offset1_mm");
  if (finite.ok()) finite = CheckFinite(session.tool_offset2_mm, "tool_offset2_mm");
  return finite;
}

Status CheckPointBatch(const std::string& request_id, const std::vector<NewPoint>& points) {
  if (request_id.size() > kMaxRequestIdLength) {
    return InvalidArgumentError("request_id is longer than 128 characters");
  }
  if (points.empty()) return InvalidArgumentError("no points to add");
  if (points.size() > static_cast<size_t>(kMaxPointsPerBatch)) {
    return InvalidArgumentError("a batch has at most " + std::to_string(kMaxPointsPerBatch) +
                                " points; split it");
  }
  for (size_t i = 0; i < points.size(); ++i) {
    const std::string at = "points[" + std::to_string(i) + "].";
    Status finite = CheckFinite(points[i].p1_mm, at + "p1_mm");
    if (finite.ok()) finite = CheckFinite(points[i].p2_mm, at + "p2_mm");
    if (!finite.ok()) return finite;
  }
  // Here, before any lock: SQLite's group commit would otherwise parse every
  // raw pose of a 10,000-point batch inside the shared transaction.
  for (size_t i = 0; i < points.size(); ++i) {
    const std::string at = "points[" + std::to_string(i) + "].";
    Status json = CheckJsonField(points[i].raw_pose1_json, at + "raw_pose1_json");
    if (json.ok()) json = CheckJsonField(points[i].raw_pose2_json, at + "raw_pose2_json");
    if (!json.ok()) return json;
  }
  return OkStatus();
}

// --- the request log ---------------------------------------------------------

Status CheckRequestKey(const RequestKey& key) {
  if (key.request_id.size() > kMaxRequestIdLength) {
    return InvalidArgumentError("request_id is longer than " + std::to_string(kMaxRequestIdLength) +
                                " characters");
  }
  if (key.request_id.empty()) return OkStatus();
  if (!IsLowerHex64(key.content_sha256)) {
    return InvalidArgumentError(
        "the content hash of request_id '" + key.request_id +
        "' must be 64 lowercase hexadecimal digits (SHA-256 of the request without its id)");
  }
  for (const auto& field : key.field_digests) {
    if (field.first.empty()) {
      return InvalidArgumentError("a field digest of request_id '" + key.request_id +
                                  "' has no field name");
    }
  }
  return OkStatus();
}

StatusOr<RequestMethod> ParseRequestMethod(const std::string& name) {
  for (RequestMethod m : {RequestMethod::kCreateSession, RequestMethod::kCloseSession,
                          RequestMethod::kExcludePoint, RequestMethod::kSolveSession,
                          RequestMethod::kActivateCalibration, RequestMethod::kRejectCalibration}) {
    if (name == RequestMethodName(m)) return m;
  }
  return DataLossError("the request log names an unknown method '" + name + "'");
}

namespace {

std::string JoinFields(const std::vector<std::string>& fields) {
  std::string out;
  for (size_t i = 0; i < fields.size(); ++i) {
    if (i > 0) out += i + 1 == fields.size() ? " and " : ", ";
    out += fields[i];
  }
  return out;
}

}  // namespace

Status CheckReplay(
    const std::string& cell_id, RequestMethod method, const RequestKey& key,
    const LoggedRequest& logged,
    const std::function<StatusOr<std::map<std::string, std::string>>()>& logged_fields) {
  const std::string first = "request_id '" + key.request_id + "' was already used in " +
                            CellName(cell_id) + " for " + RequestMethodName(logged.method) + " (" +
                            logged.resource + ")";
  if (logged.method != method) {
    return InvalidArgumentError(first + ", not for " + RequestMethodName(method) +
                                "; give every call its own request_id")
        .set_reason(reason::kRequestIdReused);
  }
  if (logged.content_sha256 == key.content_sha256) return OkStatus();
  StatusOr<std::map<std::string, std::string>> fields = logged_fields();
  if (!fields.ok()) return fields.status();
  // The fields whose digests differ, in the order of `key` (then the ones
  // only the log has).
  std::map<std::string, std::string>& logged_digests = *fields;
  std::vector<std::string> differ;
  for (const auto& [field, digest] : key.field_digests) {
    auto it = logged_digests.find(field);
    if (it == logged_digests.end() || it->second != digest) differ.push_back(field);
    if (it != logged_digests.end()) logged_digests.erase(it);
  }
  for (const auto& [field, digest] : logged_digests) differ.push_back(field);
  std::string what = "different content";
  if (!differ.empty()) {
    what += ": " + JoinFields(differ) + (differ.size() == 1 ? " differs" : " differ");
  }
  return InvalidArgumentError(first + " with " + what +
                              "; use a new request_id for a different request")
      .set_reason(reason::kRequestIdReused);
}

std::string FieldDigestsJson(const RequestKey& key) {
  JsonObject fields;
  for (const auto& [field, digest] : key.field_digests) fields.Add(field, digest);
  return fields.str();
}

// --- refusals ----------------------------------------------------------------

Status AddPointsReusedIdError(const std::string& cell, int64_t session,
                              const std::string& request_id) {
  return InvalidArgumentError("request_id '" + request_id + "' was already used in " +
                              SessionName(cell, session) +
                              " for a different batch of points; use a new request_id")
      .set_reason(reason::kRequestIdReused);
}

Status SessionClosedForPointsError(const std::string& cell, int64_t session) {
  return FailedPreconditionError(SessionName(cell, session) + " is closed; open a new session")
      .set_reason(reason::kSessionClosed);
}

Status SessionFullError(const std::string& cell, int64_t session, int64_t point_count,
                        size_t adding) {
  return Status(StatusCode::kResourceExhausted,
                SessionName(cell, session) + " holds " + std::to_string(point_count) +
                    " points; adding " + std::to_string(adding) + " would pass the limit of " +
                    std::to_string(kMaxPointsPerSession) +
                    " points per session; open a new session")
      .set_reason(reason::kSessionFull);
}

Status SessionAlreadyClosedError(const std::string& cell, int64_t session) {
  return FailedPreconditionError(SessionName(cell, session) + " is already closed");
}

Status PointAlreadyExcludedError(const std::string& cell, int64_t session, int64_t point) {
  return Status(StatusCode::kAlreadyExists,
                PointName(cell, session, point) + " is already excluded");
}

Status PointNotInSessionError(const std::string& cell, int64_t session, int64_t point) {
  return FailedPreconditionError(PointName(cell, session, point) +
                                 " does not exist; a calibration must name points of its session");
}

Status NoActiveCalibrationError(const std::string& cell) {
  return Status(StatusCode::kNotFound, CellName(cell) + " has no active calibration yet");
}

Status NothingActiveAtError(const std::string& cell, int64_t at_time_us) {
  return NotFoundError("no calibration of " + CellName(cell) + " was active at " +
                       std::to_string(at_time_us) + " us (before its first activation)");
}

Status RejectedCannotBeActivatedError(const std::string& cell, int64_t version) {
  return FailedPreconditionError(CalibrationName(cell, version) +
                                 " was rejected and cannot be activated");
}

Status AlreadyActiveError(const std::string& cell, int64_t version) {
  return AlreadyExistsError(CalibrationName(cell, version) + " is already the active calibration");
}

Status AlreadyRejectedError(const std::string& cell, int64_t version) {
  return Status(StatusCode::kAlreadyExists,
                CalibrationName(cell, version) + " is already rejected");
}

Status ActiveCannotBeRejectedError(const std::string& cell, int64_t version) {
  return FailedPreconditionError(CalibrationName(cell, version) +
                                 " is the active calibration; activate another version first");
}

Status ActivationNotFoundError(const std::string& cell, int64_t seq) {
  return NotFoundError("activation event " + std::to_string(seq) + " of " + CellName(cell) +
                       " does not exist");
}

StatusOr<int> EffectiveActivationLimit(int limit) {
  if (limit < 0) return InvalidArgumentError("limit must not be negative");
  if (limit == 0 || limit > kDefaultActivationLimit) return kDefaultActivationLimit;
  return limit;
}

}  // namespace handclasp::db::internal
