// SHA-256 of a byte string as 64 lower-case hex digits (OpenSSL libcrypto).
#pragma once

#include <string>
#include <string_view>

namespace handclasp::server {

std::string Sha256Hex(std::string_view data);

}  // namespace handclasp::server
