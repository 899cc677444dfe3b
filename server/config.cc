#include "server/config.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>

#include "server/auth.h"

namespace handclasp::server {
namespace {

constexpr size_t kMaxConfigBytes = 1 << 20;
// What SIGHUP applies; every other key needs a restart.
constexpr const char* kLogLevelKey = "log-level";
constexpr const char* kTokensKey = "tokens";

std::string Where(const std::string& path, int line) {
  return path + ":" + std::to_string(line) + ": ";
}

// A value in messages: quoted, and cut so that a long line is not echoed.
std::string Quoted(std::string_view value) {
  constexpr size_t kMaxEcho = 80;
  std::string out(value.substr(0, kMaxEcho));
  if (value.size() > kMaxEcho) out += "...";
  return "'" + out + "'";
}

bool IsBareKeyChar(char c) {
  return std::isalnum(static_cast<unsigned char>(c)) != 0 || c == '-' || c == '_';
}

// Only spaces and an optional comment may follow a value.
bool OnlyCommentLeft(std::string_view rest) {
  const size_t first = rest.find_first_not_of(" \t");
  return first == std::string_view::npos || rest[first] == '#';
}

// The value after '=': sets *entry's value and kind, or says what is wrong.
std::optional<std::string> ParseValue(std::string_view text, ConfigEntry* entry) {
  if (text.empty()) return "a value is missing after '='";
  const char first = text.front();
  if (first == '"' || first == '\'') {
    if (text.substr(0, 3) == "\"\"\"" || text.substr(0, 3) == "'''") {
      return "multi-line strings are not supported";
    }
    std::string value;
    size_t i = 1;
    for (; i < text.size() && text[i] != first; ++i) {
      if (first == '"' && text[i] == '\\') {
        if (++i == text.size()) break;
        switch (text[i]) {
          case '"':
            value += '"';
            break;
          case '\\':
            value += '\\';
            break;
          case 't':
            value += '\t';
            break;
          default:
            return std::string("unsupported escape '\\") + text[i] +
                   "' in a string (\\\" \\\\ \\t, or use a '...' literal string)";
        }
      } else {
        value += text[i];
      }
    }
    if (i >= text.size()) return "the string has no closing quote";
    if (!OnlyCommentLeft(text.substr(i + 1))) return "unexpected text after the string";
    entry->value = std::move(value);
    entry->kind = ConfigEntry::Kind::kString;
    return std::nullopt;
  }
  if (first == '[' || first == '{') return "arrays and inline tables are not supported";
  const size_t end = std::min(text.find_first_of(" \t#"), text.size());
  const std::string_view word = text.substr(0, end);
  if (!OnlyCommentLeft(text.substr(end))) return "unexpected text after the value";
  if (word == "true" || word == "false") {
    entry->value = std::string(word);
    entry->kind = ConfigEntry::Kind::kBool;
    return std::nullopt;
  }
  // TOML's numbers: an optional sign, digits, an optional fraction and
  // exponent (TOML's '_' separators, hex and inf/nan are left out).
  size_t i = (word[0] == '+' || word[0] == '-') ? 1 : 0;
  const auto digits = [&] {
    const size_t start = i;
    while (i < word.size() && std::isdigit(static_cast<unsigned char>(word[i])) != 0) ++i;
    return i > start;
  };
  bool number = digits();
  if (number && i < word.size() && word[i] == '.') {
    ++i;
    number = digits();
  }
  if (number && i < word.size() && (word[i] == 'e' || word[i] == 'E')) {
    ++i;
    if (i < word.size() && (word[i] == '+' || word[i] == '-')) ++i;
    number = digits();
  }
  if (!number || i != word.size()) {
    return "a value is a quoted string (\"...\"), a number or true/false, not " + Quoted(word);
  }
  entry->value = std::string(word);
  entry->kind = ConfigEntry::Kind::kNumber;
  return std::nullopt;
}

Status ConfigError(const std::string& path, int line, const std::string& message) {
  return InvalidArgumentError(Where(path, line) + message);
}

// Runs the option's own checks (CLI11 validators: ranges, member lists,
// existing files) on `value`, which they may rewrite; "" when it passes.
// Used at reload, where running the option's callback would also change
// the variable behind it.
std::string RunValidators(CLI::Option* option, std::string* value) {
  for (int i = 0;; ++i) {
    CLI::Validator* validator = nullptr;
    try {
      validator = option->get_validator(i);
    } catch (const CLI::OptionNotFound&) {
      return {};
    }
    if (std::string error = (*validator)(*value); !error.empty()) return error;
  }
}

}  // namespace

const ConfigEntry* ConfigFile::Find(std::string_view key) const {
  for (const ConfigEntry& e : entries) {
    if (e.key == key) return &e;
  }
  return nullptr;
}

StatusOr<ConfigFile> ParseConfig(std::string_view text, const std::string& path) {
  ConfigFile file;
  file.path = path;
  int line_no = 0;
  size_t start = 0;
  while (start < text.size()) {
    const size_t eol = std::min(text.find('\n', start), text.size());
    std::string_view line = text.substr(start, eol - start);
    start = eol + 1;
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    const size_t first = line.find_first_not_of(" \t");
    if (first == std::string_view::npos || line[first] == '#') continue;
    line.remove_prefix(first);
    if (line.front() == '[') {
      return ConfigError(path, line_no,
                         "tables ([...]) are not supported: write every key at the top level");
    }
    size_t key_end = 0;
    while (key_end < line.size() && IsBareKeyChar(line[key_end])) ++key_end;
    const std::string_view key = line.substr(0, key_end);
    std::string_view rest = line.substr(key_end);
    rest.remove_prefix(std::min(rest.find_first_not_of(" \t"), rest.size()));
    if (key.empty() || rest.empty() || rest.front() != '=') {
      return ConfigError(path, line_no,
                         "expected KEY = VALUE, KEY a flag of handclaspd without '--' "
                         "(letters, digits, '-', '_'), not " +
                             Quoted(line));
    }
    rest.remove_prefix(1);
    rest.remove_prefix(std::min(rest.find_first_not_of(" \t"), rest.size()));
    ConfigEntry entry;
    entry.key = std::string(key);
    entry.line = line_no;
    if (auto error = ParseValue(rest, &entry)) {
      return ConfigError(path, line_no, "key '" + entry.key + "': " + *error);
    }
    if (const ConfigEntry* earlier = file.Find(entry.key)) {
      return ConfigError(path, line_no,
                         "key '" + entry.key + "' is set twice (first on line " +
                             std::to_string(earlier->line) + ")");
    }
    file.entries.push_back(std::move(entry));
  }
  return file;
}

StatusOr<ConfigFile> ReadConfigFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return NotFoundError("cannot read the config file " + path + ": " + std::strerror(errno));
  }
  std::string text(kMaxConfigBytes + 1, '\0');
  in.read(text.data(), static_cast<std::streamsize>(text.size()));
  text.resize(static_cast<size_t>(in.gcount()));
  if (text.size() > kMaxConfigBytes) {
    return InvalidArgumentError("the config file " + path + " is larger than 1 MiB");
  }
  return ParseConfig(text, path);
}

