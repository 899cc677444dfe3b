#include "server/log_format.h"

#include <spdlog/formatter.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/sinks/stdout_sinks.h>
#include <spdlog/spdlog.h>

#include <atomic>
#include <chrono>
#include <ctime>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

namespace handclasp::server {
namespace {

constexpr const char* kLoggerName = "handclaspd";
// Call lines go through their own logger (same sink), so that the JSON
// formatter knows their payload is already a JSON object of fields.
constexpr const char* kCallLoggerName = "handclaspd.call";

std::atomic<LogFormat> g_format{LogFormat::kText};

std::string Dump(const nlohmann::json& j) {
  // replace: bytes that are not UTF-8 (an actor header can hold any) become
  // U+FFFD instead of an exception.
  return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

std::string Rfc3339Utc(spdlog::log_clock::time_point t) {
  const auto us =
      std::chrono::duration_cast<std::chrono::microseconds>(t.time_since_epoch()).count();
  const std::time_t seconds = static_cast<std::time_t>(us / 1000000);
  std::tm tm{};
  gmtime_r(&seconds, &tm);
  char buf[64];
  const size_t n = std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%S", &tm);
  std::snprintf(buf + n, sizeof(buf) - n, ".%06lldZ", static_cast<long long>(us % 1000000));
  return buf;
}

std::string LevelName(spdlog::level::level_enum level) {
  const auto name = spdlog::level::to_string_view(level);
  return std::string(name.data(), name.size());
}

class JsonFormatter final : public spdlog::formatter {
 public:
  void format(const spdlog::details::log_msg& msg, spdlog::memory_buf_t& dest) override {
    const std::string head =
        "{\"time\":\"" + Rfc3339Utc(msg.time) + "\",\"level\":\"" + LevelName(msg.level) + "\"";
    const std::string_view payload(msg.payload.data(), msg.payload.size());
    const std::string_view logger(msg.logger_name.data(), msg.logger_name.size());
    std::string line = head;
    if (logger == kCallLoggerName && payload.size() >= 2 && payload.front() == '{') {
      line += ',';
      line.append(payload.substr(1));  // the call's fields and the closing brace
    } else {
      line += ",\"msg\":" + Dump(std::string(payload)) + "}";
    }
    line += '\n';
    dest.append(line.data(), line.data() + line.size());
  }
  std::unique_ptr<spdlog::formatter> clone() const override {
    return std::make_unique<JsonFormatter>();
  }
};

}  // namespace

StatusOr<LogFormat> ParseLogFormat(std::string_view name) {
  if (name == "text") return LogFormat::kText;
  if (name == "json") return LogFormat::kJson;
  return InvalidArgumentError("--log-format: '" + std::string(name.substr(0, 32)) +
                              "' is not a log format; use text or json");
}

void SetUpLogging(LogFormat format, spdlog::level::level_enum level) {
  g_format = format;
  spdlog::sink_ptr sink;
  if (format == LogFormat::kJson) {
    sink = std::make_shared<spdlog::sinks::stderr_sink_mt>();
    sink->set_formatter(std::make_unique<JsonFormatter>());
  } else {
    sink = std::make_shared<spdlog::sinks::stderr_color_sink_mt>();
  }
  auto logger = std::make_shared<spdlog::logger>(kLoggerName, sink);
  auto call_logger = std::make_shared<spdlog::logger>(kCallLoggerName, sink);
  spdlog::set_default_logger(logger);
  spdlog::register_logger(call_logger);
  spdlog::set_level(level);  // every registered logger
  spdlog::flush_on(spdlog::level::info);
}

std::string CallJson(const CallRecord& call) {
  nlohmann::json j = {{"method", std::string(call.method)}, {"cell", std::string(call.cell)},
                      {"code", std::string(call.code)},     {"duration_ms", call.duration_ms},
                      {"actor", std::string(call.actor)},   {"peer", std::string(call.peer)}};
  if (!call.message.empty()) j["msg"] = std::string(call.message);
  return Dump(j);
}

void LogCall(spdlog::level::level_enum level, const CallRecord& call) {
  if (g_format.load() == LogFormat::kJson) {
    if (auto call_logger = spdlog::get(kCallLoggerName)) {
      call_logger->log(level, "{}", CallJson(call));
      return;
    }
  }
  const std::string_view cell = call.cell.empty() ? std::string_view("-") : call.cell;
  const std::string_view who = call.token_name.empty() ? std::string_view("-") : call.token_name;
  if (call.message.empty() && call.code == "OK") {
    spdlog::log(level, "{} cell={} code=OK duration_ms={:.2f} peer={} token={}", call.method, cell,
                call.duration_ms, call.peer, who);
  } else {
    spdlog::log(level, "{} cell={} code={} duration_ms={:.2f} peer={} token={} msg=\"{}\"",
                call.method, cell, call.code, call.duration_ms, call.peer, who, call.message);
  }
}

}  // namespace handclasp::server
