#include "server/frame_assembly.h"

#include <chrono>
#include <filesystem>

#include "common/lightgrid/grid_blob.h"
#include "common/lightgrid/learn_part_blob.h"
#include "common/render/prepass_pixels.h"
#include "common/scene/gltf_loader.h"
#include "common/util/log.h"
#include "common/util/sha256.h"
#include "server/preview_cache.h"

namespace envgrid {

using json = nlohmann::json;
namespace fs = std::filesystem;

const json* frame_entry(const json& job, int frame) {
  for (const auto& f : job["frames"])
    if (f["frame"].get<int64_t>() == frame) return &f;
  return nullptr;
}

namespace {

// With gi = auto, what the frame's prepass chose and why, as its blob records it.
void add_gi_choice(ImageMetadata& meta, const AssetStore& assets, const std::string& grid_digest) {
  GridProvenance p;
  parse_grid_blob(assets.read(grid_digest), &p, "grid " + grid_digest);
  meta.push_back({"giChosen", gi_name(p.gi)});
  meta.push_back({"giReason", p.gi_choice.reason});
}

// What the EXR says of its render: the local render's keys, and the farm's (job, tiles, workers, grid).
ImageMetadata frame_metadata(const json& job, const json& frame_json, const JobRequest& r, int frame,
                             const AssetStore& assets) {
  std::string workers;
  for (const auto& w : job["workers"]) {
    if (!workers.empty()) workers += ",";
    workers += w.get<std::string>();
  }
  ImageMetadata meta;
  auto add = [&meta](const char* key, std::string value) { meta.emplace_back(key, std::move(value)); };
  add("spp", std::to_string(r.frame.spp));
  add("seed", std::to_string(r.frame.seed));
  add("sampler", r.frame.sampler);
  add("maxDepth", std::to_string(r.frame.max_depth));
  add("gi", r.frame.gi);
  add("rendererVersion", ENVGRID_VERSION);
  add("sceneDigest", r.scene.files.at(r.scene.main));
  add("envDigest", r.env);
  add("jobId", job["id"].get<std::string>());
  add("tileCount", std::to_string(frame_json["tiles_total"].get<int64_t>()));
  add("workers", workers);
  for (const auto& [key, value] : animation_metadata(r.frame_params(frame))) meta.push_back({key, value});
  for (const auto& [key, value] : adaptive_sampling_metadata(r.frame)) meta.push_back({key, value});
  const json& grid = frame_json["grid"];
  if (!grid["digest"].is_null()) meta.push_back({"gridDigest", grid["digest"].get<std::string>()});
  // What the scene uses that the render left out, as the local render's EXR says it (the workers
  // loaded the same file; reading its JSON again here keeps the task results as they are).
  try {
    const auto ignored = ignored_gltf_extensions_in_file(assets.path(r.scene.files.at(r.scene.main)));
    if (!ignored.empty()) meta.push_back({"ignored", ignored_summary(ignored)});
  } catch (const std::exception& e) {
    log_warn("cannot list the scene's ignored extensions for the EXR",
             {{"job", job["id"].get<std::string>()}, {"error", e.what()}});
  }
  // Learning's time, on the frame that learned (a frame that reused a grid names the frame it came from).
  if (!frame_json["learn_seconds"].is_null())
    meta.push_back({"learnSeconds", std::to_string(frame_json["learn_seconds"].get<double>())});
  else if (!r.frames && !job["learn_seconds"].is_null())
    meta.push_back({"learnSeconds", std::to_string(job["learn_seconds"].get<double>())});
  if (r.frames && grid["learned_by_frame"].is_number() && grid["learned_by_frame"].get<int64_t>() != frame)
    meta.push_back({"gridFromFrame", std::to_string(grid["learned_by_frame"].get<int64_t>())});
  if (r.frame.gi == "auto" && !grid["digest"].is_null()) add_gi_choice(meta, assets, grid["digest"].get<std::string>());
  return meta;
}

// The frame's prepass samples counted in its image, as the local render counts them (prepass_pixels.h):
// the radiance of the learning parts its grid was merged from, in path order from path 0.
void count_prepass_of_frame(Image& img, const std::vector<std::string>& parts, const AssetStore& assets,
                            uint64_t max_asset_bytes, ImageMetadata& meta) {
  std::vector<float> radiance;
  uint64_t covered = 0;
  for (const std::string& digest : parts) {
    const std::string name = "learning part " + digest;
    const std::vector<uint8_t> bytes = assets.read(digest, max_asset_bytes);
    const LearnPartInfo info = inspect_learn_part(bytes, name);
    if (info.path_begin != covered)
      throw std::runtime_error(name + " starts at path " + std::to_string(info.path_begin) + ", not at " +
                               std::to_string(covered));
    if (info.radiance_bytes == 0) return;  // learned without its paths' radiance: nothing to count
    const std::vector<float> own = learn_part_radiance(bytes, info, name);
    radiance.insert(radiance.end(), own.begin(), own.end());
    covered = info.path_end;
  }
  if (radiance.empty()) return;
  meta.push_back(prepass_count_entry(count_prepass(img, radiance)));
}

}  // namespace

FrameAssembler::FrameAssembler(JobStore& jobs, AssetStore& assets, std::string state_dir, uint64_t max_asset_bytes)
    : jobs_(jobs), assets_(assets), state_dir_(std::move(state_dir)), max_asset_bytes_(max_asset_bytes) {}

void FrameAssembler::assemble(const std::string& job_id, int frame) {
  std::lock_guard<std::mutex> lock(mutex_);
  try {
    auto j = jobs_.job_json(job_id);
    if (!j) return;
    const json* f = frame_entry(*j, frame);
    if (!f || (*f)["state"].get<std::string>() != to_text(FrameState::assembling)) return;
    const auto start = std::chrono::steady_clock::now();
    JobRequest r = job_request_from_json((*j)["request"]);
    const std::vector<TileRecord> tiles = jobs_.finished_tiles(job_id, frame);
    Image img = assemble_tiles(assets_, tiles, r.frame.width, r.frame.height, max_asset_bytes_, true);
    fs::path tmp = fs::path(state_dir_) / "tmp";
    fs::create_directories(tmp);
    std::string path = (tmp / (job_id + "-" + std::to_string(frame) + ".exr")).string();
    ImageMetadata meta = frame_metadata(*j, *f, r, frame, assets_);
    if (r.frame.prepass_samples == "counted")
      count_prepass_of_frame(img, jobs_.prepass_parts(job_id, frame), assets_, max_asset_bytes_, meta);
    meta.push_back(estimated_rel_mse_entry(img));
    write_exr(path, img, meta);
    auto bytes = read_file_bytes(path);
    std::string digest = sha256_hex(bytes.data(), bytes.size());
    assets_.put_bytes(digest, bytes.data(), bytes.size());
    fs::remove(path);
    jobs_.set_assembled(job_id, frame, digest, estimated_rel_mse(img));
    log_info(
        "frame assembly took",
        {{"job", job_id},
         {"frame", std::to_string(frame)},
         {"tiles", std::to_string(tiles.size())},
         {"seconds", std::to_string(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count())}});
  } catch (const std::exception& e) {
    jobs_.set_frame_failed(job_id, frame, std::string("assembly failed: ") + e.what());
  }
}

}  // namespace envgrid
