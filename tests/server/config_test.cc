// handclaspd's config file (server/config.h): the TOML reader, the merge
// with the command line on a stand-in of handclaspd's flags, SIGHUP's
// re-read, and the token store's Replace that the reload uses.
#include "server/config.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "server/auth.h"
#include "server/sha256.h"

namespace handclasp::server {
namespace {

using Kind = ConfigEntry::Kind;

TEST(ParseConfigTest, ReadsKeysValuesAndLines) {
  const std::string text =
      "# handclaspd\n"
      "\n"
      "listen = \"127.0.0.1:50051\"   # trailing comment\n"
      "  db='/var/lib/handclasp/a \"b\".db'\r\n"
      "max-threads = 256\n"
      "shutdown-grace = -2.5e1\n"
      "allow-insecure = false\n"
      "tokens = \"C:\\\\x\\ty\"\n";
  auto file = ParseConfig(text, "h.toml");
  ASSERT_TRUE(file.ok()) << file.status().ToString();
  ASSERT_EQ(file->entries.size(), 6u);
  const struct {
    const char* key;
    const char* value;
    Kind kind;
    int line;
  } expected[] = {
      {"listen", "127.0.0.1:50051", Kind::kString, 3},
      {"db", "/var/lib/handclasp/a \"b\".db", Kind::kString, 4},
      {"max-threads", "256", Kind::kNumber, 5},
      {"shutdown-grace", "-2.5e1", Kind::kNumber, 6},
      {"allow-insecure", "false", Kind::kBool, 7},
      {"tokens", "C:\\x\ty", Kind::kString, 8},
  };
  for (size_t i = 0; i < file->entries.size(); ++i) {
    const ConfigEntry& e = file->entries[i];
    EXPECT_EQ(e.key, expected[i].key);
    EXPECT_EQ(e.value, expected[i].value) << e.key;
    EXPECT_EQ(e.kind, expected[i].kind) << e.key;
    EXPECT_EQ(e.line, expected[i].line) << e.key;
  }
  ASSERT_NE(file->Find("db"), nullptr);
  EXPECT_EQ(file->Find("nope"), nullptr);
}

TEST(ParseConfigTest, SyntaxErrorsNameFileLineAndKey) {
  const struct {
    std::string text;
    std::string message;
  } cases[] = {
      {"a = 1\n[server]\n", "h.toml:2: tables ([...]) are not supported"},
      {"a = 1\n\nlisten 127.0.0.1\n", "h.toml:3: expected KEY = VALUE"},
      {"listen = 127.0.0.1:1\n", "h.toml:1: key 'listen': a value is a quoted string"},
      {"db = \"/tmp/x\n", "h.toml:1: key 'db': the string has no closing quote"},
      {"db = \"/tmp/x\" y\n", "h.toml:1: key 'db': unexpected text after the string"},
      {"db = \"a\\qb\"\n", "h.toml:1: key 'db': unsupported escape '\\q'"},
      {"x = [1, 2]\n", "h.toml:1: key 'x': arrays and inline tables are not supported"},
      {"x =\n", "h.toml:1: key 'x': a value is missing"},
      {"x = 1\ny = 2\nx = 3\n", "h.toml:3: key 'x' is set twice (first on line 1)"},
      {"x = 1.\n", "h.toml:1: key 'x': a value is a quoted string"},
      {"x = \"\"\"a\"\"\"\n", "h.toml:1: key 'x': multi-line strings are not supported"},
  };
  for (const auto& c : cases) {
    auto file = ParseConfig(c.text, "h.toml");
    ASSERT_FALSE(file.ok()) << c.text;
    EXPECT_EQ(file.status().code(), StatusCode::kInvalidArgument);
    EXPECT_EQ(file.status().message().rfind(c.message, 0), 0u)
        << "text: " << c.text << "\nmessage: " << file.status().message();
  }
}

TEST(ParseConfigTest, MissingFileIsNotFound) {
  auto file = ReadConfigFile("/nonexistent/handclaspd.toml");
  ASSERT_FALSE(file.ok());
  EXPECT_EQ(file.status().code(), StatusCode::kNotFound);
  EXPECT_NE(file.status().message().find("/nonexistent/handclaspd.toml"), std::string::npos);
}

// A stand-in for handclaspd's flags, with the same kinds of checks.
struct Flags {
  std::string listen = "127.0.0.1:50051";
  std::string log_level = "info";
  std::string tokens;
  int max_threads = 256;
  bool allow_insecure = false;
  std::unique_ptr<CLI::App> app = std::make_unique<CLI::App>("test");

