// Channel credentials of the handclasp client: plaintext or TLS, with an
// optional client certificate (mutual TLS). The CLI's --ca, --cert, --key.
#pragma once

#include <grpcpp/grpcpp.h>

#include <memory>
#include <string>

namespace handclasp::client {

struct TlsOptions {
  std::string ca_file;    // PEM CA bundle to verify the server; "" = system roots
  std::string cert_file;  // PEM client certificate (mutual TLS), with key_file
  std::string key_file;
  // TLS is used when any file is given (a CA alone: server-only TLS).
  bool enabled() const { return !ca_file.empty() || !cert_file.empty() || !key_file.empty(); }
};

// Plaintext credentials when !tls.enabled(); otherwise TLS ones. Null with
// *error set when a file cannot be read or only one of cert/key is given.
std::shared_ptr<grpc::ChannelCredentials> MakeChannelCredentials(const TlsOptions& tls,
                                                                 std::string* error);

}  // namespace handclasp::client
