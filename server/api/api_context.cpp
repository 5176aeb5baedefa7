#include "server/api/api_context.h"

#include <filesystem>

namespace envgrid::api {

namespace fs = std::filesystem;

namespace {
bool constant_time_equal(const std::string& a, const std::string& b) {
  if (a.size() != b.size()) return false;
  unsigned char d = 0;
  for (size_t i = 0; i < a.size(); ++i) d |= (unsigned char)(a[i] ^ b[i]);
  return d == 0;
}
}  // namespace

ApiContext::ApiContext(const ServerConfig& config)
    : cfg(config),
      assets((fs::path(config.state_dir) / "assets").string()),
      jobs((fs::path(config.state_dir) / "state.sqlite").string(), config.lease),
      storage(config.state_dir, config.min_free_bytes),
      previews(assets, config.state_dir, config.max_asset_bytes),
      assembler(jobs, assets, config.state_dir, config.max_asset_bytes),
      events([this] { return jobs.jobs_json(false)["jobs"]; }, [this] { return jobs.workers_json()["workers"]; }) {}

bool ApiContext::authorized(const Request& req, Scope scope) const {
  if (scope == Scope::anyone) return true;
  std::string h = req.get_header_value("Authorization");
  if (h.rfind("Bearer ", 0) != 0) return false;
  const std::string t = h.substr(7);
  const bool admin = scope == Scope::admin || scope == Scope::admin_or_worker;
  const bool worker = scope == Scope::worker || scope == Scope::admin_or_worker;
  return (admin && constant_time_equal(t, cfg.admin_token)) || (worker && constant_time_equal(t, cfg.worker_token));
}

std::optional<json> ApiContext::body_json(const Request& req, Response& res) const {
  if (req.body.size() > cfg.max_json_bytes) {
    reply_error(res, 413, "request body larger than " + std::to_string(cfg.max_json_bytes) + " bytes");
    return std::nullopt;
  }
  json j = json::parse(req.body.empty() ? "{}" : req.body, nullptr, false);
  if (j.is_discarded()) {
    reply_error(res, 400, "body is not valid JSON");
    return std::nullopt;
  }
  if (!j.is_object()) {
    reply_error(res, 400, "body must be a JSON object");
    return std::nullopt;
  }
  return j;
}

void reply_json(Response& res, int status, const json& body) {
  res.status = status;
  res.set_content(body.dump(), "application/json");
}

void reply_error(Response& res, int status, const std::string& message) {
  reply_json(res, status, {{"error", message}});
}

void reply_method_not_allowed(Response& res, const std::string& what, const std::set<std::string>& allowed) {
  std::string allow;
  for (const auto& m : allowed) allow += (allow.empty() ? "" : ", ") + m;
  res.set_header("Allow", allow);
  reply_error(res, 405, what + " (allowed: " + allow + ")");
}

int http_status(StoreStatus s) {
  switch (s) {
    case StoreStatus::ok: return 200;
    case StoreStatus::not_found: return 404;
    case StoreStatus::conflict: return 409;
    case StoreStatus::gone: return 410;
    case StoreStatus::refused: return 422;
  }
  return 500;
}

std::optional<int> frame_number_param(const std::string& text) {
  if (text.empty() || text.size() > 8 || text.find_first_not_of("0123456789") != std::string::npos) return std::nullopt;
  return std::stoi(text);
}

std::string field_string(const json& j, const char* key, bool required) {
  if (!j.contains(key)) {
    if (required) throw std::invalid_argument(std::string(key) + ": required");
    return "";
  }
  if (!j[key].is_string()) throw std::invalid_argument(std::string(key) + ": must be a string");
  return j[key].get<std::string>();
}

double field_number(const json& j, const char* key, double lo, double hi, double fallback) {
  if (!j.contains(key)) return fallback;
  if (!j[key].is_number()) throw std::invalid_argument(std::string(key) + ": must be a number");
  double v = j[key].get<double>();
  if (!(v >= lo && v <= hi))
    throw std::invalid_argument(std::string(key) + ": " + j[key].dump() + " is outside [" + json(lo).dump() + ", " +
                                json(hi).dump() + "]");
  return v;
}

int64_t field_integer(const json& j, const char* key, int64_t lo, int64_t hi, int64_t fallback) {
  if (!j.contains(key)) return fallback;
  if (!j[key].is_number_integer()) throw std::invalid_argument(std::string(key) + ": must be an integer");
  // An unsigned value above INT64_MAX is out of any range here (hi is an int64).
  const bool fits = !j[key].is_number_unsigned() || j[key].get<uint64_t>() <= uint64_t(INT64_MAX);
  const int64_t v = fits ? j[key].get<int64_t>() : 0;
  if (!fits || v < lo || v > hi)
    throw std::invalid_argument(std::string(key) + ": " + j[key].dump() + " is outside [" + std::to_string(lo) + ", " +
                                std::to_string(hi) + "]");
  return v;
}

void only_fields(const json& j, const std::set<std::string>& allowed) {
  for (const auto& [k, v] : j.items())
    if (!allowed.count(k)) throw std::invalid_argument(k + ": unknown field");
}

}  // namespace envgrid::api
