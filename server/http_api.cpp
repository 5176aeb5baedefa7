#include "server/http_api.h"

#include <httplib.h>
#include <sys/stat.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <regex>
#include <set>
#include <thread>

#include "common/farm/render_options.h"
#include "common/farm/tile_result.h"
#include "common/lightgrid/grid_blob.h"
#include "common/lightgrid/learn_part_blob.h"
#include "common/render/renderer.h"
#include "common/scene/gltf_loader.h"
#include "common/util/log.h"
#include "common/util/sha256.h"
#include "common/util/utf8.h"
#include "server/dashboard_files.h"
#include "server/event_feed.h"

namespace envgrid {

using json = nlohmann::json;
namespace fs = std::filesystem;

std::string load_or_create_token(const std::string& dir, const std::string& name) {
  fs::path p = fs::path(dir) / name;
  if (fs::exists(p)) {
    std::ifstream f(p);
    std::string t;
    std::getline(f, t);
    if (t.size() < 16) throw std::runtime_error(p.string() + ": token shorter than 16 characters");
    return t;
  }
  std::string t = random_hex(24);
  {
    std::ofstream f(p);
    f << t << "\n";
    if (!f) throw std::runtime_error(p.string() + ": cannot write token");
  }
  ::chmod(p.c_str(), 0600);
  return t;
}

namespace {

constexpr uint64_t kMaxTasksPerJob = 1000000;

bool constant_time_equal(const std::string& a, const std::string& b) {
  if (a.size() != b.size()) return false;
  unsigned char d = 0;
  for (size_t i = 0; i < a.size(); ++i) d |= (unsigned char)(a[i] ^ b[i]);
  return d == 0;
}

void reply_json(httplib::Response& res, int status, const json& body) {
  res.status = status;
  res.set_content(body.dump(), "application/json");
}
void reply_error(httplib::Response& res, int status, const std::string& message) {
  reply_json(res, status, {{"error", message}});
}

// A 405 naming the methods allowed (also as the Allow header).
void reply_method_not_allowed(httplib::Response& res, const std::string& what, const std::set<std::string>& allowed) {
  std::string allow;
  for (const auto& m : allowed) allow += (allow.empty() ? "" : ", ") + m;
  res.set_header("Allow", allow);
  reply_error(res, 405, what + " (allowed: " + allow + ")");
}

// A frame number given as a query parameter: digits only, at most 8 of them.
std::optional<int> frame_number_param(const std::string& text) {
  if (text.empty() || text.size() > 8 || text.find_first_not_of("0123456789") != std::string::npos) return std::nullopt;
  return std::stoi(text);
}

// The reason phrase of the statuses httplib answers by itself.
std::string status_text(int status) {
  switch (status) {
    case 400: return "bad request: the HTTP request could not be parsed";
    case 408: return "request timeout: the client sent nothing for the read timeout";
    case 413: return "payload too large";
    case 414: return "URI too long";
    case 416: return "range not satisfiable";
    case 431: return "request header fields too large";
    default: return "HTTP status " + std::to_string(status);
  }
}

// Files a .gltf or .glb names (buffers, images), read from its JSON.
std::vector<std::string> referenced_uris(const std::vector<uint8_t>& bytes, bool glb) {
  std::string text(bytes.begin(), bytes.end());
  if (glb) {
    if (text.size() < 20 || text.compare(0, 4, "glTF") != 0) throw std::runtime_error("not a binary glTF (bad magic)");
    uint32_t len;
    std::memcpy(&len, text.data() + 12, 4);
    if (size_t(len) + 20 > text.size()) throw std::runtime_error("binary glTF truncated");
    text = text.substr(20, len);
  }
  json j = json::parse(text, nullptr, false);
  if (j.is_discarded() || !j.is_object()) throw std::runtime_error("malformed glTF JSON");
  std::vector<std::string> out;
  for (const char* key : {"buffers", "images"})
    if (j.contains(key) && j[key].is_array())
      for (const auto& e : j[key])
        if (e.is_object() && e.contains("uri") && e["uri"].is_string()) out.push_back(e["uri"].get<std::string>());
  return out;
}

std::string parent_of(const std::string& p) {
  auto k = p.find_last_of('/');
  return k == std::string::npos ? "" : p.substr(0, k + 1);
}

}  // namespace

struct Server::Impl {
  ServerConfig cfg;
  std::unique_ptr<AssetStore> assets;
  std::unique_ptr<JobStore> jobs;
  httplib::Server http;
  // Every route's method and path pattern, as registered by on(): a request whose path matches none is
  // answered 404, one whose path matches but not with its method 405 with Allow, both as JSON errors
  // like every other answer (httplib's own are empty bodies, and 400 for an unknown method).
  struct Route {
    std::string method;
    std::regex pattern;
  };
  std::vector<Route> route_table;
  void on(const std::string& method, const std::string& pattern, httplib::Server::Handler handler) {
    route_table.push_back({method, std::regex(pattern)});
    if (method == "GET") http.Get(pattern, std::move(handler));
    else if (method == "POST") http.Post(pattern, std::move(handler));
    else if (method == "DELETE") http.Delete(pattern, std::move(handler));
    else throw std::logic_error("route method " + method);
  }
  void on(const std::string& method, const std::string& pattern, httplib::Server::HandlerWithContentReader handler) {
    route_table.push_back({method, std::regex(pattern)});
    if (method == "PUT") http.Put(pattern, std::move(handler));
    else if (method == "POST") http.Post(pattern, std::move(handler));
    else throw std::logic_error("route method " + method);
  }
  httplib::Server::HandlerResponse check_route(const httplib::Request& req, httplib::Response& res) const {
    std::set<std::string> allowed;
    for (const Route& r : route_table)
      if (std::regex_match(req.path, r.pattern)) {
        allowed.insert(r.method);
        if (r.method == "GET") allowed.insert("HEAD");
      }
    if (allowed.count(req.method)) return httplib::Server::HandlerResponse::Unhandled;
    if (allowed.empty()) reply_error(res, 404, "no such endpoint: " + req.path + " (proto/openapi.yaml lists them)");
    else reply_method_not_allowed(res, "method " + req.method + " not allowed on " + req.path, allowed);
    return httplib::Server::HandlerResponse::Handled;
  }
  // The dashboard's live feed, shared by every browser that follows GET /v1/events (rebuilt at most
  // twice a second: with 1,000 jobs a rebuild takes about 100 ms). Its job rows leave out the per-frame
  // list (a range of 1,000 frames would resend it each second it renders); a job's page reads it.
  EventFeed events{[this] { return jobs->jobs_json(false)["jobs"]; },
                   [this] { return jobs->workers_json()["workers"]; }};
  std::atomic<uint64_t> bytes_served{0};
  std::atomic<bool> stopping{false};
  std::thread reaper;
  std::mutex assemble_mutex;

