// Flags shared by every subcommand of `handclasp`. They are defined on the
// top-level CLI::App and every subcommand is created with fallthrough, so
// they are accepted before or after the subcommand name:
//   handclasp --format json solve ...   ==   handclasp solve ... --format json
#pragma once

#include <CLI/CLI.hpp>
#include <cstdlib>
#include <string>
#include <vector>

#include "client/lib/server_list.h"

namespace handclasp::cli {

struct GlobalOptions {
  // host:port of handclaspd, or several separated by commas (calls are
  // spread over them and fail over, client/lib/client.h); $HANDCLASP_SERVER
  // when set. Checked once parsing is done (CheckServerOption).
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

// The error of a wrong --server (or $HANDCLASP_SERVER) value, naming the
// flag: "--server \"a:1,,b:2\": address 2 of 3 is empty"; "" when fine.
inline std::string ServerOptionError(const std::string& value, bool from_env) {
  std::vector<std::string> addresses;
  const Status status = client::ParseServerList(value, &addresses);
  if (status.ok()) return {};
  return std::string(from_env ? "--server (from $HANDCLASP_SERVER)" : "--server") + " \"" + value +
         "\": " + status.message();
}

// Adds --server, --format, --timeout, --ca, --cert, --key, --token and
// --spool to `app` (the top-level app).
inline void AddGlobalOptions(CLI::App& app, GlobalOptions& options) {
  CLI::Option* server =
      app.add_option("--server", options.server,
                     "handclaspd address host:port, or several: host1:port,host2:port (calls go "
                     "round-robin and fail over; env HANDCLASP_SERVER)")
          ->capture_default_str();
  // Here rather than as a check of the option, so that the value from the
  // environment is checked too; the error is a parse error (exit 2).
  app.parse_complete_callback([server, &options] {
    const std::string error = ServerOptionError(options.server, server->count() == 0);
    if (!error.empty()) throw CLI::ValidationError(error);
  });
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