std::string DaemonConfig::KnownKeys() const {
  std::string out;
  for (const CLI::Option* option : app_->get_options()) {
    for (const std::string& name : option->get_lnames()) {
      if (name == "config" || name == "help") continue;
      out += (out.empty() ? "" : ", ") + name;
    }
  }
  return out;
}

StatusOr<CLI::Option*> DaemonConfig::OptionOf(const ConfigFile& file,
                                              const ConfigEntry& entry) const {
  CLI::Option* option = entry.key == "config" || entry.key == "help"
                            ? nullptr
                            : app_->get_option_no_throw("--" + entry.key);
  if (option == nullptr || option->get_lnames().empty()) {
    return ConfigError(
        file.path, entry.line,
        "unknown key '" + entry.key + "' (the keys are handclaspd's flags: " + KnownKeys() + ")");
  }
  const bool is_switch = option->get_expected_min() == 0;
  if (is_switch && entry.kind != ConfigEntry::Kind::kBool) {
    return ConfigError(file.path, entry.line,
                       "key '" + entry.key + "' is a switch: write " + entry.key +
                           " = true or false, not " + Quoted(entry.value));
  }
  return option;
}

std::optional<int> DaemonConfig::Parse(CLI::App& app, int argc, const char* const* argv) {
  app_ = &app;
  app.add_option("--config", path_,
                 "TOML file setting any of these flags (KEY = VALUE, KEY the flag without "
                 "'--'); flags given here win over it; SIGHUP re-reads it");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  if (path_.empty()) return std::nullopt;
  for (const CLI::Option* option : app.get_options()) {
    if (option->count() == 0) continue;
    for (const std::string& name : option->get_lnames()) command_line_keys_.insert(name);
  }
  const auto fail = [](const Status& status) {
    std::cerr << "handclaspd: " << status.message() << "\n";
    return 2;
  };
  StatusOr<ConfigFile> file = ReadConfigFile(path_);
  if (!file.ok()) return fail(file.status());
  // The file's settings as command-line arguments ("--key=value", which no
  // value can be mistaken in), each first checked alone so that an error
  // names its line.
  std::vector<std::string> args;
  for (const ConfigEntry& entry : file->entries) {
    StatusOr<CLI::Option*> option = OptionOf(*file, entry);
    if (!option.ok()) return fail(option.status());
    // Checked also when a flag overrides it: the file is wrong either way,
    // and would stop the next start that goes without the flag.
    try {
      (*option)->clear();
      (*option)->add_result(entry.value);
      (*option)->run_callback();
      (*option)->clear();
    } catch (const CLI::Error& e) {
      return fail(ConfigError(
          file->path, entry.line,
          "key '" + entry.key + "': bad value " + Quoted(entry.value) + ": " + e.what()));
    }
    if (command_line_keys_.count(entry.key) > 0) {
      overridden_.push_back(entry.key);
    } else {
      args.push_back("--" + entry.key + "=" + entry.value);
    }
  }
  for (int i = 1; i < argc; ++i) args.emplace_back(argv[i]);
  std::reverse(args.begin(), args.end());  // CLI11 takes a vector last-first
  app.clear();
  try {
    app.parse(args);
  } catch (const CLI::ParseError& e) {
    // Left: rules between flags (--tls-cert needs --tls-key, ...).
    std::cerr << "handclaspd: with the settings of " << path_ << ": ";
    app.exit(e);
    return 2;
  }
  started_ = std::move(*file);
  return std::nullopt;
}

