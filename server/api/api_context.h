// What every handler of the HTTP API shares: the configuration, the stores, the state folder's health,
// the preview cache, frame assembly and the dashboard's feed; who may call what (Scope); and the
// answers and request checks every handler uses.
#pragma once
#include <httplib.h>

#include <atomic>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <string>

#include "server/asset_store.h"
#include "server/event_feed.h"
#include "server/frame_assembly.h"
#include "server/http_api.h"
#include "server/job_store.h"
#include "server/preview_cache.h"
#include "server/storage_health.h"

namespace envgrid::api {

using json = nlohmann::json;
using Request = httplib::Request;
using Response = httplib::Response;

// Who may call an operation: anyone (health probes, the dashboard's files), the admin token (users,
// the dashboard), the worker token (the worker protocol), or either (assets).
enum class Scope { anyone, admin, worker, admin_or_worker };

struct ApiContext {
  explicit ApiContext(const ServerConfig& config);
  ServerConfig cfg;
  AssetStore assets;
  JobStore jobs;
  StorageHealth storage;
  PreviewCache previews;
  FrameAssembler assembler;
  // The dashboard's live feed, shared by every browser that follows GET /v1/events (rebuilt at most
  // twice a second: with 1,000 jobs a rebuild takes about 100 ms). Its job rows leave out the per-frame
  // list (a range of 1,000 frames would resend it each second it renders); a job's page reads it.
  EventFeed events;
  std::atomic<uint64_t> bytes_served{0};
  std::atomic<bool> stopping{false};

  bool authorized(const Request& req, Scope scope) const;
  // The body as a JSON object, or an answer (413, 400) and nullopt.
  std::optional<json> body_json(const Request& req, Response& res) const;
};

void reply_json(Response& res, int status, const json& body);
void reply_error(Response& res, int status, const std::string& message);
// A 405 naming the methods allowed (also as the Allow header).
void reply_method_not_allowed(Response& res, const std::string& what, const std::set<std::string>& allowed);
// The store's answers as HTTP statuses (the store knows nothing of HTTP).
int http_status(StoreStatus s);

// A frame number given as a query parameter: digits only, at most 8 of them.
std::optional<int> frame_number_param(const std::string& text);
// Fields of a small worker request, their types and ranges checked; std::invalid_argument naming the field.
std::string field_string(const json& j, const char* key, bool required = true);
double field_number(const json& j, const char* key, double lo, double hi, double fallback);
int64_t field_integer(const json& j, const char* key, int64_t lo, int64_t hi, int64_t fallback);
void only_fields(const json& j, const std::set<std::string>& allowed);

}  // namespace envgrid::api
