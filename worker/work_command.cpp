#include "worker/work_command.h"

#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <condition_variable>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <optional>
#include <thread>

#include "common/farm/frame.h"
#include "common/farm/http_client.h"
#include "common/farm/tile_result.h"
#include "common/util/log.h"
#include "common/util/sha256.h"

namespace envgrid {

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {
std::atomic<bool> g_stop{false};
void on_signal(int) { g_stop = true; }

class Worker {
 public:
  Worker(const WorkOptions& o) : o_(o), http_(o.server, read_token_file(o.token_file), o.ca_file) {
    fs::create_directories(fs::path(o.cache_dir) / "assets");
    threads_ = o.threads > 0 ? o.threads : int(std::max(1u, std::thread::hardware_concurrency()));
    name_ = o.name.empty() ? "worker-" + std::to_string(::getpid()) : o.name;
  }

  int run() {
    register_self();
    if (worker_id_.empty()) return 0;  // stopped before the server answered
    double idle_wait = o_.poll_seconds;
    while (!g_stop) {
      auto r =
          http_.with_retries([&] { return http_.post_json("/v1/workers/" + worker_id_ + "/lease", "{}"); }, 0, &g_stop);
      // Stopping: a task leased as the signal came is held all the same, so it is done (the loop then
      // ends); dropping it left its lease to expire (Farm.scale_down_two_of_three_workers, once in 15
      // runs of the farm suite).
      if (g_stop && r.status != 200) break;
      if (r.status == 410) {  // drained (POST /v1/workers/{id}/drain): the task it held is done, so stop
        log_info("drained by the server", {{"worker", worker_id_}});
        break;
      }
      if (r.status == 403) {  // the server forgot us (new state dir): register again
        register_self();
        continue;
      }
      if (r.status == 204) {
        sleep_seconds(idle_wait);
        idle_wait = std::min(idle_wait * 1.5, 2.0);
        continue;
      }
      if (r.status != 200) {
        log_warn("lease request failed", {{"status", std::to_string(r.status)}, {"body", r.body}});
        sleep_seconds(1);
        continue;
      }
      idle_wait = o_.poll_seconds;
      json task = json::parse(r.body, nullptr, false);
      if (std::string missing = task_fields_missing(task); !missing.empty()) {
        // A server of another version, or a proxy's error page: say so and keep polling.
        log_error("server sent a task this worker cannot read",
                  {{"problem", missing}, {"body", r.body.substr(0, 200)}});
        sleep_seconds(5);
        continue;
      }
      run_task(task);
    }
    log_info("worker stopping", {{"worker", worker_id_}});
    return 0;
  }

 private:
  static std::string task_fields_missing(const json& t) {
    if (!t.is_object()) return "not a JSON object";
    for (const char* k : {"task_id", "lease_id", "kind", "job_id"})
      if (!t.contains(k) || !t[k].is_string()) return std::string(k) + ": missing or not a string";
    if (!t.contains("lease_seconds") || !t["lease_seconds"].is_number())
      return "lease_seconds: missing or not a number";
    if (!t.contains("job") || !t["job"].is_object()) return "job: missing or not an object";
    if (t["kind"] == "tile" && (!t.contains("rect") || !t["rect"].is_object())) return "rect: missing for a tile task";
    return "";
  }

  void register_self() {
    json body = {{"name", name_}, {"threads", threads_}, {"version", ENVGRID_VERSION}};
    auto r = http_.with_retries([&] { return http_.post_json("/v1/workers/register", body.dump()); }, 0, &g_stop);
    if (r.status != 200) {
      if (!g_stop) throw std::runtime_error("registration refused (" + std::to_string(r.status) + "): " + r.body);
      return;
    }
    json reg = json::parse(r.body, nullptr, false);
    if (!reg.is_object() || !reg.contains("worker_id") || !reg["worker_id"].is_string())
      throw std::runtime_error("registration answer from " + o_.server + " has no worker_id: " + r.body.substr(0, 200));
    worker_id_ = reg["worker_id"].get<std::string>();
    log_info("registered", {{"worker", worker_id_}, {"server", o_.server}, {"threads", std::to_string(threads_)}});
  }

  // The asset with this digest as a local file, downloaded (and verified) once.
  std::string fetch(const std::string& digest) {
    fs::path p = fs::path(o_.cache_dir) / "assets" / digest;
    if (fs::exists(p)) {
      fs::last_write_time(p, fs::file_time_type::clock::now());  // LRU by modification time
      return p.string();
    }
    auto r = http_.with_retries([&] { return http_.get("/v1/assets/" + digest); }, 600, &g_stop);
    if (r.status != 200)
      throw std::runtime_error("asset " + digest + ": download failed (" + std::to_string(r.status) + ")");
    if (sha256_hex(r.body.data(), r.body.size()) != digest)
      throw std::runtime_error("asset " + digest + ": digest mismatch");
    write_file_bytes(p.string(), std::vector<uint8_t>(r.body.begin(), r.body.end()));
    evict();
    return p.string();
  }

  void evict() {
    std::vector<std::pair<fs::file_time_type, fs::path>> files;
    uint64_t total = 0;
    for (const auto& e : fs::directory_iterator(fs::path(o_.cache_dir) / "assets")) {
      if (!e.is_regular_file()) continue;
      total += e.file_size();
      files.push_back({e.last_write_time(), e.path()});
    }
    std::sort(files.begin(), files.end());
    for (const auto& [t, p] : files) {
      if (total <= o_.cache_max_bytes) break;
      total -= fs::file_size(p);
      fs::remove(p);
    }
  }

  // The job's scene bundle laid out as files, and its map, in the cache.
  std::pair<std::string, std::string> materialize(const JobRequest& r) {
    std::string key = sha256_hex(json(r.scene.files).dump().data(), json(r.scene.files).dump().size());
    fs::path dir = fs::path(o_.cache_dir) / "scenes" / key;
    for (const auto& [path, digest] : r.scene.files) {
      fs::path target = dir / path;  // path was checked to stay inside the bundle
      if (fs::exists(target)) continue;
      fs::create_directories(target.parent_path());
      fs::copy_file(fetch(digest), target, fs::copy_options::overwrite_existing);
    }
    fs::path env_dir = fs::path(o_.cache_dir) / "envs" / r.env;
    fs::path env_path = env_dir / r.env_name;
    if (!fs::exists(env_path)) {
      fs::create_directories(env_dir);
      fs::copy_file(fetch(r.env), env_path, fs::copy_options::overwrite_existing);
    }
    return {(dir / r.scene.main).string(), env_path.string()};
  }

  // The frame a task belongs to, loaded once for all its tasks (a range's frames one after another).
  LoadedFrame& frame_for(const std::string& job_id, const JobRequest& r, int number) {
    const std::string key = job_id + "#" + std::to_string(number);
    if (!frame_ || frame_key_ != key) {
      frame_.reset();
      auto [scene, env] = materialize(r);
      SceneLoadOptions opts;
      opts.confine_to_folder = true;
      frame_ = std::make_unique<LoadedFrame>(LoadedFrame::load(scene, env, r.frame_params(number), opts));
      frame_key_ = key;
    }
    return *frame_;
  }

  void run_task(const json& task) {
    const std::string task_id = task["task_id"], lease_id = task["lease_id"], kind = task["kind"];
    const std::string job_id = task["job_id"];
    const double lease_seconds = task["lease_seconds"].get<double>();
    log_info("task started", {{"task", task_id},
                              {"kind", kind},
                              {"job", job_id},
                              {"frame", task.contains("frame") ? task["frame"].dump() : "0"}});
    std::atomic<bool> lost{false}, done{false};
    std::atomic<double> progress{0.0};
    auto report = [&progress](size_t d, size_t t) { progress = t ? double(d) / double(t) : 0.0; };
    std::mutex m;
    std::condition_variable cv;
    std::thread beat([&] {
      const double every = std::max(0.5, std::min(10.0, lease_seconds / 3));
      std::unique_lock<std::mutex> lock(m);
      while (!done) {
        if (cv.wait_for(lock, std::chrono::duration<double>(every), [&] { return done.load(); })) break;
        json hb = {
            {"worker_id", worker_id_}, {"lease_id", lease_id}, {"progress", std::clamp(progress.load(), 0.0, 1.0)}};
        auto r = http_.post_json("/v1/tasks/" + task_id + "/heartbeat", hb.dump());
        if (r.status == 409 || r.status == 410) lost = true;
      }
    });
    auto stop_beat = [&] {
      {
        std::lock_guard<std::mutex> lock(m);
        done = true;
      }
      cv.notify_all();
      beat.join();
    };
    try {
      JobRequest r = job_request_from_json(task["job"]);
      const int number = task.contains("frame") ? task["frame"].get<int>() : 0;
      LoadedFrame& frame = frame_for(job_id, r, number);
      auto t0 = std::chrono::steady_clock::now();
      std::vector<uint8_t> result;
      int64_t samples = 0;
      if (kind == "learn_part") {
        const auto& range = task.at("paths");
        const uint64_t begin = range.at("begin").get<uint64_t>(), end = range.at("end").get<uint64_t>();
        result = frame.learn_part(begin, end, threads_, report);
        samples = int64_t(end - begin);
      } else if (kind == "learn" && task.contains("parts")) {
        // The merge: add the parts (fetched, content-addressed) and build the blob.
        std::vector<std::vector<uint8_t>> parts;
        std::vector<std::string> names;
        for (const auto& d : task.at("parts")) {
          const std::string digest = d.get<std::string>();
          parts.push_back(read_file_bytes(fetch(digest)));
          names.push_back("learning part " + digest);
        }
        frame.merge_learn_parts(parts, names);
        frame.log_gi_choice();
        result = frame.light.blob;
        samples = 0;
      } else if (kind == "learn") {
        frame.learn(threads_, report);
        frame.log_gi_choice();
        result = frame.light.blob;
        samples = int64_t(frame.params.learn_paths);
      } else {
        if (frame.needs_prepass()) {
          std::string grid = task["grid_digest"].is_string() ? task["grid_digest"].get<std::string>() : "";
          if (grid.empty())
            throw std::runtime_error("tile task of an adaptive or light-cache job names no light-grid blob");
          if (frame.light.blob_digest != grid) frame.use_blob(read_file_bytes(fetch(grid)), "blob " + grid);
        }
        PixelRect rect{task["rect"]["x0"], task["rect"]["y0"], task["rect"]["x1"], task["rect"]["y1"]};
        BucketStats st;
        TileResult t;
        t.rect = rect;
        t.frame_width = r.frame.width;
        t.frame_height = r.frame.height;
        t.spp = r.frame.spp;
        t.seed = r.frame.seed;
        t.rgba = render_rect_parallel(frame.job(), rect, threads_, &st, report, &t.noise);
        samples = int64_t(st.samples);
        result = serialize_tile(t);
      }
      double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      stop_beat();
      if (lost) {
        log_warn("lease lost while working; result dropped", {{"task", task_id}});
        return;
      }
      upload_and_complete(task_id, lease_id, result, seconds, samples);
    } catch (const std::exception& e) {
      if (!done) stop_beat();
      log_error("task failed", {{"task", task_id}, {"error", e.what()}});
      json f = {{"worker_id", worker_id_}, {"lease_id", lease_id}, {"message", std::string(e.what())}};
      http_.with_retries([&] { return http_.post_json("/v1/tasks/" + task_id + "/fail", f.dump()); }, 60);
    }
  }

  // Finished work is not lost to a server outage: retried until the server is back. Once the worker is
  // asked to stop (SIGTERM), for kStopGiveUpSeconds more at most, also when the signal comes while it
  // is already retrying (before, a SIGTERM then left it retrying forever against a server gone for good,
  // issue 25); by then the lease has expired and another worker renders the task again.
  static constexpr double kStopGiveUpSeconds = 120;
  template <class F>
  HttpResponse retry_finished_work(F&& call) const {
    HttpResponse r = http_.with_retries(call, 0, &g_stop);
    if ((r.status != 0 && r.status < 500) || r.permanent || !g_stop) return r;
    log_warn("stopping: result upload retried for a bounded time", {{"give_up_s", std::to_string(kStopGiveUpSeconds)}});
    return http_.with_retries(call, kStopGiveUpSeconds);
  }

  void upload_and_complete(const std::string& task_id, const std::string& lease_id, const std::vector<uint8_t>& bytes,
                           double seconds, int64_t samples) {
    const std::string digest = sha256_hex(bytes.data(), bytes.size());
    auto put = retry_finished_work([&] { return http_.put_bytes("/v1/assets/" + digest, bytes.data(), bytes.size()); });
    if (put.status != 200 && put.status != 201) {
      log_error("result upload failed", {{"task", task_id}, {"status", std::to_string(put.status)}});
      return;
    }
    json c = {{"worker_id", worker_id_},
              {"lease_id", lease_id},
              {"result", digest},
              {"seconds", seconds},
              {"samples", samples}};
    auto r = retry_finished_work([&] { return http_.post_json("/v1/tasks/" + task_id + "/complete", c.dump()); });
    if (r.status == 422) {
      // The server refused the result (it does not match the task): report it as this worker's failure so
      // that the job's failure policy sees it, rather than letting the lease expire and the task loop.
      std::string why = server_error_text(r);
      log_error("result refused by the server", {{"task", task_id}, {"status", "422"}, {"error", why}});
      json f = {{"worker_id", worker_id_}, {"lease_id", lease_id}, {"message", "result refused by the server: " + why}};
      http_.with_retries([&] { return http_.post_json("/v1/tasks/" + task_id + "/fail", f.dump()); }, 60);
      return;
    }
    if (r.status != 200) {
      log_error("task completion not accepted",
                {{"task", task_id}, {"status", std::to_string(r.status)}, {"error", server_error_text(r)}});
      return;
    }
    log_info("task done", {{"task", task_id},
                           {"status", std::to_string(r.status)},
                           {"seconds", std::to_string(seconds)},
                           {"result", digest.substr(0, 12)}});
  }

  static std::string server_error_text(const HttpResponse& r) {
    if (r.status == 0) return r.error;
    json j = json::parse(r.body, nullptr, false);
    if (j.is_object() && j.contains("error") && j["error"].is_string()) return j["error"].get<std::string>();
    return r.body.substr(0, 300);
  }

  const WorkOptions& o_;
  HttpClient http_;
  int threads_;
  std::string name_, worker_id_;
  std::unique_ptr<LoadedFrame> frame_;
  std::string frame_key_;  // job id # frame number
};

}  // namespace

void add_work_options(CLI::App& cmd, WorkOptions& o) {
  cmd.add_option("--server", o.server, "Server URL")->capture_default_str();
  cmd.add_option("--token-file", o.token_file, "File holding the worker token (DIR/worker.token)")->required();
  cmd.add_option("--ca-file", o.ca_file, "PEM certificates to trust for an https:// server (default: the system's)")
      ->check(CLI::ExistingFile);
  cmd.add_option("--cache-dir", o.cache_dir, "Local content-addressed cache")->capture_default_str();
  cmd.add_option("--cache-max-bytes", o.cache_max_bytes, "Cache size limit (least recently used files go first)")
      ->capture_default_str();
  cmd.add_option("--name", o.name, "Worker name shown by the server");
  cmd.add_option("--threads", o.threads, "Render threads (0 = all cores)")->capture_default_str();
}

int run_work(const WorkOptions& o) {
  signal(SIGTERM, on_signal);
  signal(SIGINT, on_signal);
  try {
    Worker w(o);
    return w.run();
  } catch (const std::exception& e) {
    log_error(e.what());
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
}

}  // namespace envgrid
