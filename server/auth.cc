#include "server/auth.h"

#include <openssl/crypto.h>

#include <algorithm>
#include <cctype>
#include <fstream>
#include <sstream>

#include "core/error_reason.h"
#include "core/resource_names.h"
#include "server/sha256.h"
#include "server/status_map.h"

namespace handclasp::server {
namespace {

constexpr size_t kHashHexSize = 64;
constexpr size_t kMaxTokenSize = 4096;
constexpr size_t kMaxNameSize = 128;

bool IsLowerHex(std::string_view s) {
  return std::all_of(s.begin(), s.end(),
                     [](char c) { return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'); });
}

std::vector<std::string> Split(std::string_view text, char sep) {
  std::vector<std::string> out;
  size_t start = 0;
  while (start <= text.size()) {
    const size_t end = std::min(text.find(sep, start), text.size());
    out.emplace_back(text.substr(start, end - start));
    start = end + 1;
  }
  return out;
}

bool StartsWith(std::string_view s, std::string_view prefix) {
  return s.substr(0, prefix.size()) == prefix;
}

// What each role may do, per method.
enum Access : unsigned {
  kCellPc = 1u << 0,
  kEngineer = 1u << 1,
  kJob = 1u << 2,
  kAdmin = 1u << 3,
};

struct MethodRule {
  std::string_view method;
  unsigned roles;
};

// A job reads too: `handclasp recalibrate` compares its solve with the active
// calibration before it activates, and rejects a solve far off its limits.
constexpr unsigned kRead = kCellPc | kEngineer | kJob | kAdmin;
constexpr MethodRule kRules[] = {
    {"CreateCell", kAdmin},
    {"GetCell", kRead},
    {"ListCells", kEngineer | kJob | kAdmin},  // spans cells: not for a cell PC
    {"CreateSession", kCellPc | kAdmin},
    {"GetSession", kRead},
    {"ListSessions", kRead},
    {"CloseSession", kCellPc | kEngineer | kAdmin},
    {"AddPoints", kCellPc | kAdmin},
    {"ListPoints", kRead},
    {"ExcludePoint", kEngineer | kAdmin},
    {"SolveSession", kEngineer | kJob | kAdmin},
    {"ListCalibrations", kRead},
    {"GetCalibration", kRead},
    {"ActivateCalibration", kEngineer | kJob | kAdmin},
    {"RejectCalibration", kEngineer | kJob | kAdmin},
    {"CompareCalibrations", kRead},
    {"WatchCalibrations", kRead},
    {"ListAuditEvents", kRead},
};

unsigned BitOf(Role role) {
  switch (role) {
    case Role::kCellPc:
      return kCellPc;
    case Role::kEngineer:
      return kEngineer;
    case Role::kJob:
      return kJob;
    case Role::kAdmin:
      return kAdmin;
  }
  return 0;
}

}  // namespace

const char* RoleName(Role role) {
  switch (role) {
    case Role::kCellPc:
      return "cell-pc";
    case Role::kEngineer:
      return "engineer";
    case Role::kJob:
      return "job";
    case Role::kAdmin:
      return "admin";
  }
  return "?";
}

std::optional<Role> ParseRole(std::string_view text) {
  for (Role role : {Role::kCellPc, Role::kEngineer, Role::kJob, Role::kAdmin}) {
    if (text == RoleName(role)) return role;
  }
  return std::nullopt;
}

std::optional<TokenStore> TokenStore::Parse(std::string_view text, std::string* error) {
  Entries entries;
  int line_no = 0;
  for (std::string line : Split(text, '\n')) {
    ++line_no;
    const std::string where = "line " + std::to_string(line_no) + ": ";
    if (const size_t hash = line.find('#'); hash != std::string::npos) line.resize(hash);
    std::istringstream words(line);
    std::vector<std::string> fields;
    for (std::string w; words >> w;) fields.push_back(w);
    if (fields.empty()) continue;
    if (fields.size() < 2) {
      *error = where + "expected '<sha256-hex> <role> [cells=a,b] [name=NAME]'";
      return std::nullopt;
    }
    TokenEntry entry;
    entry.sha256_hex = fields[0];
    if (entry.sha256_hex.size() != kHashHexSize || !IsLowerHex(entry.sha256_hex)) {
      *error = where +
               "the first field must be the SHA-256 of the token, 64 lower-case hex digits "
               "(handclaspd hash-token < token.txt); never the token itself";
      return std::nullopt;
    }
    const auto role = ParseRole(fields[1]);
    if (!role) {
      *error = where + "unknown role '" + fields[1].substr(0, 32) +
               "' (cell-pc, engineer, job or admin)";
      return std::nullopt;
    }
    entry.principal.role = *role;
    bool has_cells = false;
    for (size_t i = 2; i < fields.size(); ++i) {
      const std::string& f = fields[i];
      if (StartsWith(f, "cells=")) {
        has_cells = true;
        for (const std::string& cell : Split(std::string_view(f).substr(6), ',')) {
          if (!IsValidCellId(cell)) {
            *error = where + "bad cell id '" + cell.substr(0, 64) + "' in cells=";
            return std::nullopt;
          }
          entry.principal.cells.push_back(cell);
        }
      } else if (StartsWith(f, "name=")) {
        entry.principal.name = f.substr(5);
        if (entry.principal.name.empty() || entry.principal.name.size() > kMaxNameSize) {
          *error = where + "name= must have 1-" + std::to_string(kMaxNameSize) + " characters";
          return std::nullopt;
        }
      } else {
        *error = where + "unknown field '" + f.substr(0, 32) + "' (cells=..., name=...)";
        return std::nullopt;
      }
    }
    if (*role == Role::kCellPc && !has_cells) {
      *error = where + "a cell-pc token needs cells=CELL[,CELL...]";
      return std::nullopt;
    }
    if (*role != Role::kCellPc && has_cells) {
      *error = where + "cells= is only for cell-pc tokens";
      return std::nullopt;
    }
    if (entry.principal.name.empty()) {
      entry.principal.name = "token-" + entry.sha256_hex.substr(0, 8);
    }
    for (const TokenEntry& other : entries) {
      if (other.sha256_hex == entry.sha256_hex) {
        *error = where + "the same token hash appears twice";
        return std::nullopt;
      }
    }
    entries.push_back(std::move(entry));
  }
  TokenStore store;
  store.entries_ = std::make_shared<const Entries>(std::move(entries));
  return store;
}

std::optional<TokenStore> TokenStore::Load(const std::string& path, std::string* error) {
  std::ifstream in(path);
  if (!in) {
    *error = "cannot read the tokens file " + path;
    return std::nullopt;
  }
  std::stringstream ss;
  ss << in.rdbuf();
  auto store = Parse(ss.str(), error);
  if (!store) *error = path + ": " + *error;
  return store;
}

std::shared_ptr<const TokenStore::Entries> TokenStore::Current() const {
  return std::atomic_load(&entries_);
}

size_t TokenStore::size() const { return Current()->size(); }

std::vector<TokenEntry> TokenStore::entries() const { return *Current(); }

void TokenStore::Replace(TokenStore&& other) {
  retired_.push_back(Current());
  std::atomic_store(&entries_, other.Current());
}

const Principal* TokenStore::Find(std::string_view token) const {
  const TokenEntry* entry = FindEntry(token);
  return entry != nullptr ? &entry->principal : nullptr;
}

const TokenEntry* TokenStore::FindEntry(std::string_view token) const {
  if (token.empty() || token.size() > kMaxTokenSize) return nullptr;
  const std::string hash = Sha256Hex(token);
  const TokenEntry* found = nullptr;
  // Every entry is compared (no early exit), each in constant time. The
  // entries outlive the call: Replace() retires them, never frees them.
  const std::shared_ptr<const Entries> entries = Current();
  for (const TokenEntry& entry : *entries) {
    if (CRYPTO_memcmp(entry.sha256_hex.data(), hash.data(), kHashHexSize) == 0) {
      found = &entry;
    }
  }
  return found;
}

grpc::Status Authorize(const Principal& principal, std::string_view method,
                       const std::vector<std::string>& cells) {
  const MethodRule* rule = nullptr;
  for (const MethodRule& r : kRules) {
    if (r.method == method) rule = &r;
  }
  const std::string who = "token '" + principal.name + "' (role " + RoleName(principal.role) + ")";
  if (rule == nullptr || (rule->roles & BitOf(principal.role)) == 0) {
    return GrpcError(grpc::StatusCode::PERMISSION_DENIED,
                     who + " may not call " + std::string(method), reason::kPermissionDenied);
  }
  if (principal.role == Role::kCellPc) {
    if (cells.empty()) {
      return GrpcError(grpc::StatusCode::PERMISSION_DENIED, who + " may only act on its own cells",
                       reason::kPermissionDenied);
    }
    for (const std::string& cell : cells) {
      const bool own = !cell.empty() && std::find(principal.cells.begin(), principal.cells.end(),
                                                  cell) != principal.cells.end();
      if (!own) {
        return GrpcError(grpc::StatusCode::PERMISSION_DENIED,
                         who + " may not act on cell '" + cell.substr(0, 64) + "'",
                         reason::kPermissionDenied);
      }
    }
  }
  return grpc::Status::OK;
}

grpc::Status Authenticate(const TokenStore& tokens, const grpc::ServerContextBase& context,
                          const TokenEntry** out) {
  const auto& md = context.client_metadata();
  const auto it = md.find("authorization");
  if (it == md.end()) {
    return GrpcError(grpc::StatusCode::UNAUTHENTICATED,
                     "this server requires a token: 'authorization: Bearer <token>' "
                     "(handclasp --token or $HANDCLASP_TOKEN)",
                     reason::kUnauthenticated);
  }
  const std::string_view value(it->second.data(), it->second.size());
  constexpr std::string_view kBearer = "Bearer ";
  const TokenEntry* entry =
      StartsWith(value, kBearer) ? tokens.FindEntry(value.substr(kBearer.size())) : nullptr;
  if (entry == nullptr) {
    return GrpcError(grpc::StatusCode::UNAUTHENTICATED, "the token is not valid",
                     reason::kUnauthenticated);
  }
  *out = entry;
  return grpc::Status::OK;
}

grpc::Status Authenticate(const TokenStore& tokens, const grpc::ServerContextBase& context,
                          const Principal** out) {
  const TokenEntry* entry = nullptr;
  grpc::Status status = Authenticate(tokens, context, &entry);
  if (status.ok()) *out = &entry->principal;
  return status;
}

std::string CellOfResource(std::string_view resource) {
  constexpr std::string_view kCells = "cells/";
  if (!StartsWith(resource, kCells)) {
    return IsValidCellId(resource) ? std::string(resource) : std::string();
  }
  const std::string_view rest = resource.substr(kCells.size());
  const std::string_view cell = rest.substr(0, rest.find('/'));
  return IsValidCellId(cell) ? std::string(cell) : std::string();
}

bool IsLoopbackAddress(const std::string& listen) {
  if (StartsWith(listen, "unix:") || StartsWith(listen, "unix-abstract:")) return true;
  std::string host = listen;
  if (StartsWith(host, "ipv4:")) host = host.substr(5);
  if (StartsWith(host, "ipv6:")) host = host.substr(5);
  const size_t colon = host.rfind(':');
  if (colon != std::string::npos) host = host.substr(0, colon);
  if (host == "localhost" || host == "[::1]") return true;
  // 127.0.0.0/8 in dotted-quad form.
  const std::vector<std::string> parts = Split(host, '.');
  if (parts.size() != 4 || parts[0] != "127") return false;
  for (const std::string& p : parts) {
    if (p.empty() || p.size() > 3 ||
        !std::all_of(p.begin(), p.end(), [](char c) { return std::isdigit(c) != 0; }) ||
        std::stoi(p) > 255) {
      return false;
    }
  }
  return true;
}

}  // namespace handclasp::server
