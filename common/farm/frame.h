// One frame ready to render: scene, map, camera, samplers, from files and FrameParams. The render command
// and the farm worker both build frames this way, so a tile rendered on the farm has the same bits as the
// same pixels rendered by `envgrid-worker render`.
#pragma once
#include <memory>
#include <string>

#include "common/env/classic_env_sampler.h"
#include "common/farm/frame_params.h"
#include "common/image/image.h"
#include "common/lightgrid/adaptive_light.h"
#include "common/render/renderer.h"
#include "common/scene/gltf_loader.h"

namespace envgrid {

struct LoadedFrame {
  FrameParams params;
  std::unique_ptr<Scene> scene;
  std::unique_ptr<EnvironmentMap> env;
  std::unique_ptr<ClassicEnvSampler> classic;
  std::string env_digest;
  Camera camera;
  AdaptiveLight light;  // empty until learn() or use_blob()
  SceneLoadStats load_stats;
  float frame_luminance = 0;  // with a noise threshold: frame_mean_luminance, measured by load()

  static LoadedFrame load(const std::string& scene_path, const std::string& env_path, const FrameParams& params,
                          const SceneLoadOptions& options = {});
  bool adaptive() const { return params.sampler == "adaptive"; }
  // Whether the render reads a light cache: gi = lightcache, or gi = auto where the prepass kept it.
  bool lightcache() const { return params.gi == "lightcache" || (params.gi == "auto" && light.cache); }
  // The prepass (learning, and the light cache with gi = lightcache or auto) runs for either.
  bool needs_prepass() const { return adaptive() || params.gi != "brute"; }
  GridProvenance expected_provenance() const;
  void learn(int threads, const std::function<void(size_t, size_t)>& progress = {});
  // The farm's split learning: one part of the paths, serialised (proto/learn_part.md) ...
  std::vector<uint8_t> learn_part(uint64_t path_begin, uint64_t path_end, int threads,
                                  const std::function<void(size_t, size_t)>& progress = {}) const;
  // ... and all parts merged into this frame's grid (bit-identical to learn()); throws naming a bad part.
  void merge_learn_parts(const std::vector<std::vector<uint8_t>>& parts, const std::vector<std::string>& names);
  // Refuses (std::runtime_error) a blob that does not match this frame.
  void use_blob(std::vector<uint8_t> blob, const std::string& name);
  RenderJob job() const;       // needs learn() or use_blob() first when needs_prepass()
  void log_gi_choice() const;  // with gi = auto, after the prepass: what it chose and why
  // The job with the classic sampler and brute-force GI, whatever the frame asks: for what load() measures.
  RenderJob job_without_prepass() const;
  // Metadata for the EXR (spp, seed, sampler, digests, grid...).
  ImageMetadata metadata(double render_seconds) const;
};

}  // namespace envgrid
