#include "common/util/log.h"

#include <chrono>
#include <cstdio>
#include <ctime>
#include <mutex>

namespace envgrid {
namespace {
std::mutex g_mutex;
LogLevel g_level = LogLevel::info;
std::vector<std::string> g_warnings;

std::string quote_if_needed(const std::string& v) {
  if (v.find_first_of(" \t\"=") == std::string::npos && !v.empty()) return v;
  std::string out = "\"";
  for (char c : v) {
    if (c == '"' || c == '\\') out += '\\';
    out += c;
  }
  return out + "\"";
}
}  // namespace

void set_log_level(LogLevel level) { g_level = level; }

void log_event(LogLevel level, const std::string& message, const LogFields& fields) {
  static const char* names[] = {"debug", "info", "warn", "error"};
  std::string line;
  auto now = std::chrono::system_clock::now();
  std::time_t t = std::chrono::system_clock::to_time_t(now);
  char stamp[32];
  std::tm tm{};
  gmtime_r(&t, &tm);
  std::strftime(stamp, sizeof stamp, "%Y-%m-%dT%H:%M:%SZ", &tm);
  line = std::string("ts=") + stamp + " level=" + names[int(level)] + " msg=" + quote_if_needed(message);
  for (const auto& [k, v] : fields) line += " " + k + "=" + quote_if_needed(v);
  std::lock_guard<std::mutex> lock(g_mutex);
  if (level == LogLevel::warn) g_warnings.push_back(line);
  if (level < g_level) return;
  std::fprintf(stderr, "%s\n", line.c_str());
}

std::vector<std::string> recent_warnings() {
  std::lock_guard<std::mutex> lock(g_mutex);
  return g_warnings;
}
void clear_recent_warnings() {
  std::lock_guard<std::mutex> lock(g_mutex);
  g_warnings.clear();
}

}  // namespace envgrid
