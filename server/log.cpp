#include "log.h"

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <mutex>
#include <stdexcept>

namespace varimesh::server {
namespace {
std::atomic<int> current_level{int(LogLevel::Info)};
std::mutex output_mutex;
const char* level_name(LogLevel l) {
  switch (l) {
    case LogLevel::Debug: return "debug";
    case LogLevel::Info: return "info";
    case LogLevel::Warn: return "warn";
    case LogLevel::Error: return "error";
  }
  return "info";
}
}  // namespace

void set_log_level(LogLevel level) { current_level = int(level); }

LogLevel parse_log_level(const std::string& name) {
  if (name == "debug") return LogLevel::Debug;
  if (name == "info") return LogLevel::Info;
  if (name == "warn") return LogLevel::Warn;
  if (name == "error") return LogLevel::Error;
  throw std::invalid_argument("log level must be debug, info, warn or error, got '" + name + "'");
}

double now_seconds() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

std::string iso_time(double t) {
  std::time_t seconds = std::time_t(std::floor(t));
  int millis = int((t - std::floor(t)) * 1000.0);
  std::tm utc{};
  gmtime_r(&seconds, &utc);
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", utc.tm_year + 1900, utc.tm_mon + 1,
                utc.tm_mday, utc.tm_hour, utc.tm_min, utc.tm_sec, millis);
  return buffer;
}

void log(LogLevel level, const std::string& message, const nlohmann::json& fields) {
  if (int(level) < current_level) return;
  nlohmann::json line = {{"ts", iso_time(now_seconds())}, {"level", level_name(level)}, {"msg", message}};
  for (const auto& [k, v] : fields.items()) line[k] = v;
  if (!line.contains("request_id")) line["request_id"] = "-";  // daemon events outside any request
  std::string text = line.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
  std::lock_guard lock(output_mutex);
  std::fwrite(text.data(), 1, text.size(), stderr);
  std::fflush(stderr);
}

}  // namespace varimesh::server
