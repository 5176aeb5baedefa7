#include "server/submit.h"

#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <set>

#include "common/farm/frame_params.h"
#include "common/farm/http_client.h"
#include "common/image/image.h"
#include "common/image/output_path.h"
#include "common/lightgrid/grid_blob.h"
#include "common/util/log.h"
#include "common/util/progress.h"
#include "common/util/sha256.h"

namespace envgrid {

namespace fs = std::filesystem;
using json = nlohmann::json;

void add_submit_options(CLI::App& cmd, SubmitOptions& o) {
  cmd.add_option("--server", o.server, "Server URL")->capture_default_str();
  cmd.add_option("--token-file", o.token_file, "File holding the admin token (DIR/admin.token)")->required();
  cmd.add_option("--ca-file", o.ca_file, "PEM certificates to trust for an https:// server (default: the system's)")
      ->check(CLI::ExistingFile);
  cmd.add_option("--priority", o.priority, "Job priority (-100..100)")->capture_default_str();
  cmd.add_flag("--no-wait", o.no_wait, "Print the job id and exit without waiting");
  add_render_options(cmd, o.render);
}

namespace {

// The scene file and the files it references (relative to it), as bundle paths.
std::map<std::string, std::string> bundle_files(const std::string& scene, std::string& main_name) {
  fs::path p(scene);
  main_name = p.filename().string();
  std::map<std::string, std::string> files;  // bundle path -> local path
  files[main_name] = p.string();
  auto bytes = read_file_bytes(scene);
  std::string text(bytes.begin(), bytes.end());
  if (p.extension() == ".glb") {
    if (text.size() < 20) return files;
    uint32_t len;
    std::memcpy(&len, text.data() + 12, 4);
    text = text.substr(20, std::min<size_t>(len, text.size() - 20));
  }
  json j = json::parse(text, nullptr, false);
  if (j.is_discarded()) return files;  // the server refuses it with a message
  for (const char* key : {"buffers", "images"})
    if (j.contains(key) && j[key].is_array())
      for (const auto& e : j[key])
        if (e.is_object() && e.contains("uri") && e["uri"].is_string()) {
          std::string uri = e["uri"].get<std::string>();
          if (uri.rfind("data:", 0) == 0) continue;
          files[uri] = (p.parent_path() / uri).string();  // the server checks that uri stays in the bundle
        }
  return files;
}

// Submitting gives up after this long without an answer (or with 5xx answers): it has no finished work to
// keep, and a submission that hangs helps nobody. A 507 (the server's storage is full) ends it at once.
constexpr double kSubmitRetrySeconds = 120;
// A server that has never answered is a mistyped URL or a server not started, not a restart to ride
// out: submit gives up on it within seconds (issue 25: it retried for minutes).
constexpr double kFirstContactSeconds = 6;

void upload(const HttpClient& http, const std::string& local, std::string& digest_out) {
  auto bytes = read_file_bytes(local);
  std::string d = sha256_hex(bytes.data(), bytes.size());
  digest_out = d;
  auto head = http.with_retries([&] { return http.head("/v1/assets/" + d); }, kSubmitRetrySeconds, nullptr, false);
  if (head.status == 200) return;
  auto r = http.with_retries([&] { return http.put_bytes("/v1/assets/" + d, bytes.data(), bytes.size()); },
                             kSubmitRetrySeconds, nullptr, false);
  if (r.status != 200 && r.status != 201)
    throw std::runtime_error(local + ": upload refused (" +
                             (r.status == 0 ? "no answer: " + r.error : std::to_string(r.status)) +
                             "): " + server_message(r));
  log_info("uploaded", {{"file", local}, {"sha256", d}, {"bytes", std::to_string(bytes.size())}});
}

}  // namespace

namespace {

// Uploads the bundle and the map, then submits the job; returns the job's JSON, or nullopt when the
// server refused it (said on stderr).
std::optional<json> submit_job(const HttpClient& http, const SubmitOptions& o, JobRequest& req) {
  std::string main_name;
  for (const auto& [bundle_path, local] : bundle_files(o.render.scene, main_name)) {
    // A path outside the bundle is not uploaded: the server sees it in the scene and refuses the job.
    if (!is_safe_bundle_path(bundle_path)) continue;
    if (!fs::exists(local))
      throw std::runtime_error(o.render.scene + ": references " + bundle_path + ", which does not exist");
    std::string d;
    upload(http, local, d);
    req.scene.files[bundle_path] = d;
  }
  req.scene.main = main_name;
  upload(http, o.render.env, req.env);
  req.env_name = fs::path(o.render.env).filename().string();
  req.frame = frame_params_from(o.render);
  if (!o.render.frames.empty()) req.frames = parse_frame_range(o.render.frames, "--frames");
  req.priority = o.priority;
  auto r = http.with_retries([&] { return http.post_json("/v1/jobs", to_json(req).dump()); }, kSubmitRetrySeconds,
                             nullptr, false);
  if (r.status != 201) {
    const std::string msg = r.status == 0 ? "no answer: " + r.error : server_message(r);
    std::fprintf(stderr, "error: job refused (%ld): %s\n", r.status, msg.c_str());
    return std::nullopt;
  }
  json job = json::parse(r.body);
  const std::string id = job["id"];
  if (req.frames)
    std::printf("job %s submitted: frames %s, %lld grids to learn, %lld reused between frames, %lld cache hits\n",
                id.c_str(), req.frames->text().c_str(), (long long)job.value("grids_learned", int64_t(0)),
                (long long)job.value("grids_reused", int64_t(0)), (long long)job.value("grid_cache_hits", int64_t(0)));
  else
    std::printf("job %s submitted (grid cache %s)\n", id.c_str(),
                job["grid"]["cache_hit"].get<bool>() ? "hit" : "miss");
  std::fflush(stdout);
  return job;
}

// The first contact: throws naming the URL and curl's reason when nothing answers within
// kFirstContactSeconds (any HTTP status is an answer; retries after it are for a server that restarts).
void check_server_answers(const HttpClient& http) {
  const HttpResponse r = http.with_retries([&] { return http.get("/healthz"); }, kFirstContactSeconds, nullptr, false);
  if (r.status == 0)
    throw std::runtime_error("no server answers at " + http.base_url() + " (" + r.error +
                             "): check --server, or start the server");
}

// A downloaded image written where it was asked for; when it cannot be, kept beside (write_or_keep), and
// the message says it is on the server too.
void write_downloaded(const HttpClient& http, const std::string& resource, const std::string& out,
                      const std::string& body) {
  try {
    write_or_keep(out,
                  [&](const std::string& p) { write_file_bytes(p, std::vector<uint8_t>(body.begin(), body.end())); });
  } catch (const std::exception& e) {
    throw std::runtime_error(std::string(e.what()) + "; the server keeps it at " + http.base_url() + resource +
                             " until its retention removes the job");
  }
}

// The PNGs asked for beside a downloaded EXR (a range's frame numbered as its EXR).
void write_previews(const SubmitOptions& o, const Image& image, std::optional<int> frame) {
  const FrameOutputs out = frame_outputs(o.render, frame);
  if (!out.preview.empty())
    write_or_keep(out.preview, [&](const std::string& p) { write_preview_png(p, image, o.render.preview_exposure); });
  if (!out.samples_preview.empty())
    write_or_keep(out.samples_preview, [&](const std::string& p) { write_samples_png(p, image); });
}

// A range job's frames, downloaded as they complete (OUT.####.exr).
struct FrameDownloads {
  const HttpClient& http;
  const SubmitOptions& o;
  std::string id;
  std::set<int64_t> downloaded;
  void take(const json& status) {
    for (const auto& f : status["frames"]) {
      const int64_t n = f["frame"].get<int64_t>();
      if (f["state"] != "completed" || downloaded.count(n)) continue;
      auto img =
          http.with_retries([&] { return http.get("/v1/jobs/" + id + "/frames/" + std::to_string(n) + "/image.exr"); });
      if (img.status != 200)
        throw std::runtime_error("job " + id + ": frame " + std::to_string(n) + " download failed (" +
                                 std::to_string(img.status) + ")");
      const std::string out = frame_output_path(o.render.output, int(n));
      write_downloaded(http, "/v1/jobs/" + id + "/frames/" + std::to_string(n) + "/image.exr", out, img.body);
      if (!o.render.preview.empty() || !o.render.samples_preview.empty()) write_previews(o, read_image(out), int(n));
      downloaded.insert(n);
      log_info("frame downloaded", {{"job", id}, {"frame", std::to_string(n)}, {"output", out}});
    }
  }
};

// Follows the job to its end with progress bars (learning first, its parts in thousandths, then the
// tiles); returns its final JSON, or nullopt when it failed or was canceled (said on stderr).
std::optional<json> follow_job(const HttpClient& http, const SubmitOptions& o, const JobRequest& req,
                               const std::string& id) {
  const auto mode = o.render.quiet          ? ProgressBar::Mode::silent
                    : isatty(STDERR_FILENO) ? ProgressBar::Mode::bar
                                            : ProgressBar::Mode::log;
  ProgressBar learn_bar("learning " + id, mode), bar("job " + id, mode);
  FrameDownloads frames{http, o, id, {}};
  for (;;) {
    auto s = http.with_retries([&] { return http.get("/v1/jobs/" + id); });
    if (s.status != 200)
      throw std::runtime_error("job " + id + ": status request failed (" + std::to_string(s.status) + ")");
    json job = json::parse(s.body);
    std::string state = job["state"];
    if (job.value("learn_parts_total", int64_t(0)) > 0 && job["learn_progress"].is_number()) {
      const double f = std::clamp(job["learn_progress"].get<double>(), 0.0, 1.0);
      learn_bar.update(size_t(f * 1000), 1000);
      if (job.value("learn_parts_done", int64_t(0)) == job["learn_parts_total"].get<int64_t>()) learn_bar.finish();
    }
    bar.update(size_t(job["tiles_done"].get<int64_t>()),
               size_t(std::max<int64_t>(1, job["tiles_total"].get<int64_t>())));
    if (req.frames) frames.take(job);
    if (state == "completed") {
      bar.finish();
      return job;
    }
    if (state == "failed" || state == "canceled") {
      bar.finish();
      std::fprintf(stderr, "error: job %s %s\n", id.c_str(), state.c_str());
      for (const auto& e : job["errors"])
        std::fprintf(stderr, "  %s %s: %s\n", e["task"].get<std::string>().c_str(),
                     e["worker"].get<std::string>().c_str(), e["message"].get<std::string>().c_str());
      return std::nullopt;
    }
    sleep_seconds(0.3);
  }
}

std::string learn_seconds_text(const json& job) {
  return job["learn_seconds"].is_null() ? "-" : std::to_string(job["learn_seconds"].get<double>());
}

// A completed job: a still's image downloaded (a range's frames are), and a summary line.
void finish_job(const HttpClient& http, const SubmitOptions& o, const JobRequest& req, const json& job) {
  const std::string id = job["id"];
  if (req.frames) {
    std::printf(
        "job %s completed: %lld frames, %lld tiles, %.3g samples/s, %lld grids learned (%s s), %lld reused "
        "between frames, %lld cache hits -> %s\n",
        id.c_str(), (long long)job["frames_total"].get<int64_t>(), (long long)job["tiles_total"].get<int64_t>(),
        job["samples_per_second"].get<double>(), (long long)job["grids_learned"].get<int64_t>(),
        learn_seconds_text(job).c_str(), (long long)job["grids_reused"].get<int64_t>(),
        (long long)job["grid_cache_hits"].get<int64_t>(),
        frame_output_path(o.render.output, req.frames->first).c_str());
    return;
  }
  auto img = http.with_retries([&] { return http.get("/v1/jobs/" + id + "/image.exr"); });
  if (img.status != 200)
    throw std::runtime_error("job " + id + ": image download failed (" + std::to_string(img.status) + ")");
  write_downloaded(http, "/v1/jobs/" + id + "/image.exr", o.render.output, img.body);
  ImageMetadata meta;
  const Image image = read_image(o.render.output, &meta);
  write_previews(o, image, std::nullopt);
  // With gi = auto, what the prepass chose (the EXR's envgrid:giChosen).
  std::string gi;
  for (const auto& [key, value] : meta)
    if (key == "envgrid:giChosen") gi = ", gi " + value + " (auto)";
  std::printf("job %s completed: %lld tiles, %.3g samples/s, learning %s s, grid %s%s%s, estimated relMSE %s -> %s\n",
              id.c_str(), (long long)job["tiles_total"].get<int64_t>(), job["samples_per_second"].get<double>(),
              learn_seconds_text(job).c_str(),
              job["grid"]["digest"].is_null() ? "-" : job["grid"]["digest"].get<std::string>().substr(0, 12).c_str(),
              job["grid"]["cache_hit"].get<bool>() ? " (cache hit)" : "", gi.c_str(),
              estimated_rel_mse_entry(image).second.c_str(), o.render.output.c_str());
}

}  // namespace

int run_submit(const SubmitOptions& o) {
  try {
    if (o.render.time_limit > 0)
      throw std::invalid_argument(
          "--time-limit is for a local render (envgrid-worker render): a farm job's time is "
          "its workers', give it --spp or --noise-threshold");
    // The files the job will come back to, checked before anything is uploaded.
    if (!o.no_wait)
      check_render_outputs(
          o.render, frame_params_from(o.render),
          o.render.frames.empty() ? std::nullopt : std::optional(parse_frame_range(o.render.frames, "--frames")));
    HttpClient http(o.server, read_token_file(o.token_file), o.ca_file);
    check_server_answers(http);
    JobRequest req;
    const auto submitted = submit_job(http, o, req);
    if (!submitted) return 3;
    if (o.no_wait) return 0;
    const auto job = follow_job(http, o, req, (*submitted)["id"]);
    if (!job) return 4;
    finish_job(http, o, req, *job);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
}

}  // namespace envgrid
