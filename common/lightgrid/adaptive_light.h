// Everything the adaptive sampler needs for one frame, built by learning or from a stored blob:
// the map's tiles, the light grid, the sampler, and the provenance that names what it was learned for.
#pragma once
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "common/lightgrid/grid_blob.h"
#include "common/lightgrid/learning.h"
#include "common/lightgrid/light_grid.h"

namespace envgrid {

GridProvenance make_provenance(const LearnSettings& settings, const EnvironmentMap& env, int width, int height,
                               const std::string& scene_digest, const std::string& env_digest, const Camera& camera);

// --gi auto: sets p.gi (and its sample size) to what the prepass's sums choose, and p.gi_choice.
void choose_gi_for_frame(const LearnPartial& all, const LearnSettings& settings, GridProvenance& p);

struct AdaptiveLight {
  std::unique_ptr<EnvTiles> tiles;
  std::unique_ptr<ClassicEnvSampler> classic;  // what the grid's classic cells sample
  std::unique_ptr<LightGrid> grid;
  std::unique_ptr<AdaptiveEnvSampler> sampler;
  std::unique_ptr<LightCache> cache;  // gi = lightcache: the prepass's light cache, shipped in the same blob
  GridProvenance provenance;
  LearnStats stats;           // zero when loaded from a blob
  std::vector<uint8_t> blob;  // the serialised grid
  // The learning paths' estimates of their pixels (LearnPartial::path_radiance), for count_prepass;
  // empty when loaded from a blob.
  std::vector<float> prepass_radiance;
  std::string blob_digest;  // SHA-256 of blob

  static AdaptiveLight learn(const Scene& scene, const Camera& camera, int width, int height, const EnvironmentMap& env,
                             const ClassicEnvSampler& classic, const std::string& env_digest,
                             const LearnSettings& settings, int threads,
                             const std::function<void(size_t, size_t)>& progress = {});
  // The grid (and the light cache) from the prepass sums of the rounds learning used (one process, or
  // merged farm parts); odd: the odd rounds' sums. With threads > 1 the sampler's texel tables are
  // built while the blob is written and digested.
  static AdaptiveLight finish(const LearnRounds& rounds, const LearnSettings& settings,
                              const GridProvenance& provenance, const Scene& scene, const EnvironmentMap& env,
                              const Camera& camera, int width, int height, int threads = 1);
  // Refuses (std::runtime_error) a blob that is malformed or was learned for something else.
  static AdaptiveLight from_blob(std::vector<uint8_t> blob, const GridProvenance& expected, const EnvironmentMap& env,
                                 const Camera& camera, const std::string& name);
};

}  // namespace envgrid