std::string DaemonConfig::Summary() const {
  std::string out =
      "config " + path_ + ": " + std::to_string(started_.entries.size()) + " setting(s)";
  for (size_t i = 0; i < overridden_.size(); ++i) {
    out += (i == 0 ? "; overridden by flags: " : ", ") + overridden_[i];
  }
  return out;
}

StatusOr<ReloadableSettings> DaemonConfig::Reload(const ReloadableSettings& current,
                                                  std::vector<std::string>* notes) const {
  if (path_.empty()) return current;
  StatusOr<ConfigFile> file = ReadConfigFile(path_);
  if (!file.ok()) return file.status();
  std::map<std::string, std::string> values;  // after the validators
  for (const ConfigEntry& entry : file->entries) {
    StatusOr<CLI::Option*> option = OptionOf(*file, entry);
    if (!option.ok()) return option.status();
    std::string value = entry.value;
    if (std::string error = RunValidators(*option, &value); !error.empty()) {
      return ConfigError(
          file->path, entry.line,
          "key '" + entry.key + "': bad value " + Quoted(entry.value) + ": " + error);
    }
    values[entry.key] = value;
  }
  ReloadableSettings next = current;
  for (const char* key : {kLogLevelKey, kTokensKey}) {
    const ConfigEntry* entry = file->Find(key);
    std::string value;
    if (command_line_keys_.count(key) > 0) {
      if (entry != nullptr) {
        notes->push_back(Where(file->path, entry->line) + "'" + key +
                         "' is also given on the command line, which wins; the file's value "
                         "is not used");
      }
      continue;
    }
    if (entry != nullptr) {
      value = values[key];
    } else if (const CLI::Option* option = app_->get_option_no_throw(std::string("--") + key)) {
      value = option->get_default_str();
    }
    (std::string(key) == kLogLevelKey ? next.log_level : next.tokens_path) = value;
  }
  // The rest needs a restart: say which keys changed since the start.
  for (const ConfigEntry& entry : file->entries) {
    if (entry.key == kLogLevelKey || entry.key == kTokensKey) continue;
    if (command_line_keys_.count(entry.key) > 0) continue;
    const ConfigEntry* before = started_.Find(entry.key);
    if (before == nullptr || before->value != entry.value) {
      notes->push_back(Where(file->path, entry.line) + "'" + entry.key + "' changed (" +
                       (before == nullptr ? "not set" : Quoted(before->value)) + " -> " +
                       Quoted(entry.value) + "); restart handclaspd to apply it");
    }
  }
  for (const ConfigEntry& before : started_.entries) {
    if (before.key == kLogLevelKey || before.key == kTokensKey) continue;
    if (command_line_keys_.count(before.key) == 0 && file->Find(before.key) == nullptr) {
      notes->push_back(file->path + ": '" + before.key + "' was removed (it was " +
                       Quoted(before.value) + "); restart handclaspd to apply it");
    }
  }
  return next;
}

