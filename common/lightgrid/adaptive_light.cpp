#include "common/lightgrid/adaptive_light.h"

#include <chrono>
#include <exception>
#include <thread>

#include "common/util/parallel.h"
#include "common/util/sha256.h"

namespace envgrid {

GridProvenance make_provenance(const LearnSettings& ls, const EnvironmentMap& env, int width, int height,
                               const std::string& scene_digest, const std::string& env_digest, const Camera& camera) {
  GridProvenance p;
  p.grid = ls.grid;
  p.tiles_u = ls.tiles_u;
  p.tiles_v = ls.tiles_v;
  p.env_width = env.width();
  p.env_height = env.height();
  p.image_width = width;
  p.image_height = height;
  p.learn_paths = ls.paths;
  p.learn_max_depth = ls.max_depth;
  p.contribution = ls.contribution;
  p.learn_seed = ls.seed;
  p.classic_fraction = ls.classic_fraction;
  p.defensive_mix = ls.defensive_mix;
  p.neighbour_weight = ls.neighbour_weight;
  p.pool_full_below_hits = ls.pool_full_below_hits;
  p.env_rotation_degrees = env.rotation_degrees();
  p.gi = ls.gi;
  p.gi_auto = ls.gi_auto;
  p.lc_sample_size = ls.gi == GiMode::lightcache ? ls.cache.sample_size : 0.0f;
  p.scene_digest = scene_digest;
  p.env_digest = env_digest;
  p.camera_digest = camera_digest(camera, width, height);
  return p;
}

// --gi auto: the prepass traced as gi = lightcache's; its sums decide whether the frame keeps the cache.
void choose_gi_for_frame(const LearnPartial& all, const LearnSettings& ls, GridProvenance& p) {
  p.gi_choice = choose_gi(all.cache, all.path_end, ls.cache);
  p.gi = p.gi_choice.mode;
  if (p.gi == GiMode::brute) p.lc_sample_size = 0;
}

AdaptiveLight AdaptiveLight::learn(const Scene& scene, const Camera& camera, int width, int height,
                                   const EnvironmentMap& env, const ClassicEnvSampler& classic,
                                   const std::string& env_digest, const LearnSettings& ls, int threads,
                                   const std::function<void(size_t, size_t)>& progress) {
  const EnvTiles tiles(env, ls.tiles_u, ls.tiles_v);
  return finish(learn_in_rounds(scene, camera, width, height, env, classic, tiles, ls, threads, progress), ls,
                make_provenance(ls, env, width, height, scene.digest, env_digest, camera), scene, env, camera, width,
                height, threads);
}

AdaptiveLight AdaptiveLight::finish(const LearnRounds& rounds, const LearnSettings& ls,
                                    const GridProvenance& provenance, const Scene& scene, const EnvironmentMap& env,
                                    const Camera& camera, int width, int height, int threads) {
  AdaptiveLight a;
  a.tiles = std::make_unique<EnvTiles>(env, ls.tiles_u, ls.tiles_v);
  a.grid = std::make_unique<LightGrid>(finish_learning(rounds.all(), rounds.odd(), *a.tiles, ls, &a.stats));
  a.prepass_radiance = rounds.all().path_radiance;
  const auto tables_start = std::chrono::steady_clock::now();
  a.classic = std::make_unique<ClassicEnvSampler>(env);
  auto make_sampler = [&] {
    a.sampler =
        std::make_unique<AdaptiveEnvSampler>(env, *a.tiles, *a.grid, CellMapper(camera, a.grid->grid()), *a.classic);
  };
  // The texel tables (8 MB for a 1k map) and the blob's two digests are each a few milliseconds: a
  // fixed cost that an open object's sub-second render feels.
  std::exception_ptr tables_error;
  std::thread tables;
  if (resolve_threads(threads) > 1)
    tables = std::thread([&] {
      try {
        make_sampler();
      } catch (...) {
        tables_error = std::current_exception();
      }
    });
  else make_sampler();
  try {
    a.provenance = provenance;
    if (ls.gi_auto) choose_gi_for_frame(rounds.all(), ls, a.provenance);
    if (a.provenance.gi == GiMode::lightcache)
      a.cache = std::make_unique<LightCache>(finish_light_cache(rounds.all(), scene, camera, width, height, env, ls));
    a.blob = serialize_grid_blob(*a.grid, a.provenance, a.cache.get());
    a.blob_digest = sha256_hex(a.blob.data(), a.blob.size());
  } catch (...) {
    if (tables.joinable()) tables.join();
    throw;
  }
  if (tables.joinable()) tables.join();
  if (tables_error) std::rethrow_exception(tables_error);
  // The learning time a render pays includes the sampler's tables, the cache, the blob and its digest.
  a.stats.seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - tables_start).count();
  return a;
}

AdaptiveLight AdaptiveLight::from_blob(std::vector<uint8_t> blob, const GridProvenance& expected,
                                       const EnvironmentMap& env, const Camera& camera, const std::string& name) {
  AdaptiveLight a;
  LightCache cache;
  a.grid = std::make_unique<LightGrid>(parse_grid_blob(blob, &a.provenance, name, &cache));
  check_provenance(a.provenance, expected, name);
  if (a.provenance.gi == GiMode::lightcache) a.cache = std::make_unique<LightCache>(std::move(cache));
  a.tiles = std::make_unique<EnvTiles>(env, a.provenance.tiles_u, a.provenance.tiles_v);
  a.classic = std::make_unique<ClassicEnvSampler>(env);
  a.sampler =
      std::make_unique<AdaptiveEnvSampler>(env, *a.tiles, *a.grid, CellMapper(camera, a.grid->grid()), *a.classic);
  a.blob_digest = sha256_hex(blob.data(), blob.size());
  a.blob = std::move(blob);
  return a;
}

}  // namespace envgrid
