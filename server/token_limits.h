// Per-token limits (handclaspd --max-calls-per-token, --max-watches-per-token):
// how many calls in flight and how many WatchCalibrations streams one token
// may hold at once. --max-threads bounds the server as a whole; without a
// share per token, one client (a cell PC in a retry loop, a script opening a
// watch per cell) could take every thread and starve all the others, which
// would then see the server-wide RESOURCE_EXHAUSTED without having done
// anything wrong. Counted per token hash, so that a token kept across a
// SIGHUP reload keeps its count.
#pragma once

#include <mutex>
#include <string>
#include <unordered_map>

namespace handclasp::server {

class TokenLimits {
 public:
  enum class Kind { kCall, kWatch };

  // Limits >= 1.
  TokenLimits(int max_calls_per_token, int max_watches_per_token);
  TokenLimits(const TokenLimits&) = delete;
  TokenLimits& operator=(const TokenLimits&) = delete;

  // One slot held by one call or stream; gives it back when destroyed.
  class Slot {
   public:
    Slot() = default;
    ~Slot() { Release(); }
    Slot(Slot&& other) noexcept { *this = std::move(other); }
    Slot& operator=(Slot&& other) noexcept;
    Slot(const Slot&) = delete;
    Slot& operator=(const Slot&) = delete;
    void Release();
    bool held() const { return owner_ != nullptr; }

   private:
    friend class TokenLimits;
    TokenLimits* owner_ = nullptr;
    std::string key_;
    Kind kind_ = Kind::kCall;
  };

  // Takes a slot of `kind` for the token whose hash is `key` into `*slot`
  // (which must hold none); false, taking nothing, when the token already
  // holds its limit. Thread-safe.
  bool TryTake(Kind kind, const std::string& key, Slot* slot);

  int max_calls_per_token() const { return max_calls_; }
  int max_watches_per_token() const { return max_watches_; }
  // What the token `key` holds now (for tests and logs).
  int Held(Kind kind, const std::string& key) const;

 private:
  struct Counts {
    int calls = 0;
    int watches = 0;
  };
  void Give(Kind kind, const std::string& key);

  const int max_calls_;
  const int max_watches_;
  mutable std::mutex mutex_;
  // Only tokens that hold a slot, so that the map stays as small as the
  // number of active tokens (and forgets tokens removed by a reload).
  std::unordered_map<std::string, Counts> held_;  // guarded by mutex_
};

}  // namespace handclasp::server
