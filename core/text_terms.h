// Rewriting the names a message uses: the core words its messages for the
// CLI (flags), the server for the API (request fields), and each front end
// translates the other's terms with a table of its own (server/status_map.h
// InApiTerms, client/cli/service_status.h InCliTerms).
#pragma once

#include <cstddef>
#include <string>
#include <string_view>
#include <utility>

namespace handclasp {

using TermPair = std::pair<std::string_view, std::string_view>;

// `text` with every occurrence of a table's first member replaced by its
// second, scanning left to right; at one position the first matching entry
// wins, so list longer terms before their prefixes.
template <size_t N>
std::string ReplaceTerms(const std::string& text, const TermPair (&table)[N]) {
  std::string out;
  out.reserve(text.size() + 32);
  for (size_t i = 0; i < text.size();) {
    bool replaced = false;
    for (const auto& [from, to] : table) {
      if (text.compare(i, from.size(), from) == 0) {
        out.append(to);
        i += from.size();
        replaced = true;
        break;
      }
    }
    if (!replaced) out += text[i++];
  }
  return out;
}

}  // namespace handclasp
