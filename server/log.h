#pragma once
// JSON-lines logging to stderr; every line carries the request id when there is one.
#include <nlohmann/json.hpp>
#include <string>

namespace varimesh::server {

enum class LogLevel { Debug = 0, Info = 1, Warn = 2, Error = 3 };

void set_log_level(LogLevel level);
LogLevel parse_log_level(const std::string& name);  // throws std::invalid_argument
void log(LogLevel level, const std::string& message, const nlohmann::json& fields = nlohmann::json::object());
inline void log_info(const std::string& m, const nlohmann::json& f = nlohmann::json::object()) { log(LogLevel::Info, m, f); }
inline void log_warn(const std::string& m, const nlohmann::json& f = nlohmann::json::object()) { log(LogLevel::Warn, m, f); }
inline void log_error(const std::string& m, const nlohmann::json& f = nlohmann::json::object()) { log(LogLevel::Error, m, f); }

// ISO 8601 UTC with milliseconds, e.g. 2026-12-13T18:26:16.123Z.
std::string iso_time(double unix_seconds);
double now_seconds();

}  // namespace varimesh::server
