// Flags shared by every subcommand of `handclasp`. They are defined on the
// top-level CLI::App and every subcommand is created with fallthrough, so
// they are accepted before or after the subcommand name:
//   handclasp --format json solve ...   ==   handclasp solve ... --format json
#pragma once

#include <CLI/CLI.hpp>
#include <cstdlib>
#include <string>

namespace handclasp::cli {

struct GlobalOptions {
  // host:port of handclaspd; $HANDCLASP_SERVER when set.
  std::string server = DefaultServer();
  std::string format = "table";  // "table" | "json"
  double timeout_s = 10;         // deadline of each server call
  // TLS (client/lib/credentials.h): CA to verify the server; client cert + key.
  std::string ca, cert, key;
  // Bearer token; $HANDCLASP_TOKEN when set (keeps it out of `ps`).
  std::string token = EnvOr("HANDCLASP_TOKEN");
  // Spool folder for pushes the server cannot take now (spool.h);
  // $HANDCLASP_SPOOL when set, "" = no spool.
  std::string spool = DefaultSpool();

  bool json() const { return format == "json"; }

  static std::string EnvOr(const char* name) {
    const char* env = std::getenv(name);
    return env != nullptr ? env : "";
  }

  static std::string DefaultServer() {
    const char* env = std::getenv("HANDCLASP_SERVER");
    return env != nullptr && *env != '\0' ? env : "127.0.0.1:50051";
  }
  static std::string DefaultSpool() { return EnvOr("HANDCLASP_SPOOL"); }
};

// Adds --server, --format, --timeout, --ca, --cert, --key, --token and
// --spool to `app` (the top-level app).
inline void AddGlobalOptions(CLI::App& app, GlobalOptions& options) {
  app.add_option("--server", options.server, "handclaspd address host:port (env HANDCLASP_SERVER)")
      ->capture_default_str();
  app.add_option("--format", options.format, "output format")
      ->check(CLI::IsMember({"table", "json"}))
      ->capture_default_str();
  app.add_option("--timeout", options.timeout_s, "deadline of each server call, seconds")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--ca", options.ca, "PEM CA bundle to verify handclaspd's TLS certificate")
      ->check(CLI::ExistingFile);
  app.add_option("--cert", options.cert, "PEM client certificate (mutual TLS), with --key")
      ->check(CLI::ExistingFile);
  app.add_option("--key", options.key, "PEM private key of --cert")->check(CLI::ExistingFile);
  app.add_option("--token", options.token, "bearer token (prefer env HANDCLASP_TOKEN)");
  app.add_option("--spool", options.spool,
                 "keep pushes the server cannot take now in this folder and send them later "
                 "(env HANDCLASP_SPOOL)");
}

}  // namespace handclasp::cli