  // The state folder's free space, and one error line when storage fails (then at most one a minute
  // while it goes on), not one per refused request.
  uint64_t free_bytes() const {
    std::error_code ec;
    const auto space = fs::space(cfg.state_dir, ec);
    return ec ? 0 : uint64_t(space.available);
  }
  std::mutex storage_mutex;
  double storage_failing_since = 0, storage_logged_at = 0;
  void storage_failed(const std::string& why) {
    std::lock_guard<std::mutex> lock(storage_mutex);
    const double now = now_seconds();
    if (storage_failing_since == 0) storage_failing_since = now;
    if (now - storage_logged_at >= 60) {
      storage_logged_at = now;
      log_error("storage failing: requests that write are refused",
                {{"state_dir", cfg.state_dir},
                 {"reason", why},
                 {"free_bytes", std::to_string(free_bytes())},
                 {"since_s", std::to_string(now - storage_failing_since)}});
    }
  }
  void storage_ok() {
    std::lock_guard<std::mutex> lock(storage_mutex);
    if (storage_failing_since == 0) return;
    log_info("storage writable again",
             {{"state_dir", cfg.state_dir}, {"failed_for_s", std::to_string(now_seconds() - storage_failing_since)}});
    storage_failing_since = storage_logged_at = 0;
  }
  // Empty when there is room for `incoming` more bytes above --min-free-bytes, else why not.
  std::string no_room_for(uint64_t incoming) const {
    const uint64_t free = free_bytes();
    if (free >= cfg.min_free_bytes && free - cfg.min_free_bytes >= incoming) return "";
    return "state folder " + cfg.state_dir + " has " + std::to_string(free) + " bytes free, " +
           (incoming > 0 ? "not enough for " + std::to_string(incoming) + " more above " : "below ") +
           "--min-free-bytes " + std::to_string(cfg.min_free_bytes) + ": free space on the server";
  }

  bool authorized(const httplib::Request& req, bool admin, bool worker) const {
    std::string h = req.get_header_value("Authorization");
    if (h.rfind("Bearer ", 0) != 0) return false;
    std::string t = h.substr(7);
    return (admin && constant_time_equal(t, cfg.admin_token)) || (worker && constant_time_equal(t, cfg.worker_token));
  }

  bool guard(const httplib::Request& req, httplib::Response& res, bool admin, bool worker) {
    if (authorized(req, admin, worker)) return true;
    reply_error(res, 401, req.has_header("Authorization") ? "invalid token for this endpoint" : "missing bearer token");
    return false;
  }

