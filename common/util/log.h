// Structured logging: one line per event, "level event key=value ...", to stderr.
#pragma once
#include <string>
#include <utility>
#include <vector>

namespace envgrid {

using LogFields = std::vector<std::pair<std::string, std::string>>;

enum class LogLevel { debug = 0, info = 1, warn = 2, error = 3 };

void set_log_level(LogLevel level);
void log_event(LogLevel level, const std::string& message, const LogFields& fields = {});
inline void log_info(const std::string& m, const LogFields& f = {}) { log_event(LogLevel::info, m, f); }
inline void log_warn(const std::string& m, const LogFields& f = {}) { log_event(LogLevel::warn, m, f); }
inline void log_error(const std::string& m, const LogFields& f = {}) { log_event(LogLevel::error, m, f); }

// Warnings seen so far (tests check that a warning was given).
std::vector<std::string> recent_warnings();
void clear_recent_warnings();

}  // namespace envgrid
