#include "server/token_limits.h"

#include <algorithm>
#include <utility>

namespace handclasp::server {

TokenLimits::TokenLimits(int max_calls_per_token, int max_watches_per_token)
    : max_calls_(std::max(1, max_calls_per_token)),
      max_watches_(std::max(1, max_watches_per_token)) {}

TokenLimits::Slot& TokenLimits::Slot::operator=(Slot&& other) noexcept {
  if (this != &other) {
    Release();
    owner_ = std::exchange(other.owner_, nullptr);
    key_ = std::move(other.key_);
    kind_ = other.kind_;
  }
  return *this;
}

void TokenLimits::Slot::Release() {
  if (owner_ == nullptr) return;
  std::exchange(owner_, nullptr)->Give(kind_, key_);
}

bool TokenLimits::TryTake(Kind kind, const std::string& key, Slot* slot) {
  slot->Release();
  {
    std::lock_guard<std::mutex> lock(mutex_);
    Counts& counts = held_[key];
    int& held = kind == Kind::kCall ? counts.calls : counts.watches;
    const int limit = kind == Kind::kCall ? max_calls_ : max_watches_;
    if (held >= limit) {
      if (counts.calls == 0 && counts.watches == 0) held_.erase(key);
      return false;
    }
    ++held;
  }
  slot->owner_ = this;
  slot->key_ = key;
  slot->kind_ = kind;
  return true;
}

void TokenLimits::Give(Kind kind, const std::string& key) {
  std::lock_guard<std::mutex> lock(mutex_);
  const auto it = held_.find(key);
  if (it == held_.end()) return;
  int& held = kind == Kind::kCall ? it->second.calls : it->second.watches;
  if (held > 0) --held;
  if (it->second.calls == 0 && it->second.watches == 0) held_.erase(it);
}

int TokenLimits::Held(Kind kind, const std::string& key) const {
  std::lock_guard<std::mutex> lock(mutex_);
  const auto it = held_.find(key);
  if (it == held_.end()) return 0;
  return kind == Kind::kCall ? it->second.calls : it->second.watches;
}

}  // namespace handclasp::server
