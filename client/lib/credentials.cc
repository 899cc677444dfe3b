#include "client/lib/credentials.h"

#include <fstream>
#include <sstream>

namespace handclasp::client {
namespace {

bool ReadWholeFile(const std::string& path, std::string* out) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return false;
  std::stringstream ss;
  ss << in.rdbuf();
  *out = ss.str();
  return true;
}

}  // namespace

std::shared_ptr<grpc::ChannelCredentials> MakeChannelCredentials(const TlsOptions& tls,
                                                                 std::string* error) {
  if (!tls.enabled()) return grpc::InsecureChannelCredentials();
  if (tls.cert_file.empty() != tls.key_file.empty()) {
    *error = "a client certificate needs both --cert and --key";
    return nullptr;
  }
  grpc::SslCredentialsOptions ssl;
  const struct {
    const std::string& path;
    std::string* out;
    const char* flag;
  } files[] = {{tls.ca_file, &ssl.pem_root_certs, "--ca"},
               {tls.cert_file, &ssl.pem_cert_chain, "--cert"},
               {tls.key_file, &ssl.pem_private_key, "--key"}};
  for (const auto& f : files) {
    if (!f.path.empty() && !ReadWholeFile(f.path, f.out)) {
      *error = std::string("cannot read ") + f.flag + " " + f.path;
      return nullptr;
    }
  }
  return grpc::SslCredentials(ssl);
}

}  // namespace handclasp::client
