// handclaspd's configuration file (--config FILE, the package's
// /etc/handclasp/handclaspd.toml) and its reload on SIGHUP.
//
// The file sets handclaspd's command-line flags, one `key = value` a line,
// each key a flag's name without the leading "--":
//
//   # comment
//   listen = "127.0.0.1:50051"
//   db = "/var/lib/handclasp/handclasp.db"
//   max-threads = 256
//   allow-insecure = false
//
// It is the part of TOML that flat settings need: bare keys, basic ("...")
// and literal ('...') strings, integers, floats, true/false, comments. TOML
// tables, arrays and multi-line strings are refused, as are duplicate keys.
// CLI11 reads TOML itself, but its errors name neither the line nor, for a
// bad value, the file; this reader knows both, so that every error says
// "FILE:LINE: key 'KEY': ...".
//
// Flags given on the command line win over the file. A key that is no flag,
// a flag given a value that is not true/false, or a value the flag's own
// checks refuse is an error at start (exit 2). There is no implicit default
// file: a program started from a source tree (tests, deploy/run.sh) never
// picks up an installed /etc/handclasp/handclaspd.toml; the systemd unit
// passes --config.
#pragma once

#include <CLI/CLI.hpp>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <vector>

#include "core/status.h"

namespace handclasp::server {

class TokenStore;  // server/auth.h

struct ConfigEntry {
  enum class Kind { kString, kNumber, kBool };
  std::string key;
  std::string value;  // strings unquoted and unescaped; numbers as written
  Kind kind = Kind::kString;
  int line = 0;  // 1-based
};

struct ConfigFile {
  std::string path;
  std::vector<ConfigEntry> entries;  // in file order, keys unique
  const ConfigEntry* Find(std::string_view key) const;
};

// Parses the text of a config file; `path` only names it in messages.
// INVALID_ARGUMENT "PATH:LINE: ..." on the first error.
StatusOr<ConfigFile> ParseConfig(std::string_view text, const std::string& path);
// Reads and parses PATH (at most 1 MiB). NOT_FOUND / INVALID_ARGUMENT.
StatusOr<ConfigFile> ReadConfigFile(const std::string& path);

// The settings SIGHUP changes without a restart.
struct ReloadableSettings {
  std::string log_level;
  std::string tokens_path;  // "" = no authentication
};

// The command line and the config file of one handclaspd run.
class DaemonConfig {
 public:
  // Adds --config FILE to `app`, parses `argv`, then the file: each entry is
  // checked against `app`'s options (unknown key, true/false for flags, the
  // option's own checks) and, unless the command line gave that flag, passed
  // to `app` as if it had been given first on the command line. Returns the
  // exit code when the program must stop (0 after --help; CLI11's code for
  // a bad command line; 2 for a bad config file or flags that do not fit
  // with it, the message printed on stderr), nullopt to go on. `app` must
  // outlive the DaemonConfig.
  std::optional<int> Parse(CLI::App& app, int argc, const char* const* argv);

  // "" without --config.
  const std::string& path() const { return path_; }
  // Keys the file sets that the command line overrode (for the start log).
  const std::vector<std::string>& overridden() const { return overridden_; }
  // "config FILE: N setting(s); overridden by flags: a, b" for the start log.
  std::string Summary() const;

  // SIGHUP: re-reads the file and checks it as at start. Returns the new
  // log level and tokens path (the file's, unless the command line set them;
  // a key removed from the file goes back to the flag's default; without a
  // file, `current`), or the error (file:line: key). `notes` gets what the
  // reload does not apply: keys whose value changed since the start (they
  // need a restart) and file values hidden by command-line flags.
  StatusOr<ReloadableSettings> Reload(const ReloadableSettings& current,
                                      std::vector<std::string>* notes) const;

 private:
  // The option a key names, or INVALID_ARGUMENT "PATH:LINE: unknown key".
  StatusOr<CLI::Option*> OptionOf(const ConfigFile& file, const ConfigEntry& entry) const;
  std::string KnownKeys() const;

  CLI::App* app_ = nullptr;
  std::string path_;
  ConfigFile started_;                       // the file as read at start
  std::set<std::string> command_line_keys_;  // flags the command line gave
  std::vector<std::string> overridden_;
};

// Applies a SIGHUP: config.Reload(), then the log level and the tokens file
// (re-read even when its path is unchanged: its content may have changed).
// Logs every change and every note; on any error logs it and keeps all the
// old values. `tokens` is null when the server runs without authentication,
// which a reload cannot switch on or off. Returns whether it applied.
bool ApplyReload(const DaemonConfig& config, ReloadableSettings* current, TokenStore* tokens);

}  // namespace handclasp::server
