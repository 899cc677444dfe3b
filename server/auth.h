// Authentication and authorization of handclaspd calls by bearer tokens.
//
// The tokens file (handclaspd --tokens FILE) stores only SHA-256 hashes of
// the tokens, one token per line:
//
//   # comment
//   <64 hex digits: sha256 of the token> <role> [cells=c1,c2] [name=NAME]
//
// Roles: cell-pc (needs cells=: open sessions, add points, close sessions and
// read, on its own cells only), engineer (read everything, solve, activate,
// reject, exclude points, close sessions), job (solve, activate, reject and read), admin
// (everything, including creating cells). NAME (default "token-" + the first
// 8 hex digits of the hash) is recorded as the actor of every change.
// `handclaspd hash-token` prints the hash of a token read from stdin.
//
// Calls carry "authorization: Bearer <token>". No token or an unknown one:
// UNAUTHENTICATED (reason UNAUTHENTICATED); a known token outside its role or
// cells: PERMISSION_DENIED (reason PERMISSION_DENIED). Tokens are hashed and
// then compared in constant time against every entry; neither tokens nor
// hashes are logged. handclaspd authenticates from the metadata alone, before
// the request is decoded (call_gate.h); authorization needs the request's
// cells and runs after the decode (handler.h).
#pragma once

#include <grpcpp/grpcpp.h>

#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace handclasp::server {

enum class Role { kCellPc, kEngineer, kJob, kAdmin };

const char* RoleName(Role role);
std::optional<Role> ParseRole(std::string_view text);

struct Principal {
  std::string name;
  Role role = Role::kAdmin;
  std::vector<std::string> cells;  // cell-pc only: the cells it may use
};

struct TokenEntry {
  std::string sha256_hex;  // 64 lower-case hex digits
  Principal principal;
};

class TokenStore {
 public:
  // Parses a tokens file's text. Error: empty result with *error set
  // ("line 3: ...").
  static std::optional<TokenStore> Parse(std::string_view text, std::string* error);
  static std::optional<TokenStore> Load(const std::string& path, std::string* error);

  // The principal of `token`, or nullptr. Constant time in the token's
  // content (every entry is compared, with CRYPTO_memcmp). Thread-safe, also
  // against Replace().
  const Principal* Find(std::string_view token) const;
  // The same, with the entry's hash (which keys the per-token limits,
  // token_limits.h, so that a token keeps its count across a reload).
  const TokenEntry* FindEntry(std::string_view token) const;
  size_t size() const;
  // A copy of the entries, in file order (handclaspd's reload log compares
  // them; it never logs the hashes).
  std::vector<TokenEntry> entries() const;

  // Serves the entries of `other` from now on (handclaspd re-reads its tokens
  // file on SIGHUP), while calls run. Calls that authenticated earlier keep
  // their Principal: every earlier set of entries stays allocated for the
  // life of this store (a reload adds one tokens file's worth). Not to be
  // called from two threads at once.
  void Replace(TokenStore&& other);

 private:
  using Entries = std::vector<TokenEntry>;
  std::shared_ptr<const Entries> Current() const;

  // Read with std::atomic_load, written with std::atomic_store (Replace).
  std::shared_ptr<const Entries> entries_ = std::make_shared<const Entries>();
  std::vector<std::shared_ptr<const Entries>> retired_;  // only Replace touches it
};

// Whether `principal` may call `method` (the gRPC method's short name) on
// `cells` (the cells its request names; "" for a name that does not parse).
// OK or PERMISSION_DENIED (reason PERMISSION_DENIED). Unknown methods are
// denied.
grpc::Status Authorize(const Principal& principal, std::string_view method,
                       const std::vector<std::string>& cells);

// Authenticates the call from its "authorization" metadata (only the
// metadata: it runs before the request is decoded). OK and *out set, or
// UNAUTHENTICATED with reason UNAUTHENTICATED.
grpc::Status Authenticate(const TokenStore& tokens, const grpc::ServerContextBase& context,
                          const TokenEntry** out);
grpc::Status Authenticate(const TokenStore& tokens, const grpc::ServerContextBase& context,
                          const Principal** out);

// The cell of a resource name "cells/{cell}[/...]" (or a bare cell id for
// CreateCell); "" when there is none.
std::string CellOfResource(std::string_view resource);

// True for addresses only reachable from this machine: 127.0.0.0/8,
// localhost, [::1], unix: sockets.
bool IsLoopbackAddress(const std::string& listen);

}  // namespace handclasp::server
