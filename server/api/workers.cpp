// The workers tag: the farm's workers (list, drain, remove) and the worker protocol: register, lease a
// task, and report on it (heartbeat, complete, fail).
#include "common/util/utf8.h"
#include "server/api/handlers.h"
#include "server/estimate_series.h"
#include "server/result_validation.h"

namespace envgrid::api {

void list_workers(ApiContext& api, const Request&, Response& res) { reply_json(res, 200, api.jobs.workers_json()); }

void remove_worker(ApiContext& api, const Request& req, Response& res) {
  const std::string id = req.matches[1];
  int64_t requeued = 0;
  if (api.jobs.remove_worker(id, &requeued) != StoreStatus::ok) return reply_error(res, 404, "unknown worker " + id);
  reply_json(res, 200, {{"worker_id", id}, {"removed", true}, {"tasks_requeued", requeued}});
}

void drain_worker(ApiContext& api, const Request& req, Response& res) {
  const std::string worker = req.matches[1];
  if (!api.jobs.drain_worker(worker)) return reply_error(res, 404, "unknown worker " + worker);
  reply_json(res, 200, {{"worker_id", worker}, {"draining", true}});
}

void register_worker(ApiContext& api, const Request& req, Response& res) {
  auto body = api.body_json(req, res);
  if (!body) return;
  try {
    only_fields(*body, {"name", "threads", "version"});
    std::string name = field_string(*body, "name");
    if (name.empty() || utf8_length(name) > 128) throw std::invalid_argument("name: 1 to 128 characters");
    int threads = int(field_integer(*body, "threads", 1, 1024, 1));
    const std::string version = field_string(*body, "version", false);
    if (utf8_length(version) > 64) throw std::invalid_argument("version: at most 64 characters");
    reply_json(res, 200, {{"worker_id", api.jobs.register_worker(name, threads, version)}});
  } catch (const std::invalid_argument& e) {
    reply_error(res, 400, e.what());
  }
}

namespace {
json leased_task_json(const LeasedTask& t, double lease_seconds) {
  json task = {{"task_id", t.task_id},
               {"lease_id", t.lease_id},
               {"lease_seconds", lease_seconds},
               {"kind", to_text(t.kind)},
               {"job_id", t.job_id},
               {"job", t.job},
               {"frame", t.frame},
               {"grid_digest", t.grid_digest.empty() ? json(nullptr) : json(t.grid_digest)}};
  if (t.kind == TaskKind::tile)
    task["rect"] = {{"x0", t.rect.x0}, {"y0", t.rect.y0}, {"x1", t.rect.x1}, {"y1", t.rect.y1}};
  if (t.kind == TaskKind::learn_part) task["paths"] = {{"begin", t.paths.begin}, {"end", t.paths.end}};
  if (t.kind == TaskKind::learn && !t.parts.empty()) task["parts"] = t.parts;  // none: a job from before split learning
  return task;
}
}  // namespace

void lease_task(ApiContext& api, const Request& req, Response& res) {
  // The body carries nothing yet, but it must be what the contract says: an empty JSON object, or none.
  const auto body = api.body_json(req, res);
  if (!body) return;
  if (!body->empty()) return reply_error(res, 400, body->begin().key() + ": unknown field");
  const std::string worker = req.matches[1];
  const JobStore::WorkerState state = api.jobs.worker_state(worker);
  if (state == JobStore::WorkerState::unknown) return reply_error(res, 403, "worker " + worker + " is not registered");
  if (state == JobStore::WorkerState::draining)
    return reply_error(res, 410, "worker " + worker + " is draining: no new tasks");
  auto t = api.jobs.lease(worker);
  if (!t) {
    res.status = 204;
    return;
  }
  reply_json(res, 200, leased_task_json(*t, api.cfg.lease.lease_seconds));
}

// A task report's body checked (its fields, and no others), then answered; a bad field is a 400.
template <class Report>
void task_report(ApiContext& api, const Request& req, Response& res, const std::set<std::string>& fields,
                 Report report) {
  auto body = api.body_json(req, res);
  if (!body) return;
  try {
    only_fields(*body, fields);
    report(*body, std::string(req.matches[1]));
  } catch (const std::invalid_argument& e) {
    reply_error(res, 400, e.what());
  }
}

void heartbeat_task(ApiContext& api, const Request& req, Response& res) {
  task_report(api, req, res, {"worker_id", "lease_id", "progress"}, [&](const json& body, const std::string& task) {
    const StoreStatus s = api.jobs.heartbeat(task, field_string(body, "worker_id"), field_string(body, "lease_id"),
                                             field_number(body, "progress", 0, 1, 0));
    if (s == StoreStatus::ok) return reply_json(res, 200, {{"continue", true}});
    const char* what = s == StoreStatus::not_found ? "unknown task "
                       : s == StoreStatus::gone    ? "job canceled, task "
                                                   : "lease lost on task ";
    reply_error(res, http_status(s), what + task);
  });
}

void complete_task(ApiContext& api, const Request& req, Response& res) {
  task_report(
      api, req, res, {"worker_id", "lease_id", "result", "seconds", "samples"},
      [&](const json& body, const std::string& task) {
        const std::string result = field_string(body, "result");
        if (!is_sha256_hex(result)) throw std::invalid_argument("result: must be a SHA-256 digest");
        auto c = api.jobs.complete(
            task, field_string(body, "worker_id"), field_string(body, "lease_id"), result,
            field_number(body, "seconds", 0, 1e9, 0), field_integer(body, "samples", 0, 1000000000000000000, 0),
            [&api](TaskKind k, const json& r, const PixelRect& rect, const PathRange& paths, const std::string& d) {
              return validate_result(api.assets, api.cfg.max_asset_bytes, k, r, rect, paths, d);
            });
        if (c.status == StoreStatus::ok && c.tile)
          if (auto e = tile_errors(api.assets.read(result, api.cfg.max_asset_bytes)))
            api.jobs.record_tile_errors(task, *e);
        if (!c.job_ready_to_assemble.empty()) api.assembler.assemble(c.job_ready_to_assemble, c.frame);
        if (c.status == StoreStatus::ok) return reply_json(res, 200, json::object());
        reply_error(res, http_status(c.status), c.message);
      });
}

void fail_task(ApiContext& api, const Request& req, Response& res) {
  task_report(api, req, res, {"worker_id", "lease_id", "message"}, [&](const json& body, const std::string& task) {
    const StoreStatus s = api.jobs.fail(task, field_string(body, "worker_id"), field_string(body, "lease_id"),
                                        field_string(body, "message"));
    if (s == StoreStatus::ok) return reply_json(res, 200, json::object());
    reply_error(res, http_status(s), (s == StoreStatus::not_found ? "unknown task " : "lease lost on task ") + task);
  });
}

}  // namespace envgrid::api
