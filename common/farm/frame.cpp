#include "common/farm/frame.h"

#include <stdexcept>

#include "common/lightgrid/learn_part_blob.h"
#include "common/render/camera_choice.h"
#include "common/util/log.h"
#include "common/util/sha256.h"

namespace envgrid {

LoadedFrame LoadedFrame::load(const std::string& scene_path, const std::string& env_path, const FrameParams& p,
                              const SceneLoadOptions& options) {
  LoadedFrame f;
  f.params = p;
  SceneLoadOptions posed = options;
  posed.time = p.animation_time();
  f.scene = load_gltf_scene(scene_path, &f.load_stats, posed);
  f.env = std::make_unique<EnvironmentMap>(EnvironmentMap::load(env_path, p.env_rotation, p.env_intensity));
  f.classic = std::make_unique<ClassicEnvSampler>(*f.env);
  f.env_digest = sha256_file(env_path);
  CameraRequest req;
  req.camera = p.camera;
  char buf[128];
  if (p.look_from) {
    std::snprintf(buf, sizeof buf, "%.9g,%.9g,%.9g", p.look_from->x, p.look_from->y, p.look_from->z);
    req.look_from = buf;
  }
  if (p.look_at) {
    std::snprintf(buf, sizeof buf, "%.9g,%.9g,%.9g", p.look_at->x, p.look_at->y, p.look_at->z);
    req.look_at = buf;
  }
  req.fov_degrees = p.fov;
  f.camera = choose_camera(*f.scene, req);
  if (p.noise_threshold) f.frame_luminance = frame_mean_luminance(f.job_without_prepass(), 0);
  return f;
}

GridProvenance LoadedFrame::expected_provenance() const {
  return make_provenance(params.learn_settings(), *env, params.width, params.height, scene->digest, env_digest, camera);
}

void LoadedFrame::learn(int threads, const std::function<void(size_t, size_t)>& progress) {
  light = AdaptiveLight::learn(*scene, camera, params.width, params.height, *env, *classic, env_digest,
                               params.learn_settings(), threads, progress);
}

std::vector<uint8_t> LoadedFrame::learn_part(uint64_t path_begin, uint64_t path_end, int threads,
                                             const std::function<void(size_t, size_t)>& progress) const {
  const LearnSettings ls = params.learn_settings();
  const EnvTiles tiles(*env, ls.tiles_u, ls.tiles_v);
  return serialize_learn_part(learn_partial(*scene, camera, params.width, params.height, *env, *classic, tiles, ls,
                                            path_begin, path_end, threads, progress),
                              expected_provenance());
}

void LoadedFrame::merge_learn_parts(const std::vector<std::vector<uint8_t>>& parts,
                                    const std::vector<std::string>& names) {
  const GridProvenance expected = expected_provenance();
  const LearnSettings ls = params.learn_settings();
  const EnvTiles tiles(*env, ls.tiles_u, ls.tiles_v);
  light = AdaptiveLight::finish(::envgrid::merge_learn_parts(parts, names, expected, ls, tiles), ls, expected, *scene,
                                *env, camera, params.width, params.height);
}

void LoadedFrame::use_blob(std::vector<uint8_t> blob, const std::string& name) {
  light = AdaptiveLight::from_blob(std::move(blob), expected_provenance(), *env, camera, name);
}

RenderJob LoadedFrame::job_without_prepass() const {
  RenderJob j;
  j.scene = scene.get();
  j.camera = camera;
  j.env = env.get();
  j.classic = classic.get();
  j.width = params.width;
  j.height = params.height;
  j.spp = params.spp;
  j.noise_threshold = float(params.noise_threshold.value_or(0));
  j.min_spp = params.min_spp;
  j.seed = params.seed;
  j.path.max_depth = params.max_depth;
  j.frame_luminance = frame_luminance;
  return j;
}

RenderJob LoadedFrame::job() const {
  RenderJob j = job_without_prepass();
  j.sampler = adaptive() ? SamplerKind::adaptive : SamplerKind::classic;
  j.adaptive = light.sampler.get();
  if (adaptive() && !j.adaptive) throw std::logic_error("adaptive frame without a light grid");
  j.path.cache = light.cache.get();
  if (params.gi == "lightcache" && !j.path.cache) throw std::logic_error("gi = lightcache frame without a light cache");
  return j;
}

void LoadedFrame::log_gi_choice() const {
  if (params.gi != "auto" || !light.provenance.gi_auto) return;
  log_info("gi auto", {{"chosen", gi_name(light.provenance.gi)}, {"reason", light.provenance.gi_choice.reason}});
}

ImageMetadata LoadedFrame::metadata(double render_seconds) const {
  ImageMetadata m = {{"spp", std::to_string(params.spp)},
                     {"seed", std::to_string(params.seed)},
                     {"sampler", params.sampler},
                     {"maxDepth", std::to_string(params.max_depth)},
                     {"renderSeconds", std::to_string(render_seconds)},
                     {"rendererVersion", ENVGRID_VERSION},
                     {"sceneDigest", scene->digest},
                     {"envDigest", env_digest},
                     {"envRotation", std::to_string(params.env_rotation)},
                     {"envIntensity", std::to_string(params.env_intensity)},
                     {"gi", params.gi}};
  if (params.gi == "auto" && light.provenance.gi_auto) {
    m.push_back({"giChosen", gi_name(light.provenance.gi)});
    m.push_back({"giReason", light.provenance.gi_choice.reason});
  }
  if (!scene->ignored.empty()) m.push_back({"ignored", ignored_summary(scene->ignored)});
  for (const auto& [key, value] : animation_metadata(params)) m.push_back({key, value});
  for (const auto& [key, value] : adaptive_sampling_metadata(params)) m.push_back({key, value});
  if (lightcache()) {
    m.push_back({"lcSampleSize", std::to_string(params.lc_sample_size)});
    m.push_back({"lcCells", std::to_string(light.cache ? light.cache->entries().size() : 0)});
  }
  if (needs_prepass()) {
    m.push_back({"tiles", std::to_string(params.tiles_u) + "x" + std::to_string(params.tiles_v)});
    m.push_back({"grid", std::to_string(params.grid_x) + "x" + std::to_string(params.grid_y)});
    m.push_back({"learnPaths", std::to_string(params.learn_paths)});
    if (light.stats.rounds > 0) m.push_back({"learnRounds", std::to_string(light.stats.rounds)});
    m.push_back({"learnSeconds", std::to_string(light.stats.seconds)});
    m.push_back({"gridDigest", light.blob_digest});
  }
  return m;
}

}  // namespace envgrid
