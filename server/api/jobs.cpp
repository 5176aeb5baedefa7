// The jobs tag: submit a job, follow it, act on it (cancel, pause, resume, requeue failed, delete) and
// fetch its images (the EXR of a still or of each frame, a live PNG preview).
#include <cmath>

#include "common/render/renderer.h"
#include "common/util/log.h"
#include "server/api/handlers.h"
#include "server/job_admission.h"

namespace envgrid::api {

namespace {

// A job's tasks are created in one transaction that holds the store: bound it (5000 frames of 80 tiles
// took 7 s on a 2-core machine).
constexpr uint64_t kMaxTasksPerJob = 1000000;

std::string too_many_tasks(const JobRequest& r) {
  const uint64_t frames = r.frame_numbers().size();
  const uint64_t tasks = frames * uint64_t(split_into_buckets(r.frame.width, r.frame.height, r.frame.bucket).size());
  if (tasks <= kMaxTasksPerJob) return "";
  return "frames: " + std::to_string(frames) + " frames x " + std::to_string(tasks / frames) +
         " tiles = " + std::to_string(tasks) + " tile tasks, more than the " + std::to_string(kMaxTasksPerJob) +
         " a job may have: split the range into several jobs or raise bucket";
}

// The frames' grid keys, or why the scene's animation is refused (a bad channel: the job would fail on
// every worker).
std::string grid_keys_or_refusal(ApiContext& api, const JobRequest& r, std::vector<std::string>* keys) {
  try {
    *keys = frame_grid_keys(r, api.assets, api.cfg.state_dir);
    return "";
  } catch (const std::exception& e) {
    return e.what();
  }
}

void reply_not_found(Response& res, const std::string& id) { reply_error(res, 404, "job " + id + " not found"); }

// The answer of an action on a job: the job as it is now, or why not.
void reply_job_action(ApiContext& api, Response& res, StoreStatus s, const std::string& id, const std::string& why) {
  if (s == StoreStatus::not_found) return reply_not_found(res, id);
  if (s != StoreStatus::ok) return reply_error(res, http_status(s), "job " + id + " " + why);
  reply_json(res, 200, *api.jobs.job_json(id));
}

}  // namespace

void create_job(ApiContext& api, const Request& req, Response& res) {
  auto body = api.body_json(req, res);
  if (!body) return;
  JobRequest r;
  try {
    r = job_request_from_json(*body);
  } catch (const UnprocessableRequest& e) {
    return reply_error(res, 422, e.what());
  } catch (const std::exception& e) {
    return reply_error(res, 400, e.what());
  }
  std::string refused = check_bundle(r, api.assets, {api.cfg.max_asset_bytes, api.cfg.max_data_uri_bytes});
  if (refused.empty()) refused = too_many_tasks(r);
  std::vector<std::string> keys;
  if (refused.empty()) refused = grid_keys_or_refusal(api, r, &keys);
  if (!refused.empty()) {
    log_warn("job refused", {{"reason", refused}});
    return reply_error(res, 422, refused);
  }
  std::string id = api.jobs.create_job(r, keys);
  reply_json(res, 201, *api.jobs.job_json(id));
}

void list_jobs(ApiContext& api, const Request&, Response& res) { reply_json(res, 200, api.jobs.jobs_json()); }

void get_job(ApiContext& api, const Request& req, Response& res) {
  auto j = api.jobs.job_json(req.matches[1]);
  if (!j) return reply_not_found(res, req.matches[1]);
  reply_json(res, 200, *j);
}

void cancel_job(ApiContext& api, const Request& req, Response& res) {
  reply_job_action(api, res, api.jobs.cancel_job(req.matches[1]), req.matches[1], "already finished");
}

// The dashboard's actions, through the same API as the CLI: pause / resume leasing, requeue failed
// tiles, delete an ended job.
void pause_job(ApiContext& api, const Request& req, Response& res) {
  reply_job_action(api, res, api.jobs.set_paused(req.matches[1], true), req.matches[1],
                   "has ended: nothing to pause or resume");
}

void resume_job(ApiContext& api, const Request& req, Response& res) {
  reply_job_action(api, res, api.jobs.set_paused(req.matches[1], false), req.matches[1],
                   "has ended: nothing to pause or resume");
}

void requeue_failed(ApiContext& api, const Request& req, Response& res) {
  const std::string id = req.matches[1];
  int64_t requeued = 0;
  const StoreStatus s = api.jobs.requeue_failed(id, &requeued);
  if (s == StoreStatus::not_found) return reply_not_found(res, id);
  if (s != StoreStatus::ok) return reply_error(res, http_status(s), "job " + id + " was canceled");
  reply_json(res, 200, {{"job_id", id}, {"tasks_requeued", requeued}, {"job", *api.jobs.job_json(id)}});
}

void delete_job(ApiContext& api, const Request& req, Response& res) {
  const std::string id = req.matches[1];
  const StoreStatus s = api.jobs.delete_job(id);
  if (s == StoreStatus::not_found) return reply_not_found(res, id);
  if (s != StoreStatus::ok) return reply_error(res, http_status(s), "job " + id + " has not ended: cancel it first");
  reply_json(res, 200, {{"job_id", id}, {"deleted", true}});
}

void job_tasks(ApiContext& api, const Request& req, Response& res) {
  std::optional<int> frame;
  if (req.has_param("frame")) {
    frame = frame_number_param(req.get_param_value("frame"));
    if (!frame) return reply_error(res, 400, "frame: '" + req.get_param_value("frame") + "' is not a frame number");
  }
  auto t = api.jobs.tasks_json(req.matches[1], frame);
  if (!t) return reply_not_found(res, req.matches[1]);
  reply_json(res, 200, *t);
}

// A still job's image, or one frame's of a range job (/v1/jobs/{id}/frames/{n}/image.exr).
namespace {
void serve_image(ApiContext& api, const std::string& id, std::optional<int> frame, Response& res) {
  auto j = api.jobs.job_json(id);
  if (!j) return reply_not_found(res, id);
  const bool range = (*j)["request"].contains("frames");
  if (!frame) {
    if (range)
      return reply_error(res, 409,
                         "job " + id + " renders frames " + (*j)["request"]["frames"].get<std::string>() +
                             ": GET /v1/jobs/" + id + "/frames/{n}/image.exr");
    frame = 0;
  }
  const json* f = frame_entry(*j, *frame);
  if (!f || (!range && frame != 0))
    return reply_error(res, 404, "job " + id + " has no frame " + std::to_string(*frame));
  if ((*f)["state"].get<std::string>() != to_text(FrameState::completed))
    return reply_error(res, 409,
                       (range ? "frame " + std::to_string(*frame) : "job") + " is " +
                           (range ? (*f)["state"].get<std::string>() : (*j)["state"].get<std::string>()) +
                           ", not completed");
  auto bytes = api.assets.read((*f)["image_digest"].get<std::string>(), api.cfg.max_asset_bytes);
  api.bytes_served += bytes.size();
  res.set_content(std::string(bytes.begin(), bytes.end()), "image/x-exr");
}

// A whole number query parameter in [lo, hi], or nullopt.
std::optional<long> whole_number_param(const Request& req, const char* name, long lo, long hi) {
  const std::string text = req.get_param_value(name);
  char* end = nullptr;
  const long n = std::strtol(text.c_str(), &end, 10);
  if (text.empty() || *end != '\0' || n < lo || n > hi) return std::nullopt;
  return n;
}
}  // namespace

void get_job_image(ApiContext& api, const Request& req, Response& res) {
  serve_image(api, req.matches[1], std::nullopt, res);
}

void get_job_frame_image(ApiContext& api, const Request& req, Response& res) {
  serve_image(api, req.matches[1], std::stoi(req.matches[2]), res);
}

void get_job_preview(ApiContext& api, const Request& req, Response& res) {
  const std::string id = req.matches[1];
  auto j = api.jobs.job_json(id);
  if (!j) return reply_not_found(res, id);
  float exposure = req.has_param("exposure") ? std::strtof(req.get_param_value("exposure").c_str(), nullptr) : 0.0f;
  if (!std::isfinite(exposure)) exposure = 0.0f;
  int thumbnail = 0;  // 0: the frame's own width
  if (req.has_param("width")) {
    const auto n = whole_number_param(req, "width", 1, 65536);
    if (!n)
      return reply_error(res, 400,
                         "width: '" + req.get_param_value("width") + "' is not a whole number of pixels in [1, 65536]");
    thumbnail = int(*n);
  }
  // ?frame=N for a range job (default: its first frame).
  int frame = (*j)["frames"].empty() ? 0 : int((*j)["frames"][0]["frame"].get<int64_t>());
  if (req.has_param("frame")) {
    const auto n = whole_number_param(req, "frame", 0, 10000000);
    if (!n || !frame_entry(*j, int(*n)))
      return reply_error(res, 404, "frame: job " + id + " has no frame '" + req.get_param_value("frame") + "'");
    frame = int(*n);
  }
  try {
    JobRequest r = job_request_from_json((*j)["request"]);
    if (thumbnail >= r.frame.width) thumbnail = 0;
    const json* entry = frame_entry(*j, frame);
    const std::string png =
        entry && (*entry)["image_digest"].is_string()
            ? api.previews.assembled_png(id, (*entry)["image_digest"].get<std::string>(), thumbnail, exposure)
            : api.previews.png(id, frame, r.frame.width, r.frame.height, api.jobs.finished_tiles(id, frame), thumbnail,
                               exposure);
    api.bytes_served += png.size();
    res.set_content(png, "image/png");
  } catch (const std::exception& e) {
    reply_error(res, 500, e.what());
  }
}

}  // namespace envgrid::api