  std::optional<json> body_json(const httplib::Request& req, httplib::Response& res) {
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

  // Fields of a small worker request: strings and numbers with their types checked.
  static std::string field_string(const json& j, const char* key, bool required = true) {
    if (!j.contains(key)) {
      if (required) throw std::invalid_argument(std::string(key) + ": required");
      return "";
    }
    if (!j[key].is_string()) throw std::invalid_argument(std::string(key) + ": must be a string");
    return j[key].get<std::string>();
  }
  static double field_number(const json& j, const char* key, double lo, double hi, double fallback) {
    if (!j.contains(key)) return fallback;
    if (!j[key].is_number()) throw std::invalid_argument(std::string(key) + ": must be a number");
    double v = j[key].get<double>();
    if (!(v >= lo && v <= hi))
      throw std::invalid_argument(std::string(key) + ": " + j[key].dump() + " is outside [" + json(lo).dump() + ", " +
                                  json(hi).dump() + "]");
    return v;
  }
  static int64_t field_integer(const json& j, const char* key, int64_t lo, int64_t hi, int64_t fallback) {
    if (!j.contains(key)) return fallback;
    if (!j[key].is_number_integer()) throw std::invalid_argument(std::string(key) + ": must be an integer");
    // An unsigned value above INT64_MAX is out of any range here (hi is an int64).
    const bool fits = !j[key].is_number_unsigned() || j[key].get<uint64_t>() <= uint64_t(INT64_MAX);
    const int64_t v = fits ? j[key].get<int64_t>() : 0;
    if (!fits || v < lo || v > hi)
      throw std::invalid_argument(std::string(key) + ": " + j[key].dump() + " is outside [" + std::to_string(lo) +
                                  ", " + std::to_string(hi) + "]");
    return v;
  }
  static void only(const json& j, const std::set<std::string>& allowed) {
    for (const auto& [k, v] : j.items())
      if (!allowed.count(k)) throw std::invalid_argument(k + ": unknown field");
  }

  // The bundle must be complete and closed: every file uploaded, every URI of the main file inside it.
  std::string check_bundle(const JobRequest& r) {
    for (const auto& [path, digest] : r.scene.files)
      if (!assets->has(digest)) return "scene.files." + path + ": asset " + digest + " has not been uploaded";
    if (!assets->has(r.env)) return "env: asset " + r.env + " has not been uploaded";
    bool glb = r.scene.main.size() > 4 && r.scene.main.substr(r.scene.main.size() - 4) == ".glb";
    std::vector<std::string> uris;
    try {
      uris = referenced_uris(assets->read(r.scene.files.at(r.scene.main), cfg.max_asset_bytes), glb);
    } catch (const std::exception& e) {
      return "scene.main " + r.scene.main + ": " + e.what();
    }
    const std::string base = parent_of(r.scene.main);
    for (const auto& uri : uris) {
      if (uri.rfind("data:", 0) == 0) {
        if (uri.size() > cfg.max_data_uri_bytes * 4 / 3 + 64)
          return "scene " + r.scene.main + ": a data URI exceeds the size limit";
        continue;
      }
      std::string full = base + uri;
      if (!is_safe_bundle_path(uri) || !is_safe_bundle_path(full))
        return "scene " + r.scene.main + " references '" + uri +
               "', which is outside its bundle (absolute, '..' or a URL): refused";
      if (!r.scene.files.count(full))
        return "scene " + r.scene.main + " references '" + uri + "', which is not in scene.files";
    }
    return "";
  }

  static std::string grid_key(const JobRequest& r) {
    const std::string s = grid_key_inputs(r).dump();
    return sha256_hex(s.data(), s.size());
  }

  // One grid key per frame of the job: the request's learning inputs and, for an animated scene, the
  // frame's pose (SceneAnimation::pose_digest), so that frames where nothing moved share one learning.
  // The animation is read from the bundle laid out in a scratch folder (hard links into the assets).
  std::vector<std::string> frame_grid_keys(const JobRequest& r) {
    const std::string base = grid_key(r);
    const std::vector<int> frames = r.frame_numbers();
    const bool posed = r.frames || r.frame.frame || r.frame.time;
    if (!posed) return std::vector<std::string>(frames.size(), base);
    const fs::path dir = fs::path(cfg.state_dir) / "tmp" / ("bundle-" + random_hex(8));
    SceneAnimation animation;
    try {
      for (const auto& [path, digest] : r.scene.files) {
        const fs::path to = dir / path;
        fs::create_directories(to.parent_path());
        std::error_code ec;
        fs::create_hard_link(assets->path(digest), to, ec);
        if (ec) fs::copy_file(assets->path(digest), to);
      }
      SceneLoadOptions options;
      options.confine_to_folder = true;
      animation = load_gltf_animation((dir / r.scene.main).string(), options);
    } catch (...) {
      std::error_code ec;
      fs::remove_all(dir, ec);
      throw;
    }
    std::error_code ec;
    fs::remove_all(dir, ec);
    std::vector<std::string> keys;
    for (int f : frames) {
      const std::string pose = animation.pose_digest(*r.frame_params(f).animation_time());
      const std::string both = base + ":pose:" + pose;
      keys.push_back(pose.empty() ? base : sha256_hex(both.data(), both.size()));
    }
    return keys;
  }

  std::string validate_result(const std::string& kind, const json& request, const PixelRect& rect,
                              const PathRange& paths, const std::string& digest) {
    if (!assets->has(digest)) return "result " + digest + " has not been uploaded";
    try {
      JobRequest r = job_request_from_json(request);
      auto bytes = assets->read(digest, cfg.max_asset_bytes);
      if (kind == "tile") {
        TileResult t = parse_tile(bytes, "result " + digest);
        if (t.rect.x0 != rect.x0 || t.rect.y0 != rect.y0 || t.rect.x1 != rect.x1 || t.rect.y1 != rect.y1)
          return "tile result " + digest + " covers pixels [" + std::to_string(t.rect.x0) + "," +
                 std::to_string(t.rect.y0) + ")-(" + std::to_string(t.rect.x1) + "," + std::to_string(t.rect.y1) +
                 "), the task [" + std::to_string(rect.x0) + "," + std::to_string(rect.y0) + ")-(" +
                 std::to_string(rect.x1) + "," + std::to_string(rect.y1) + ")";
        if (t.frame_width != r.frame.width || t.frame_height != r.frame.height || t.spp != r.frame.spp ||
            t.seed != r.frame.seed)
          return "tile result " + digest + " was rendered for other frame parameters (width, height, spp or seed)";
      } else if (kind == "learn_part") {
        // The provenance is checked where the scene and map are loaded: by the merge.
        LearnPartInfo info = inspect_learn_part(bytes, "result " + digest);
        if (info.path_begin != paths.begin || info.path_end != paths.end || info.total_paths != r.frame.learn_paths)
          return "learning part " + digest + " covers paths [" + std::to_string(info.path_begin) + ", " +
                 std::to_string(info.path_end) + ") of " + std::to_string(info.total_paths) + ", the task [" +
                 std::to_string(paths.begin) + ", " + std::to_string(paths.end) + ") of " +
                 std::to_string(r.frame.learn_paths);
        if (info.cells != uint64_t(r.frame.grid_x) * uint64_t(r.frame.grid_y) ||
            info.tiles != uint64_t(r.frame.tiles_u) * uint64_t(r.frame.tiles_v))
          return "learning part " + digest + " has other grid or tile counts than the job";
      } else {
        GridProvenance p;
        parse_grid_blob(bytes, &p, "result " + digest);
        if (p.grid.x != r.frame.grid_x || p.grid.y != r.frame.grid_y || p.tiles_u != r.frame.tiles_u ||
            p.tiles_v != r.frame.tiles_v || p.image_width != r.frame.width || p.image_height != r.frame.height ||
            p.learn_max_depth != r.frame.max_depth || gi_name(p.gi) != r.frame.gi)
          return "light-grid blob " + digest +
                 " was learned for other parameters (grid, tiles, image size or max depth)";
      }
    } catch (const std::exception& e) {
      return e.what();
    }
    return "";
  }

  // The state folder's sizes for /metrics: the database (with its journal), the assets (a walk of
  // the store, cached for 30 s so that scrapes of a large store stay cheap) and the free space.
  struct StorageSizes {
    uint64_t database = 0, assets = 0, asset_files = 0, free = 0;
  };
  std::mutex sizes_mutex;
  StorageSizes cached_sizes;
  std::chrono::steady_clock::time_point sizes_at{};
  StorageSizes storage_sizes() {
    std::lock_guard<std::mutex> lock(sizes_mutex);
    const auto now = std::chrono::steady_clock::now();
    std::error_code ec;
    if (sizes_at == std::chrono::steady_clock::time_point{} || now - sizes_at > std::chrono::seconds(30)) {
      StorageSizes s;
      for (const char* name : {"state.sqlite", "state.sqlite-wal", "state.sqlite-journal"}) {
        const auto n = fs::file_size(fs::path(cfg.state_dir) / name, ec);
        if (!ec) s.database += n;
      }
      for (fs::recursive_directory_iterator it(fs::path(cfg.state_dir) / "assets", ec), end; !ec && it != end;
           it.increment(ec)) {
        if (!it->is_regular_file(ec)) continue;
        const auto n = it->file_size(ec);
        if (!ec) {
          s.assets += n;
          ++s.asset_files;
        }
      }
      cached_sizes = s;
      sizes_at = now;
    }
    cached_sizes.free = free_bytes();
    return cached_sizes;
  }

  Image assemble_image(const std::string& job_id, int frame, int width, int height) {
    return assemble_image(jobs->finished_tiles(job_id, frame), width, height);
  }
  Image assemble_image(const std::vector<TileRecord>& tiles, int width, int height) {
    Image img(width, height);
    for (const auto& t : tiles) {
      TileResult tr = parse_tile(assets->read(t.result, cfg.max_asset_bytes), t.result);
      img.paste(tr.rect, tr.rgba);
    }
    return img;
  }

  // Live previews: the last PNG made for each (job, frame, width, exposure), kept while the frame's count
  // of finished tiles stays the same (a done tile is final and its result never changes), so browsers
  // following a job share one assembly and encoding per tile that comes in.
  struct CachedPreview {
    size_t tiles = 0;
    std::string png;
    uint64_t used = 0;
  };
  static constexpr size_t kPreviewsKept = 32;
  // Drops the entry of `cache` (values with a `used` stamp) used longest ago.
  template <class Map>
  static void drop_least_recently_used(Map& cache) {
    auto oldest = cache.begin();
    for (auto it = cache.begin(); it != cache.end(); ++it)
      if (it->second.used < oldest->second.used) oldest = it;
    cache.erase(oldest);
  }
  std::mutex preview_mutex;
  std::map<std::string, CachedPreview> previews;
  uint64_t preview_clock = 0;
  // The frames being previewed, assembled as their tiles come in: a preview pastes only the tiles that
  // arrived since the last one (reading every tile's result each time was most of a large frame's
  // preview). At most kCanvasBytes in all, the least recently previewed going first.
  struct Canvas {
    Image image;
    std::set<std::string> pasted;  // the tile results in it
    uint64_t used = 0;
  };
  static constexpr size_t kCanvasBytes = size_t(256) << 20;
  std::map<std::string, Canvas> canvases;  // under preview_mutex

  // The preview's pixels: the frame so far (at `thumbnail` pixels wide when > 0).
  Image preview_pixels(const std::string& job_id, int frame, int width, int height,
                       const std::vector<TileRecord>& tiles, int thumbnail) {
    const size_t bytes = size_t(width) * height * 4 * sizeof(float);
    if (bytes > kCanvasBytes) {  // too large to keep: assembled for this preview alone
      Image img = assemble_image(tiles, width, height);
      return thumbnail > 0 ? shrunk_to_width(img, thumbnail) : img;
    }
    std::lock_guard<std::mutex> lock(preview_mutex);
    Canvas& c = canvases[job_id + "#" + std::to_string(frame)];
    if (c.image.width != width || c.image.height != height) c = Canvas{Image(width, height), {}, 0};
    for (const auto& t : tiles) {
      if (c.pasted.count(t.result)) continue;
      TileResult tr = parse_tile(assets->read(t.result, cfg.max_asset_bytes), t.result);
      c.image.paste(tr.rect, tr.rgba);
      c.pasted.insert(t.result);
    }
    c.used = ++preview_clock;
    Image out = thumbnail > 0 ? shrunk_to_width(c.image, thumbnail) : c.image;
    auto canvas_bytes = [&] {
      size_t total = 0;
      for (const auto& [key, canvas] : canvases) total += canvas.image.rgba.size() * sizeof(float);
      return total;
    };
    // The one just used is the most recent: it is never the one dropped.
    while (canvas_bytes() > kCanvasBytes && canvases.size() > 1) drop_least_recently_used(canvases);
    return out;
  }

  // The frame's entry in the job's JSON.
  static const json* frame_entry(const json& job, int frame) {
    for (const auto& f : job["frames"])
      if (f["frame"].get<int64_t>() == frame) return &f;
    return nullptr;
  }

  void assemble(const std::string& job_id, int frame) {
    std::lock_guard<std::mutex> lock(assemble_mutex);
    try {
      auto j = jobs->job_json(job_id);
      if (!j) return;
      const json* f = frame_entry(*j, frame);
      if (!f || (*f)["state"] != "assembling") return;
      JobRequest r = job_request_from_json((*j)["request"]);
      Image img = assemble_image(job_id, frame, r.frame.width, r.frame.height);
      std::string workers;
      for (const auto& w : (*j)["workers"]) {
        if (!workers.empty()) workers += ",";
        workers += w.get<std::string>();
      }
      ImageMetadata meta = {{"spp", std::to_string(r.frame.spp)},
                            {"seed", std::to_string(r.frame.seed)},
                            {"sampler", r.frame.sampler},
                            {"maxDepth", std::to_string(r.frame.max_depth)},
                            {"gi", r.frame.gi},
                            {"rendererVersion", ENVGRID_VERSION},
                            {"sceneDigest", r.scene.files.at(r.scene.main)},
                            {"envDigest", r.env},
                            {"jobId", job_id},
                            {"tileCount", std::to_string((*f)["tiles_total"].get<int64_t>())},
                            {"workers", workers}};
      for (const auto& [key, value] : animation_metadata(r.frame_params(frame))) meta.push_back({key, value});
      if (!(*f)["grid"]["digest"].is_null()) meta.push_back({"gridDigest", (*f)["grid"]["digest"].get<std::string>()});
      // What the scene uses that the render left out, as the local render's EXR says it (the workers
      // loaded the same file; reading its JSON again here keeps the task results as they are).
      try {
        const auto ignored = ignored_gltf_extensions_in_file(assets->path(r.scene.files.at(r.scene.main)));
        if (!ignored.empty()) meta.push_back({"ignored", ignored_summary(ignored)});
      } catch (const std::exception& e) {
        log_warn("cannot list the scene's ignored extensions for the EXR", {{"job", job_id}, {"error", e.what()}});
      }
      // Learning's time, on the frame that learned (a frame that reused a grid names the frame it came from).
      const json& grid = (*f)["grid"];
      if (!(*f)["learn_seconds"].is_null())
        meta.push_back({"learnSeconds", std::to_string((*f)["learn_seconds"].get<double>())});
      else if (!r.frames && !(*j)["learn_seconds"].is_null())
        meta.push_back({"learnSeconds", std::to_string((*j)["learn_seconds"].get<double>())});
      if (r.frames && grid["learned_by_frame"].is_number() && grid["learned_by_frame"].get<int64_t>() != frame)
        meta.push_back({"gridFromFrame", std::to_string(grid["learned_by_frame"].get<int64_t>())});
      fs::path tmp = fs::path(cfg.state_dir) / "tmp";
      fs::create_directories(tmp);
      std::string path = (tmp / (job_id + "-" + std::to_string(frame) + ".exr")).string();
      write_exr(path, img, meta);
      auto bytes = read_file_bytes(path);
      std::string digest = sha256_hex(bytes.data(), bytes.size());
      assets->put_bytes(digest, bytes.data(), bytes.size());
      fs::remove(path);
      jobs->set_assembled(job_id, frame, digest);
    } catch (const std::exception& e) {
      jobs->set_frame_failed(job_id, frame, std::string("assembly failed: ") + e.what());
    }
  }

  // Retention: the jobs that ended more than retention_days ago, then every asset that no remaining job
  // references and that nobody uploaded, fetched or asked for within the same period.
  double next_retention_sweep = 0;
  void retention_sweep() {
    if (cfg.retention_days <= 0) return;
    const double now = now_seconds(), period = cfg.retention_days * 86400.0;
    if (now < next_retention_sweep) return;
    next_retention_sweep = now + std::clamp(period / 10, 1.0, 3600.0);
    const double before = now - period;
    const auto kept = jobs->delete_jobs_ended_before(before);
    uint64_t files = 0, bytes = 0;
    assets->for_each([&](const std::string& digest, double mtime, uint64_t size) {
      if (kept.referenced.count(digest) || mtime >= before) return;
      if (assets->remove(digest)) {
        ++files;
        bytes += size;
      }
    });
    if (kept.deleted_jobs.empty() && files == 0) return;
    jobs->add_counter("retention_jobs_deleted", int64_t(kept.deleted_jobs.size()));
    jobs->add_counter("retention_assets_deleted", int64_t(files));
    log_info("retention: deleted jobs and the assets only they used",
             {{"jobs", std::to_string(kept.deleted_jobs.size())},
              {"assets", std::to_string(files)},
              {"bytes", std::to_string(bytes)},
              {"retention_days", std::to_string(cfg.retention_days)}});
  }

  void routes();
};

void Server::Impl::routes() {
  on("GET", "/healthz", [](const httplib::Request&, httplib::Response& res) { res.set_content("ok\n", "text/plain"); });
  on("GET", "/readyz", [this](const httplib::Request&, httplib::Response& res) {
    if (stopping) return reply_json(res, 503, {{"ready", false}, {"reason", "draining"}});
    if (!assets->writable()) return reply_json(res, 503, {{"ready", false}, {"reason", "storage not writable"}});
    if (const std::string full = no_room_for(0); !full.empty())
      return reply_json(res, 503, {{"ready", false}, {"reason", full}});
    try {
      jobs->metrics();
    } catch (const std::exception& e) {
      return reply_json(res, 503, {{"ready", false}, {"reason", e.what()}});
    }
    reply_json(res, 200, {{"ready", true}});
  });
  on("GET", "/metrics", [this](const httplib::Request&, httplib::Response& res) {
    json m = jobs->metrics();
    std::string out = "# TYPE envgrid_jobs gauge\n";
    for (const char* s : {"queued", "learning", "rendering", "assembling", "completed", "failed", "canceled"})
      out += "envgrid_jobs{state=\"" + std::string(s) + "\"} " + std::to_string(m["jobs"].value(s, 0)) + "\n";
    out += "# TYPE envgrid_tasks gauge\n";
    for (const char* s : {"blocked", "queued", "leased", "done", "failed", "canceled"})
      out += "envgrid_tasks{state=\"" + std::string(s) + "\"} " + std::to_string(m["tasks"].value(s, 0)) + "\n";
    out += "# TYPE envgrid_workers gauge\nenvgrid_workers " + std::to_string(m["workers"].get<int64_t>()) + "\n";
    out += "# TYPE envgrid_lease_expiries_total counter\nenvgrid_lease_expiries_total " +
           std::to_string(m["counters"].value("lease_expiries", 0)) + "\n";
    out += "# TYPE envgrid_grid_cache_hits_total counter\nenvgrid_grid_cache_hits_total " +
           std::to_string(m["counters"].value("grid_cache_hits", 0)) + "\n";
    for (const char* c : {"grids_reused_between_frames", "retention_jobs_deleted", "retention_assets_deleted"})
      out += std::string("# TYPE envgrid_") + c + "_total counter\nenvgrid_" + c + "_total " +
             std::to_string(m["counters"].value(c, 0)) + "\n";
    out += "# TYPE envgrid_bytes_served_total counter\nenvgrid_bytes_served_total " +
           std::to_string(bytes_served.load()) + "\n";
    const StorageSizes sizes = storage_sizes();
    out += "# TYPE envgrid_database_bytes gauge\nenvgrid_database_bytes " + std::to_string(sizes.database) + "\n";
    out += "# TYPE envgrid_assets_bytes gauge\nenvgrid_assets_bytes " + std::to_string(sizes.assets) + "\n";
    out += "# TYPE envgrid_assets_count gauge\nenvgrid_assets_count " + std::to_string(sizes.asset_files) + "\n";
    out += "# TYPE envgrid_state_free_bytes gauge\nenvgrid_state_free_bytes " + std::to_string(sizes.free) + "\n";
    res.set_content(out, "text/plain; version=0.0.4");
  });

  // For autoscalers (KEDA's metrics-api scaler, a cron script): the work waiting and running, in JSON.
  on("GET", "/v1/queue", [this](const httplib::Request&, httplib::Response& res) {
    json m = jobs->metrics();
    const json& t = m["tasks"];
    const json& j = m["jobs"];
    reply_json(res, 200,
               {{"tasks_queued", t.value("queued", int64_t(0))},
                {"tasks_blocked", t.value("blocked", int64_t(0))},
                {"tasks_running", t.value("leased", int64_t(0))},
                {"jobs_active", j.value("queued", int64_t(0)) + j.value("learning", int64_t(0)) +
                                    j.value("rendering", int64_t(0)) + j.value("assembling", int64_t(0))},
                {"workers", m["workers"]}});
  });

  // The dashboard (server/dashboard/, built in): its files carry no data and need no token; every
  // request the page makes sends the admin token it asked for.
  auto serve_dashboard = [](const std::string& name, httplib::Response& res) {
    const DashboardFile* f = find_dashboard_file(name);
    if (!f) return reply_error(res, 404, "the dashboard has no file " + name);
    res.set_header("Cache-Control", "no-cache");
    res.set_header("Content-Security-Policy", "default-src 'self'; img-src 'self' blob:; style-src 'self'");
    res.set_content(reinterpret_cast<const char*>(f->data), f->size, f->content_type);
  };
  on("GET", "/",
     [serve_dashboard](const httplib::Request&, httplib::Response& res) { serve_dashboard("index.html", res); });
  on("GET", R"(/dashboard/([^/]+))",
     [serve_dashboard](const httplib::Request& req, httplib::Response& res) { serve_dashboard(req.matches[1], res); });
  // The contract itself, for tools that read it from the server they talk to (no token: it is public).
  on("GET", "/v1/openapi.yaml",
     [serve_dashboard](const httplib::Request&, httplib::Response& res) { serve_dashboard("openapi.yaml", res); });
  // Live state for the dashboard as Server-Sent Events: the whole state, then every second what changed
  // (server/event_feed.h). Each stream holds one connection thread, so it ends after max_seconds (the
  // page reconnects); behind nginx, X-Accel-Buffering passes events through unbuffered.
  on("GET", "/v1/events", [this](const httplib::Request& req, httplib::Response& res) {
    if (!guard(req, res, true, false)) return;
    double max_seconds = 600;
    if (req.has_param("max_seconds")) {
      const std::string v = req.get_param_value("max_seconds");
      char* end = nullptr;
      max_seconds = std::strtod(v.c_str(), &end);
      if (v.empty() || *end != '\0' || !(max_seconds >= 1 && max_seconds <= 3600))
        return reply_error(res, 400, "max_seconds: '" + v + "' is not a number of seconds in [1, 3600]");
    }
    res.set_header("Cache-Control", "no-store");
    res.set_header("X-Accel-Buffering", "no");
    const double until = now_seconds() + max_seconds;
    auto seen = std::make_shared<uint64_t>(0);
    res.set_chunked_content_provider("text/event-stream", [this, until, seen](size_t, httplib::DataSink& sink) {
      if (stopping || now_seconds() > until) {
        sink.done();
        return true;
      }
      // The whole state first, then what changed; a comment when nothing did (a dead client shows up
      // as a failed write).
      std::string event = events.next_event(seen.get());
      if (event.empty()) event = ": no change\n\n";
      if (!sink.write(event.data(), event.size())) return false;
      for (int i = 0; i < 10 && !stopping; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(100));
      return true;
    });
  });
  // A reverse proxy that caches assets asks this before serving a cached one (deploy/nginx/envgrid.conf).
  on("GET", "/v1/auth/check", [this](const httplib::Request& req, httplib::Response& res) {
    if (!guard(req, res, true, true)) return;
    res.status = 204;
  });
  // Any last segment reaches the handlers, so a malformed digest is told so (400), not "no such endpoint".
  const std::string asset_re = R"(/v1/assets/([^/]+))";
  on("GET", asset_re, [this](const httplib::Request& req, httplib::Response& res) {
    if (!guard(req, res, true, true)) return;
    std::string d = req.matches[1];
    if (!is_sha256_hex(d)) return reply_error(res, 400, "digest: '" + d + "' is not 64 lowercase hex characters");
    auto size = assets->size(d);
    if (!size) return reply_error(res, 404, "asset " + d + " not found");
    assets->touch(d);  // wanted now: retention keeps it for another period
    auto file = std::make_shared<std::ifstream>(assets->path(d), std::ios::binary);
    res.set_header("ETag", "\"" + d + "\"");
    res.set_header("Cache-Control", "public, max-age=31536000, immutable");
    res.set_content_provider(size_t(*size), "application/octet-stream",
                             [this, file](size_t offset, size_t length, httplib::DataSink& sink) {
                               std::vector<char> buf(std::min<size_t>(length, 1 << 20));
                               file->seekg(std::streamoff(offset));
                               file->read(buf.data(), std::streamsize(buf.size()));
                               size_t n = size_t(file->gcount());
                               if (n == 0) return false;
                               sink.write(buf.data(), n);
                               bytes_served += n;
                               return true;
                             });
  });
  on("PUT", asset_re,
     [this](const httplib::Request& req, httplib::Response& res, const httplib::ContentReader& reader) {
       if (!guard(req, res, true, true)) return;
       std::string d = req.matches[1];
       if (!is_sha256_hex(d)) return reply_error(res, 400, "digest: '" + d + "' is not 64 lowercase hex characters");
       if (!assets->has(d)) {
         const std::string full =
             no_room_for(std::strtoull(req.get_header_value("Content-Length").c_str(), nullptr, 10));
         if (!full.empty()) {
           storage_failed(full);
           return reply_error(res, 507, full);
         }
       }
       auto result =
           assets->put_stream(d, cfg.max_asset_bytes, [&](const std::function<bool(const char*, size_t)>& sink) {
             return reader([&](const char* data, size_t len) { return sink(data, len); });
           });
       switch (result) {
         case AssetStore::PutResult::stored:
           storage_ok();
           return reply_json(res, 201, {{"digest", d}, {"size", *assets->size(d)}, {"stored", true}});
         case AssetStore::PutResult::already_present:
           assets->touch(d);
           return reply_json(res, 200, {{"digest", d}, {"size", *assets->size(d)}, {"stored", false}});
         case AssetStore::PutResult::digest_mismatch: return reply_error(res, 422, "body does not hash to " + d);
         case AssetStore::PutResult::too_large:
           return reply_error(res, 413, "asset larger than " + std::to_string(cfg.max_asset_bytes) + " bytes");
         case AssetStore::PutResult::no_space: {
           const std::string why = "state folder " + cfg.state_dir + " is full (" + assets->last_error() + ")";
           storage_failed(why);
           return reply_error(res, 507, why);
         }
         default: {
           // A body that ended early is the client's; a failed write is the server's, and logged.
           const std::string why = assets->last_error();
           if (why == std::strerror(0)) return reply_error(res, 400, "upload ended before its body was complete");
           storage_failed(why);
           return reply_error(res, 500, "storage error: " + why);
         }
       }
     });

  on("POST", "/v1/jobs", [this](const httplib::Request& req, httplib::Response& res) {
    if (!guard(req, res, true, false)) return;
    auto body = body_json(req, res);
    if (!body) return;
    JobRequest r;
    try {
      r = job_request_from_json(*body);
    } catch (const UnprocessableRequest& e) {
      return reply_error(res, 422, e.what());
    } catch (const std::exception& e) {
      return reply_error(res, 400, e.what());
    }
    std::string refused = check_bundle(r);
    if (!refused.empty()) {
      log_warn("job refused", {{"reason", refused}});
      return reply_error(res, 422, refused);
    }
    // A job's tasks are created in one transaction that holds the store: bound it (5000 frames of 80 tiles took 7 s on
    // a 2-core machine).
    const uint64_t tasks = uint64_t(r.frame_numbers().size()) *
                           uint64_t(split_into_buckets(r.frame.width, r.frame.height, r.frame.bucket).size());
    if (tasks > kMaxTasksPerJob)
      return reply_error(res, 422,
                         "frames: " + std::to_string(r.frame_numbers().size()) + " frames x " +
                             std::to_string(tasks / r.frame_numbers().size()) + " tiles = " + std::to_string(tasks) +
                             " tile tasks, more than the " + std::to_string(kMaxTasksPerJob) +
                             " a job may have: split the range into several jobs or raise bucket");
    std::vector<std::string> keys;
    try {
      keys = frame_grid_keys(r);
    } catch (const std::exception& e) {
      // The scene's animation is refused (a bad channel): the job would fail on every worker.
      log_warn("job refused", {{"reason", e.what()}});
      return reply_error(res, 422, e.what());
    }
    std::string id = jobs->create_job(r, keys);
    reply_json(res, 201, *jobs->job_json(id));
  });
  on("GET", "/v1/jobs", [this](const httplib::Request& req, httplib::Response& res) {
    if (!guard(req, res, true, false)) return;
    reply_json(res, 200, jobs->jobs_json());
  });
  on("GET", R"(/v1/jobs/([^/]+))", [this](const httplib::Request& req, httplib::Response& res) {
    if (!guard(req, res, true, false)) return;
    auto j = jobs->job_json(req.matches[1]);
    if (!j) return reply_error(res, 404, "job " + std::string(req.matches[1]) + " not found");
    reply_json(res, 200, *j);
  });
  on("POST", R"(/v1/jobs/([^/]+)/cancel)", [this](const httplib::Request& req, httplib::Response& res) {
    if (!guard(req, res, true, false)) return;
    int s = jobs->cancel_job(req.matches[1]);
    if (s == 404) return reply_error(res, 404, "job " + std::string(req.matches[1]) + " not found");
    if (s == 409) return reply_error(res, 409, "job " + std::string(req.matches[1]) + " already finished");
    reply_json(res, 200, *jobs->job_json(req.matches[1]));
  });
  // The dashboard's actions, through the same API as the CLI: pause / resume leasing, requeue failed
  // tiles, delete an ended job.
  auto job_action_error = [](httplib::Response& res, int s, const std::string& id, const std::string& why) {
    if (s == 404) return reply_error(res, 404, "job " + id + " not found");
    return reply_error(res, 409, "job " + id + " " + why);
  };
  for (const bool pause : {true, false})
    on("POST", pause ? R"(/v1/jobs/([^/]+)/pause)" : R"(/v1/jobs/([^/]+)/resume)",
       [this, pause, job_action_error](const httplib::Request& req, httplib::Response& res) {
         if (!guard(req, res, true, false)) return;
         const std::string id = req.matches[1];
         const int s = jobs->set_paused(id, pause);
         if (s != 200) return job_action_error(res, s, id, "has ended: nothing to pause or resume");
         reply_json(res, 200, *jobs->job_json(id));
       });
  on("POST", R"(/v1/jobs/([^/]+)/requeue-failed)",
     [this, job_action_error](const httplib::Request& req, httplib::Response& res) {
       if (!guard(req, res, true, false)) return;
       const std::string id = req.matches[1];
       int64_t requeued = 0;
       const int s = jobs->requeue_failed(id, &requeued);
       if (s != 200) return job_action_error(res, s, id, "was canceled");
       reply_json(res, 200, {{"job_id", id}, {"tasks_requeued", requeued}, {"job", *jobs->job_json(id)}});
     });
  on("DELETE", R"(/v1/jobs/([^/]+))", [this, job_action_error](const httplib::Request& req, httplib::Response& res) {
    if (!guard(req, res, true, false)) return;
    const std::string id = req.matches[1];
    const int s = jobs->delete_job(id);
    if (s != 200) return job_action_error(res, s, id, "has not ended: cancel it first");
    reply_json(res, 200, {{"job_id", id}, {"deleted", true}});
  });
  on("GET", R"(/v1/jobs/([^/]+)/tasks)", [this](const httplib::Request& req, httplib::Response& res) {
    if (!guard(req, res, true, false)) return;
    std::optional<int> frame;
    if (req.has_param("frame")) {
      frame = frame_number_param(req.get_param_value("frame"));
      if (!frame) return reply_error(res, 400, "frame: '" + req.get_param_value("frame") + "' is not a frame number");
    }
    auto t = jobs->tasks_json(req.matches[1], frame);
    if (!t) return reply_error(res, 404, "job " + std::string(req.matches[1]) + " not found");
    reply_json(res, 200, *t);
  });
  on("GET", "/v1/workers", [this](const httplib::Request& req, httplib::Response& res) {
    if (!guard(req, res, true, false)) return;
    reply_json(res, 200, jobs->workers_json());
  });
  // Any id but "register", whose path is the registration's (POST only).
  on("DELETE", R"(/v1/workers/((?!register$)[^/]+))", [this](const httplib::Request& req, httplib::Response& res) {
    if (!guard(req, res, true, false)) return;
    const std::string id = req.matches[1];
    int64_t requeued = 0;
    if (jobs->remove_worker(id, &requeued) != 200) return reply_error(res, 404, "unknown worker " + id);
    reply_json(res, 200, {{"worker_id", id}, {"removed", true}, {"tasks_requeued", requeued}});
  });
  // A still job's image, or one frame's of a range job (/v1/jobs/{id}/frames/{n}/image.exr).
  auto serve_image = [this](const std::string& id, std::optional<int> frame, httplib::Response& res) {
    auto j = jobs->job_json(id);
    if (!j) return reply_error(res, 404, "job " + id + " not found");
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
    if ((*f)["state"] != "completed")
      return reply_error(res, 409,
                         (range ? "frame " + std::to_string(*frame) : "job") + " is " +
                             (range ? (*f)["state"].get<std::string>() : (*j)["state"].get<std::string>()) +
                             ", not completed");
    auto bytes = assets->read((*f)["image_digest"].get<std::string>(), cfg.max_asset_bytes);
    bytes_served += bytes.size();
    res.set_content(std::string(bytes.begin(), bytes.end()), "image/x-exr");
  };
  on("GET", R"(/v1/jobs/([^/]+)/image\.exr)", [this, serve_image](const httplib::Request& req, httplib::Response& res) {
    if (!guard(req, res, true, false)) return;
    serve_image(req.matches[1], std::nullopt, res);
  });
  on("GET", R"(/v1/jobs/([^/]+)/frames/(\d{1,8})/image\.exr)",
     [this, serve_image](const httplib::Request& req, httplib::Response& res) {
       if (!guard(req, res, true, false)) return;
       serve_image(req.matches[1], std::stoi(req.matches[2]), res);
     });
  on("GET", R"(/v1/jobs/([^/]+)/preview\.png)", [this](const httplib::Request& req, httplib::Response& res) {
    if (!guard(req, res, true, false)) return;
    auto j = jobs->job_json(req.matches[1]);
    if (!j) return reply_error(res, 404, "job " + std::string(req.matches[1]) + " not found");
    float exposure = req.has_param("exposure") ? std::strtof(req.get_param_value("exposure").c_str(), nullptr) : 0.0f;
    if (!std::isfinite(exposure)) exposure = 0.0f;
    int thumbnail = 0;  // 0: the frame's own width
    if (req.has_param("width")) {
      const std::string text = req.get_param_value("width");
      char* end = nullptr;
      const long n = std::strtol(text.c_str(), &end, 10);
      if (text.empty() || *end != '\0' || n < 1 || n > 65536)
        return reply_error(res, 400, "width: '" + text + "' is not a whole number of pixels in [1, 65536]");
      thumbnail = int(n);
    }
    // ?frame=N for a range job (default: its first frame).
    int frame = (*j)["frames"].empty() ? 0 : int((*j)["frames"][0]["frame"].get<int64_t>());
    if (req.has_param("frame")) {
      const std::string text = req.get_param_value("frame");
      char* end = nullptr;
      const long n = std::strtol(text.c_str(), &end, 10);
      if (text.empty() || *end != '\0' || n < 0 || n > 10000000 || !frame_entry(*j, int(n)))
        return reply_error(res, 404, "frame: job " + std::string(req.matches[1]) + " has no frame '" + text + "'");
      frame = int(n);
    }
    try {
      JobRequest r = job_request_from_json((*j)["request"]);
      if (thumbnail >= r.frame.width) thumbnail = 0;
      const std::string id = req.matches[1];
      const auto tiles = jobs->finished_tiles(id, frame);
      const std::string key =
          id + "#" + std::to_string(frame) + "#" + std::to_string(thumbnail) + "#" + std::to_string(exposure);
      std::string png;
      {
        std::lock_guard<std::mutex> lock(preview_mutex);
        auto it = previews.find(key);
        if (it != previews.end() && it->second.tiles == tiles.size()) {
          it->second.used = ++preview_clock;
          png = it->second.png;
        }
      }
      if (png.empty()) {
        const Image img = preview_pixels(id, frame, r.frame.width, r.frame.height, tiles, thumbnail);
        // The scratch folder (first made by an assembly): a preview before any frame is assembled needs it
        // too (it answered 500 until the first frame completed).
        fs::create_directories(fs::path(cfg.state_dir) / "tmp");
        std::string path = (fs::path(cfg.state_dir) / "tmp" / (id + "-" + random_hex(4) + ".png")).string();
        write_preview_png(path, img, exposure, 1);
        auto bytes = read_file_bytes(path);
        fs::remove(path);
        png.assign(bytes.begin(), bytes.end());
        std::lock_guard<std::mutex> lock(preview_mutex);
        previews[key] = {tiles.size(), png, ++preview_clock};
        while (previews.size() > kPreviewsKept) drop_least_recently_used(previews);
      }
      bytes_served += png.size();
      res.set_content(png, "image/png");
    } catch (const std::exception& e) {
      reply_error(res, 500, e.what());
    }
  });

  on("POST", "/v1/workers/register", [this](const httplib::Request& req, httplib::Response& res) {
    if (!guard(req, res, false, true)) return;
    auto body = body_json(req, res);
    if (!body) return;
    try {
      only(*body, {"name", "threads", "version"});
      std::string name = field_string(*body, "name");
      if (name.empty() || utf8_length(name) > 128) throw std::invalid_argument("name: 1 to 128 characters");
      int threads = int(field_integer(*body, "threads", 1, 1024, 1));
      const std::string version = field_string(*body, "version", false);
      if (utf8_length(version) > 64) throw std::invalid_argument("version: at most 64 characters");
      reply_json(res, 200, {{"worker_id", jobs->register_worker(name, threads, version)}});
    } catch (const std::invalid_argument& e) {
      reply_error(res, 400, e.what());
    }
  });
  on("POST", R"(/v1/workers/([^/]+)/lease)", [this](const httplib::Request& req, httplib::Response& res) {
    if (!guard(req, res, false, true)) return;
    // The body carries nothing yet, but it must be what the contract says: an empty JSON object, or none.
    const auto body = body_json(req, res);
    if (!body) return;
    if (!body->empty()) return reply_error(res, 400, body->begin().key() + ": unknown field");
    std::string worker = req.matches[1];
    const JobStore::WorkerState state = jobs->worker_state(worker);
    if (state == JobStore::WorkerState::unknown)
      return reply_error(res, 403, "worker " + worker + " is not registered");
    if (state == JobStore::WorkerState::draining)
      return reply_error(res, 410, "worker " + worker + " is draining: no new tasks");
    auto t = jobs->lease(worker);
    if (!t) {
      res.status = 204;
      return;
    }
    json task = {{"task_id", t->task_id},
                 {"lease_id", t->lease_id},
                 {"lease_seconds", cfg.lease.lease_seconds},
                 {"kind", t->kind},
                 {"job_id", t->job_id},
                 {"job", t->job},
                 {"frame", t->frame},
                 {"grid_digest", t->grid_digest.empty() ? json(nullptr) : json(t->grid_digest)}};
    if (t->kind == "tile")
      task["rect"] = {{"x0", t->rect.x0}, {"y0", t->rect.y0}, {"x1", t->rect.x1}, {"y1", t->rect.y1}};
    if (t->kind == "learn_part") task["paths"] = {{"begin", t->paths.begin}, {"end", t->paths.end}};
    if (t->kind == "learn" && !t->parts.empty()) task["parts"] = t->parts;  // none: a job created before split learning
    reply_json(res, 200, task);
  });
  on("POST", R"(/v1/workers/([^/]+)/drain)", [this](const httplib::Request& req, httplib::Response& res) {
    if (!guard(req, res, true, false)) return;
    std::string worker = req.matches[1];
    if (!jobs->drain_worker(worker)) return reply_error(res, 404, "unknown worker " + worker);
    reply_json(res, 200, {{"worker_id", worker}, {"draining", true}});
  });
  on("POST", R"(/v1/tasks/([^/]+)/(heartbeat|complete|fail))",
     [this](const httplib::Request& req, httplib::Response& res) {
       if (!guard(req, res, false, true)) return;
       auto body = body_json(req, res);
       if (!body) return;
       const std::string task = req.matches[1], verb = req.matches[2];
       try {
         if (verb == "heartbeat") {
           only(*body, {"worker_id", "lease_id", "progress"});
           int s = jobs->heartbeat(task, field_string(*body, "worker_id"), field_string(*body, "lease_id"),
                                   field_number(*body, "progress", 0, 1, 0));
           if (s == 200) return reply_json(res, 200, {{"continue", true}});
           return reply_error(res, s,
                              (s == 404   ? "unknown task "
                               : s == 410 ? "job canceled, task "
                                          : "lease lost on task ") +
                                  task);
         }
         if (verb == "complete") {
           only(*body, {"worker_id", "lease_id", "result", "seconds", "samples"});
           std::string result = field_string(*body, "result");
           if (!is_sha256_hex(result)) throw std::invalid_argument("result: must be a SHA-256 digest");
           auto c = jobs->complete(
               task, field_string(*body, "worker_id"), field_string(*body, "lease_id"), result,
               field_number(*body, "seconds", 0, 1e9, 0), field_integer(*body, "samples", 0, 1000000000000000000, 0),
               [this](const std::string& k, const json& r, const PixelRect& rect, const PathRange& paths,
                      const std::string& d) { return validate_result(k, r, rect, paths, d); });
           if (!c.job_ready_to_assemble.empty()) assemble(c.job_ready_to_assemble, c.frame);
           if (c.status == 200) return reply_json(res, 200, json::object());
           return reply_error(res, c.status, c.message);
         }
         only(*body, {"worker_id", "lease_id", "message"});
         int s = jobs->fail(task, field_string(*body, "worker_id"), field_string(*body, "lease_id"),
                            field_string(*body, "message"));
         if (s == 200) return reply_json(res, 200, json::object());
         reply_error(res, s, (s == 404 ? "unknown task " : "lease lost on task ") + task);
       } catch (const std::invalid_argument& e) {
         reply_error(res, 400, e.what());
       }
     });
  http.set_pre_routing_handler(
      [this](const httplib::Request& req, httplib::Response& res) { return check_route(req, res); });
  // Answers httplib makes itself (a request it cannot parse, a body over the size limit) get a JSON body too.
  http.set_error_handler(
      httplib::Server::HandlerWithResponse([this](const httplib::Request& req, httplib::Response& res) {
        if (!res.body.empty() || res.content_length_ > 0) return httplib::Server::HandlerResponse::Unhandled;
        // A method httplib does not parse (QUERY, anything new) is refused as 400 before the path is read: it
        // is a method this API does not have, so 405, with the methods the server has at all as Allow.
        static const std::set<std::string> parsed = {"GET",     "HEAD",    "POST",  "PUT",   "DELETE",
                                                     "CONNECT", "OPTIONS", "TRACE", "PATCH", "PRI"};
        if (res.status == 400 && !req.method.empty() && !parsed.count(req.method)) {
          std::set<std::string> methods = {"HEAD"};
          for (const Route& r : route_table) methods.insert(r.method);
          reply_method_not_allowed(res, "method " + req.method + " is not one this API has", methods);
          return httplib::Server::HandlerResponse::Handled;
        }
        reply_error(res, res.status, status_text(res.status));
        return httplib::Server::HandlerResponse::Handled;
      }));
  http.set_exception_handler([this](const httplib::Request&, httplib::Response& res, std::exception_ptr ep) {
    try {
      std::rethrow_exception(ep);
    } catch (const std::exception& e) {
      // SQLite's SQLITE_FULL: the database could not commit for want of space; nothing was acknowledged.
      if (std::strstr(e.what(), "database or disk is full")) {
        storage_failed(e.what());
        return reply_error(res, 507, std::string("state folder full: ") + e.what());
      }
      log_error("request failed", {{"error", e.what()}});
      reply_error(res, 500, e.what());
    } catch (...) {
      reply_error(res, 500, "internal error");
    }
  });
}

Server::Server(ServerConfig config) : impl_(std::make_unique<Impl>()), config_(std::move(config)) {
  fs::create_directories(config_.state_dir);
  if (config_.admin_token.empty()) config_.admin_token = load_or_create_token(config_.state_dir, "admin.token");
  if (config_.worker_token.empty()) config_.worker_token = load_or_create_token(config_.state_dir, "worker.token");
  impl_->cfg = config_;
  impl_->assets = std::make_unique<AssetStore>((fs::path(config_.state_dir) / "assets").string());
  impl_->jobs = std::make_unique<JobStore>((fs::path(config_.state_dir) / "state.sqlite").string(), config_.lease);
  // Learning's stopping rule after each round, on the parts' integer sums: the merge applies the same
  // rule, so the farm learns only the rounds the one-pass learner would (and gets its bytes).
  impl_->jobs->set_learning_stop_rule(
      [impl = impl_.get()](const json& request, const std::vector<std::string>& digests) {
        const LearnSettings settings = job_request_from_json(request).frame.learn_settings();
        std::vector<std::vector<uint8_t>> parts;
        for (const auto& d : digests) parts.push_back(impl->assets->read(d, impl->cfg.max_asset_bytes));
        return learning_stops_after(parts, settings);
      });
  impl_->http.new_task_queue = [n = config_.http_threads] { return new httplib::ThreadPool(size_t(n)); };
  impl_->http.set_payload_max_length(size_t(config_.max_asset_bytes));
  // One structured line per request (an access log): method, path, status, body size, client address.
  impl_->http.set_logger([](const httplib::Request& req, const httplib::Response& res) {
    log_info("request", {{"method", req.method},
                         {"path", req.path},
                         {"status", std::to_string(res.status)},
                         {"body_bytes", std::to_string(res.body.size())},  // streamed assets: 0 (see bytes_served)
                         {"remote", req.remote_addr}});
  });
  // Every connection holds one of http_threads threads while the server reads its request, so a client
  // that stalls holds one until the read timeout (per read: a slow upload that keeps sending is not cut),
  // and an idle keep-alive connection holds one until the keep-alive timeout. 16 stalled connections took
  // all 16 threads of the first release and /healthz stopped answering
  // (Farm.stalled_connections_do_not_starve_the_server); behind a reverse proxy (docs/farm.md) clients
  // never reach these threads directly.
  impl_->http.set_read_timeout(config_.read_timeout_seconds, 0);
  impl_->http.set_write_timeout(60, 0);
  // Keep-alive off by default: an open idle connection would hold a thread between a worker's requests,
  // so the threads would bound the clients connected rather than the requests in flight.
  if (config_.keep_alive_seconds > 0) {
    impl_->http.set_keep_alive_timeout(config_.keep_alive_seconds);
  } else {
    impl_->http.set_keep_alive_max_count(1);
  }
  impl_->routes();
  // A crash between a frame's last tile and its assembly leaves it `assembling`: finish it now.
  for (const auto& [id, frame] : impl_->jobs->frames_to_assemble()) impl_->assemble(id, frame);
  impl_->reaper = std::thread([this] {
    while (!impl_->stopping) {
      for (int i = 0; i < 20 && !impl_->stopping; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(100));
      try {
        impl_->jobs->expire_leases();
      } catch (const std::exception& e) {
        log_error("lease reaper", {{"error", e.what()}});
      }
      try {
        impl_->retention_sweep();
      } catch (const std::exception& e) {
        log_error("retention sweep", {{"error", e.what()}});
      }
    }
  });
}

Server::~Server() {
  stop();
  if (impl_->reaper.joinable()) impl_->reaper.join();
}

int Server::bind() {
  if (config_.port == 0) return impl_->http.bind_to_any_port(config_.listen_host.c_str());
  return impl_->http.bind_to_port(config_.listen_host.c_str(), config_.port) ? config_.port : -1;
}

void Server::serve_bound() { impl_->http.listen_after_bind(); }

bool Server::listen() {
  if (bind() < 0) return false;
  serve_bound();
  return true;
}

void Server::stop() {
  impl_->stopping = true;
  impl_->http.stop();
}

}  // namespace envgrid
