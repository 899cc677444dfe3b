// The list of handclaspd addresses a client talks to: "HOST:PORT" or several
// separated by commas ("plant-a:50051,plant-b:50051"). Header-only (it needs
// nothing but core/status.h), so that the CLI checks --server also in a build
// without the service.
//
// Each address is HOST:PORT: HOST a name or IPv4 address ([A-Za-z0-9._-]),
// or an IPv6 address in brackets ("[::1]:50051"); PORT 1..65535. Spaces
// around an address are ignored. An empty address ("a:1,,b:2"), a missing or
// bad port and an address given twice are errors. A target that starts with a
// gRPC scheme ("ipv4:", "ipv6:", "dns:", "unix:", "unix-abstract:", "vsock:",
// "xds:" or any "scheme://") is one gRPC target, passed on as it is and not
// split (gRPC's own "ipv4:a:1,b:2" keeps its meaning).
#pragma once

#include <algorithm>
#include <cctype>
#include <set>
#include <string>
#include <vector>

#include "core/status.h"

namespace handclasp::client {

namespace server_list_internal {

inline std::string Trim(const std::string& s) {
  const auto begin = s.find_first_not_of(" \t");
  if (begin == std::string::npos) return {};
  const auto end = s.find_last_not_of(" \t");
  return s.substr(begin, end - begin + 1);
}

inline bool HasGrpcScheme(const std::string& target) {
  static const char* const kSchemes[] = {
      "ipv4:", "ipv6:", "dns:", "unix:", "unix-abstract:", "vsock:", "xds:"};
  for (const char* scheme : kSchemes) {
    if (target.rfind(scheme, 0) == 0) return true;
  }
  const auto sep = target.find("://");
  return sep != std::string::npos && sep > 0 &&
         std::all_of(target.begin(), target.begin() + static_cast<std::ptrdiff_t>(sep),
                     [](unsigned char c) { return std::isalnum(c) != 0 || c == '+' || c == '-'; });
}

// One HOST:PORT; "" when fine (`normal`: the lowercase host and the port as
// a number, for the duplicate check), else what is wrong with it.
inline std::string CheckAddress(const std::string& address, std::string* normal) {
  std::string host;
  std::string port;
  if (!address.empty() && address.front() == '[') {
    const auto close = address.find(']');
    if (close == std::string::npos) return "\"" + address + "\" has no closing ']'";
    host = address.substr(0, close + 1);
    if (close + 1 == address.size()) return "\"" + address + "\" has no port (HOST:PORT)";
    if (address[close + 1] != ':') return "\"" + address + "\": expected ':' after ']'";
    port = address.substr(close + 2);
    if (host.size() < 3 ||
        host.find_first_not_of("0123456789abcdefABCDEF:.", 1) != host.size() - 1) {
      return "\"" + address + "\": " + host + " is not an IPv6 address";
    }
  } else {
    const auto colon = address.rfind(':');
    if (colon == std::string::npos) return "\"" + address + "\" has no port (HOST:PORT)";
    host = address.substr(0, colon);
    port = address.substr(colon + 1);
    if (host.empty()) return "\"" + address + "\" has no host (HOST:PORT)";
    if (host.find(':') != std::string::npos) {
      return "\"" + address + "\": an IPv6 address needs brackets, e.g. [::1]:50051";
    }
    for (const unsigned char c : host) {
      if (std::isalnum(c) == 0 && c != '.' && c != '-' && c != '_') {
        return "\"" + address + "\": the host has a character a host name cannot have";
      }
    }
  }
  const bool digits =
      !port.empty() && port.size() <= 5 &&
      std::all_of(port.begin(), port.end(), [](unsigned char c) { return std::isdigit(c) != 0; });
  const int port_number = digits ? std::stoi(port) : 0;
  if (!digits || port_number < 1 || port_number > 65535) {
    return "\"" + address + "\": bad port \"" + port + "\" (1..65535)";
  }
  std::string lower = host;
  std::transform(lower.begin(), lower.end(), lower.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  *normal = lower + ":" + std::to_string(port_number);
  return {};
}

}  // namespace server_list_internal

// Checks `addresses` (already split) and stores them, trimmed, in `out`.
// INVALID_ARGUMENT naming the address (and its position in a list) when one
// is wrong; the message does not name the flag, callers prefix it.
inline Status CheckServerList(const std::vector<std::string>& addresses,
                              std::vector<std::string>* out) {
  namespace in = server_list_internal;
  out->clear();
  if (addresses.empty()) return InvalidArgumentError("no server address given");
  std::set<std::string> seen;
  for (size_t i = 0; i < addresses.size(); ++i) {
    const std::string address = in::Trim(addresses[i]);
    const std::string label = addresses.size() > 1 ? "address " + std::to_string(i + 1) + " of " +
                                                         std::to_string(addresses.size())
                                                   : std::string("the address");
    if (address.empty()) return InvalidArgumentError(label + " is empty");
    const std::string where = addresses.size() > 1 ? label + ": " : std::string();
    std::string normal = address;
    if (!in::HasGrpcScheme(address)) {
      if (std::string error = in::CheckAddress(address, &normal); !error.empty()) {
        return InvalidArgumentError(where + error);
      }
    }
    if (!seen.insert(normal).second) {
      return InvalidArgumentError(where + "\"" + address + "\" is given twice");
    }
    out->push_back(address);
  }
  return OkStatus();
}

// Splits "HOST:PORT[,HOST:PORT...]" at the commas (a target with a gRPC
// scheme stays whole) and checks it like CheckServerList.
inline Status ParseServerList(const std::string& text, std::vector<std::string>* out) {
  const std::string trimmed = server_list_internal::Trim(text);
  if (server_list_internal::HasGrpcScheme(trimmed)) return CheckServerList({trimmed}, out);
  std::vector<std::string> parts;
  size_t begin = 0;
  while (true) {
    const auto comma = text.find(',', begin);
    parts.push_back(
        text.substr(begin, comma == std::string::npos ? std::string::npos : comma - begin));
    if (comma == std::string::npos) break;
    begin = comma + 1;
  }
  return CheckServerList(parts, out);
}

}  // namespace handclasp::client