namespace {

// "2 token(s) (was 1): added bob; removed carol; replaced alice", or
// "unchanged". Names only; hashes are never logged.
std::string DescribeTokenChange(const std::vector<TokenEntry>& before,
                                const std::vector<TokenEntry>& after) {
  std::map<std::string, std::string> old_hash, new_hash;
  for (const TokenEntry& e : before) old_hash[e.principal.name] = e.sha256_hex;
  for (const TokenEntry& e : after) new_hash[e.principal.name] = e.sha256_hex;
  std::string added, removed, replaced;
  const auto append = [](std::string* list, const std::string& name) {
    *list += (list->empty() ? "" : ", ") + name;
  };
  for (const auto& [name, hash] : new_hash) {
    const auto it = old_hash.find(name);
    if (it == old_hash.end()) {
      append(&added, name);
    } else if (it->second != hash) {
      append(&replaced, name);
    }
  }
  for (const auto& [name, hash] : old_hash) {
    if (new_hash.count(name) == 0) append(&removed, name);
  }
  bool same_roles = before.size() == after.size();
  for (size_t i = 0; same_roles && i < before.size(); ++i) {
    same_roles = before[i].principal.role == after[i].principal.role &&
                 before[i].principal.cells == after[i].principal.cells;
  }
  if (added.empty() && removed.empty() && replaced.empty()) {
    return same_roles ? "unchanged" : "roles or cells changed";
  }
  std::string out =
      std::to_string(after.size()) + " token(s) (was " + std::to_string(before.size()) + ")";
  if (!added.empty()) out += "; added " + added;
  if (!removed.empty()) out += "; removed " + removed;
  if (!replaced.empty()) out += "; new token for " + replaced;
  return out;
}

}  // namespace

bool ApplyReload(const DaemonConfig& config, ReloadableSettings* current, TokenStore* tokens) {
  std::vector<std::string> notes;
  StatusOr<ReloadableSettings> next = config.Reload(*current, &notes);
  const std::string kept = "; nothing changed (log-level " + current->log_level + ", tokens " +
                           (current->tokens_path.empty() ? "off" : current->tokens_path) + ")";
  if (!next.ok()) {
    spdlog::error("SIGHUP: {}{}", next.status().message(), kept);
    return false;
  }
  if ((tokens == nullptr) != next->tokens_path.empty()) {
    spdlog::error(
        "SIGHUP: a reload cannot switch authentication {} (tokens {}); restart handclaspd for "
        "that{}",
        tokens == nullptr ? "on" : "off", next->tokens_path.empty() ? "removed" : "added", kept);
    return false;
  }
  std::optional<TokenStore> new_tokens;
  if (tokens != nullptr) {
    std::string error;
    new_tokens = TokenStore::Load(next->tokens_path, &error);
    if (!new_tokens) {
      spdlog::error("SIGHUP: bad tokens file: {}{}", error, kept);
      return false;
    }
  }
  // Logged at the more verbose of the two levels, so that the change itself
  // is seen whichever way it goes.
  const spdlog::level::level_enum old_level = spdlog::get_level();
  const spdlog::level::level_enum new_level = spdlog::level::from_str(next->log_level);
  spdlog::set_level(std::min(old_level, new_level));
  if (config.path().empty() && tokens == nullptr) {
    spdlog::info("SIGHUP: nothing to re-read (no --config, no --tokens)");
  } else {
    spdlog::info("SIGHUP: re-read {}", config.path().empty() ? next->tokens_path : config.path());
  }
  if (new_level != old_level) {
    spdlog::info("SIGHUP: log-level {} -> {}", current->log_level, next->log_level);
  }
  if (tokens != nullptr) {
    const std::string path_change = next->tokens_path == current->tokens_path
                                        ? next->tokens_path
                                        : current->tokens_path + " -> " + next->tokens_path;
    spdlog::info("SIGHUP: tokens {}: {}", path_change,
                 DescribeTokenChange(tokens->entries(), new_tokens->entries()));
    tokens->Replace(std::move(*new_tokens));
  }
  for (const std::string& note : notes) spdlog::warn("SIGHUP: {}", note);
  spdlog::set_level(new_level);
  *current = *next;
  return true;
}

}  // namespace handclasp::server
