// Learning's integer sums over a range of paths (LearnPartial), traced in parallel: the unit a farm
// worker learns and the rounds add up, the same bits for any thread count or split.
#pragma once
#include <cstddef>
#include <cstdint>
#include <functional>
#include <vector>

#include "common/env/classic_env_sampler.h"
#include "common/lightcache/light_cache.h"
#include "common/lightgrid/learn_settings.h"
#include "common/scene/scene.h"
#include "common/util/zeroed_array.h"

namespace envgrid {

// Learning's integer sums over the paths [path_begin, path_end) of the settings' `paths`. Parts add up
// exactly (integers, each capped against the whole run), so a frame learned as any number of parts, on
// any number of farm workers, gets the same grid bits as one pass.
struct LearnPartial {
  uint64_t path_begin = 0, path_end = 0;
  ZeroedArray<uint64_t> values;  // cells x tiles, fixed point (zero outside cells with hits)
  std::vector<uint64_t> hits;    // cells: learning samples that added something
  uint64_t vertices = 0, shadow_rays = 0, rays = 0, saturated = 0;
  double seconds = 0;    // compute time of the part(s)
  LightCacheSums cache;  // the light-cache records of these paths (gi = lightcache), sorted by key
  // Each path's estimate of its pixel (RGB, path order from path_begin; learning_path.h): the prepass
  // counted in the image (prepass_pixels.h). Empty where not kept.
  std::vector<float> path_radiance;
  // Sizes must match; ranges are the caller's to check, but kept radiance must continue this part's.
  void add(const LearnPartial& other);
};

LearnPartial learn_partial(const Scene& scene, const Camera& camera, int width, int height, const EnvironmentMap& env,
                           const ClassicEnvSampler& classic, const EnvTiles& tiles, const LearnSettings& settings,
                           uint64_t path_begin, uint64_t path_end, int threads,
                           const std::function<void(size_t, size_t)>& progress = {});

// What learning reads of the frame.
struct LearnInputs {
  const Scene& scene;
  const Camera& camera;
  int width, height;
  const EnvironmentMap& env;
  const ClassicEnvSampler& classic;
  const EnvTiles& tiles;
  const LearnSettings& settings;
};

// Adds the paths [path_begin, path_end) to `into` in place (sums, counters, light-cache records, time),
// and their values to odd_values too when it is not null; into.path_end is the caller's. learn_partial
// and the rounds learn through it, so that a round needs no copy of the sums.
void learn_into(const LearnInputs& in, uint64_t path_begin, uint64_t path_end, int threads,
                const std::function<void(size_t, size_t)>& progress, LearnPartial& into, uint64_t* odd_values);

}  // namespace envgrid
