// The health tag: liveness and readiness probes, Prometheus metrics, the queue for autoscalers, a token
// check for reverse proxies.
#include "server/api/handlers.h"

namespace envgrid::api {

void healthz(ApiContext&, const Request&, Response& res) { res.set_content("ok\n", "text/plain"); }

void readyz(ApiContext& api, const Request&, Response& res) {
  if (api.stopping) return reply_json(res, 503, {{"ready", false}, {"reason", "draining"}});
  if (!api.assets.writable()) return reply_json(res, 503, {{"ready", false}, {"reason", "storage not writable"}});
  if (const std::string full = api.storage.no_room_for(0); !full.empty())
    return reply_json(res, 503, {{"ready", false}, {"reason", full}});
  try {
    api.jobs.metrics();
  } catch (const std::exception& e) {
    return reply_json(res, 503, {{"ready", false}, {"reason", e.what()}});
  }
  reply_json(res, 200, {{"ready", true}});
}

namespace {
std::string metric(const std::string& name, const char* type, uint64_t value) {
  return "# TYPE envgrid_" + name + " " + type + "\nenvgrid_" + name + " " + std::to_string(value) + "\n";
}
}  // namespace

void metrics(ApiContext& api, const Request&, Response& res) {
  json m = api.jobs.metrics();
  std::string out = "# TYPE envgrid_jobs gauge\n";
  for (JobState s : kJobStates)
    out += "envgrid_jobs{state=\"" + std::string(to_text(s)) + "\"} " + std::to_string(m["jobs"].value(to_text(s), 0)) +
           "\n";
  out += "# TYPE envgrid_tasks gauge\n";
  for (TaskState s : kTaskStates)
    out += "envgrid_tasks{state=\"" + std::string(to_text(s)) + "\"} " +
           std::to_string(m["tasks"].value(to_text(s), 0)) + "\n";
  out += metric("workers", "gauge", m["workers"].get<int64_t>());
  for (const char* c : {"lease_expiries", "grid_cache_hits", "grids_reused_between_frames", "retention_jobs_deleted",
                        "retention_assets_deleted"})
    out += metric(std::string(c) + "_total", "counter", m["counters"].value(c, 0));
  out += metric("bytes_served_total", "counter", api.bytes_served.load());
  const StorageHealth::Sizes sizes = api.storage.sizes();
  out += metric("database_bytes", "gauge", sizes.database);
  out += metric("assets_bytes", "gauge", sizes.assets);
  out += metric("assets_count", "gauge", sizes.asset_files);
  out += metric("state_free_bytes", "gauge", sizes.free);
  res.set_content(out, "text/plain; version=0.0.4");
}

// For autoscalers (KEDA's metrics-api scaler, a cron script): the work waiting and running, in JSON.
void queue(ApiContext& api, const Request&, Response& res) {
  json m = api.jobs.metrics();
  const json& t = m["tasks"];
  const json& j = m["jobs"];
  int64_t active = 0;
  for (JobState s : kJobStates)
    if (!job_ended(s)) active += j.value(to_text(s), int64_t(0));
  reply_json(res, 200,
             {{"tasks_queued", t.value(to_text(TaskState::queued), int64_t(0))},
              {"tasks_blocked", t.value(to_text(TaskState::blocked), int64_t(0))},
              {"tasks_running", t.value(to_text(TaskState::leased), int64_t(0))},
              {"jobs_active", active},
              {"workers", m["workers"]}});
}

// A reverse proxy that caches assets asks this before serving a cached one (deploy/nginx/envgrid.conf);
// the route table has checked the token.
void auth_check(ApiContext&, const Request&, Response& res) { res.status = 204; }

}  // namespace envgrid::api