  Flags() {
    app->add_option("--listen", listen)->capture_default_str();
    app->add_option("--log-level", log_level)
        ->capture_default_str()
        ->check(CLI::IsMember({"debug", "info", "warn"}));
    app->add_option("--tokens", tokens)->check(CLI::ExistingFile);
    app->add_option("--max-threads", max_threads)->check(CLI::Range(4, 1000));
    app->add_flag("--allow-insecure", allow_insecure);
  }
};

class DaemonConfigTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() /
           ("handclasp-config-test-" + std::to_string(::getpid()) + "-" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::create_directories(dir_);
    path_ = (dir_ / "handclaspd.toml").string();
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  void Write(const std::string& text) { std::ofstream(path_) << text; }

  // Parses `args` (after the program name); the exit code or -1 to go on,
  // stderr in *err.
  int Parse(DaemonConfig* config, Flags* flags, std::vector<std::string> args,
            std::string* err = nullptr) {
    args.insert(args.begin(), "handclaspd");
    std::vector<const char*> argv;
    argv.reserve(args.size());
    for (const std::string& a : args) argv.push_back(a.c_str());
    ::testing::internal::CaptureStderr();
    const auto code = config->Parse(*flags->app, static_cast<int>(argv.size()), argv.data());
    const std::string captured = ::testing::internal::GetCapturedStderr();
    if (err != nullptr) *err = captured;
    return code ? *code : -1;
  }

  std::filesystem::path dir_;
  std::string path_;
};

TEST_F(DaemonConfigTest, FileSetsFlagsAndTheCommandLineWins) {
  Write("listen = \"127.0.0.1:7000\"\nmax-threads = 64\nallow-insecure = true\n");
  Flags flags;
  DaemonConfig config;
  ASSERT_EQ(Parse(&config, &flags, {"--config", path_, "--max-threads", "8"}), -1);
  EXPECT_EQ(flags.listen, "127.0.0.1:7000");
  EXPECT_EQ(flags.max_threads, 8);  // the flag, not the file's 64
  EXPECT_TRUE(flags.allow_insecure);
  EXPECT_EQ(flags.log_level, "info");  // not in the file: the default
  EXPECT_EQ(config.path(), path_);
  EXPECT_EQ(config.overridden(), std::vector<std::string>{"max-threads"});
  EXPECT_NE(config.Summary().find("overridden by flags: max-threads"), std::string::npos);
}

TEST_F(DaemonConfigTest, WithoutConfigOnlyTheCommandLineCounts) {
  Flags flags;
  DaemonConfig config;
  ASSERT_EQ(Parse(&config, &flags, {"--listen", "127.0.0.1:9"}), -1);
  EXPECT_EQ(flags.listen, "127.0.0.1:9");
  EXPECT_TRUE(config.path().empty());
}

TEST_F(DaemonConfigTest, UnknownKeyNamesFileLineAndKey) {
  Write("# settings\nlisten = \"127.0.0.1:7000\"\nlissen = \"x\"\n");
  Flags flags;
  DaemonConfig config;
  std::string err;
  EXPECT_EQ(Parse(&config, &flags, {"--config", path_}, &err), 2);
  EXPECT_NE(err.find(path_ + ":3: unknown key 'lissen'"), std::string::npos) << err;
  EXPECT_NE(err.find("listen, log-level, tokens, max-threads, allow-insecure"), std::string::npos)
      << err;
  // "config" and "help" are flags, but not settings of the file.
  Write("config = \"/etc/other.toml\"\n");
  DaemonConfig again;
  Flags flags2;
  EXPECT_EQ(Parse(&again, &flags2, {"--config", path_}, &err), 2);
  EXPECT_NE(err.find(":1: unknown key 'config'"), std::string::npos) << err;
}

TEST_F(DaemonConfigTest, BadValueNamesFileLineKeyAndTheCheck) {
  const struct {
    std::string text;
    std::string message;
  } cases[] = {
      {"listen = \"a:1\"\nmax-threads = 3\n",
       ":2: key 'max-threads': bad value '3': --max-threads: Value 3 not in range 4 to 1000"},
      {"max-threads = \"many\"\n", ":1: key 'max-threads': bad value 'many'"},
      {"log-level = \"loud\"\n", ":1: key 'log-level': bad value 'loud'"},
      {"\ntokens = \"/nonexistent/tokens\"\n", ":2: key 'tokens': bad value '/nonexistent/tokens'"},
      {"allow-insecure = \"yes\"\n",
       ":1: key 'allow-insecure' is a switch: write allow-insecure = true or false"},
  };
  for (const auto& c : cases) {
    Write(c.text);
    Flags flags;
    DaemonConfig config;
    std::string err;
    EXPECT_EQ(Parse(&config, &flags, {"--config", path_}, &err), 2) << c.text;
    EXPECT_NE(err.find(path_ + c.message), std::string::npos) << c.text << "\n" << err;
    EXPECT_EQ(flags.max_threads, 256) << c.text;
  }
}

TEST_F(DaemonConfigTest, FileIsCheckedWholeEvenWhereAFlagOverridesIt) {
  // The flag wins, but the file is still checked as a whole: it is wrong
  // either way, and the next start without the flag would fail.
  for (const auto& [text, message] : std::vector<std::pair<std::string, std::string>>{
           {"max-threads = 64\nmax-thread = 3\n", ":2: unknown key 'max-thread'"},
           {"max-threads = 2\n", ":1: key 'max-threads': bad value '2'"},
       }) {
    Write(text);
    Flags flags;
    DaemonConfig config;
    std::string err;
    EXPECT_EQ(Parse(&config, &flags, {"--config", path_, "--max-threads", "8"}, &err), 2);
    EXPECT_NE(err.find(path_ + message), std::string::npos) << err;
  }
}

TEST_F(DaemonConfigTest, ReloadReturnsTheFilesLogLevelAndTokensAndNotesTheRest) {
  const std::string tokens_a = (dir_ / "tokens-a").string();
  const std::string tokens_b = (dir_ / "tokens-b").string();
  std::ofstream(tokens_a) << "\n";
  std::ofstream(tokens_b) << "\n";
  Write("listen = \"127.0.0.1:7000\"\nlog-level = \"info\"\ntokens = \"" + tokens_a + "\"\n");
  Flags flags;
  DaemonConfig config;
  ASSERT_EQ(Parse(&config, &flags, {"--config", path_}), -1);
  const ReloadableSettings current{flags.log_level, flags.tokens};
  EXPECT_EQ(current.tokens_path, tokens_a);

  Write("listen = \"127.0.0.1:7001\"\nlog-level = \"debug\"\ntokens = \"" + tokens_b +
        "\"\nmax-threads = 32\n");
  std::vector<std::string> notes;
  auto next = config.Reload(current, &notes);
  ASSERT_TRUE(next.ok()) << next.status().ToString();
  EXPECT_EQ(next->log_level, "debug");
  EXPECT_EQ(next->tokens_path, tokens_b);
  ASSERT_EQ(notes.size(), 2u);
  EXPECT_NE(notes[0].find(":1: 'listen' changed ('127.0.0.1:7000' -> '127.0.0.1:7001'); restart"),
            std::string::npos)
      << notes[0];
  EXPECT_NE(notes[1].find(":4: 'max-threads' changed (not set -> '32')"), std::string::npos)
      << notes[1];
  // Reload reads the file; it does not touch the variables behind the flags.
  EXPECT_EQ(flags.listen, "127.0.0.1:7000");
  EXPECT_EQ(flags.max_threads, 256);

  // A key taken out of the file goes back to the flag's default.
  Write("listen = \"127.0.0.1:7000\"\ntokens = \"" + tokens_a + "\"\n");
  notes.clear();
  next = config.Reload(*next, &notes);
  ASSERT_TRUE(next.ok()) << next.status().ToString();
  EXPECT_EQ(next->log_level, "info");
  EXPECT_TRUE(notes.empty());
}

TEST_F(DaemonConfigTest, ReloadOfABadFileIsAnErrorWithItsLine) {
  Write("log-level = \"info\"\n");
  Flags flags;
  DaemonConfig config;
  ASSERT_EQ(Parse(&config, &flags, {"--config", path_}), -1);
  const ReloadableSettings current{"info", ""};
  std::vector<std::string> notes;
  for (const auto& [text, message] : std::vector<std::pair<std::string, std::string>>{
           {"log-level = \"debug\"\nlog-levl = \"warn\"\n", ":2: unknown key 'log-levl'"},
           {"log-level = \"loud\"\n", ":1: key 'log-level': bad value 'loud'"},
           {"log-level = \"debug\"\ntokens = \"/nonexistent\"\n", ":2: key 'tokens': bad value"},
           {"log-level = debug\n", ":1: key 'log-level': a value is a quoted string"},
       }) {
    Write(text);
    auto next = config.Reload(current, &notes);
    ASSERT_FALSE(next.ok()) << text;
    EXPECT_NE(next.status().message().find(path_ + message), std::string::npos)
        << next.status().message();
  }
}

TEST_F(DaemonConfigTest, ReloadKeepsWhatTheCommandLineSet) {
  Write("log-level = \"info\"\n");
  Flags flags;
  DaemonConfig config;
  ASSERT_EQ(Parse(&config, &flags, {"--config", path_, "--log-level", "warn"}), -1);
  EXPECT_EQ(flags.log_level, "warn");
  Write("log-level = \"debug\"\n");
  std::vector<std::string> notes;
  auto next = config.Reload(ReloadableSettings{"warn", ""}, &notes);
  ASSERT_TRUE(next.ok()) << next.status().ToString();
  EXPECT_EQ(next->log_level, "warn");
  ASSERT_EQ(notes.size(), 1u);
  EXPECT_NE(notes[0].find(":1: 'log-level' is also given on the command line, which wins"),
            std::string::npos)
      << notes[0];
}

TEST(TokenStoreReplaceTest, NewTokensFromNowOnAndEarlierPrincipalsStayValid) {
  std::string error;
  auto store = TokenStore::Parse(Sha256Hex("old") + " engineer name=alice\n", &error);
  ASSERT_TRUE(store) << error;
  const Principal* alice = store->Find("old");
  ASSERT_NE(alice, nullptr);
  auto next = TokenStore::Parse(
      Sha256Hex("new") + " admin name=bob\n" + Sha256Hex("pc") + " cell-pc cells=c1\n", &error);
  ASSERT_TRUE(next) << error;
  store->Replace(std::move(*next));
  EXPECT_EQ(store->Find("old"), nullptr);
  const Principal* bob = store->Find("new");
  ASSERT_NE(bob, nullptr);
  EXPECT_EQ(bob->name, "bob");
  EXPECT_EQ(store->size(), 2u);
  EXPECT_EQ(store->entries()[1].principal.cells, std::vector<std::string>{"c1"});
  // A call that authenticated before the reload still reads its principal.
  EXPECT_EQ(alice->name, "alice");
  EXPECT_EQ(alice->role, Role::kEngineer);
}

}  // namespace
}  // namespace handclasp::server
