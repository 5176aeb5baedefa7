// The light cache that learning's paths record (gi = lightcache): the frame's cache geometry and fixed
// point, which every farm worker computes alike, and the cache from the summed parts.
#pragma once

#include "common/lightcache/light_cache.h"
#include "common/lightgrid/learn_partial.h"

namespace envgrid {

// The light cache from the summed parts of all paths (gi = lightcache).
LightCache finish_light_cache(const LearnPartial& all, const Scene& scene, const Camera& camera, int width, int height,
                              const EnvironmentMap& env, const LearnSettings& settings);
// The frame's cache geometry and fixed point: pure functions of the frame, so every worker agrees.
CacheGeometry cache_geometry(const Scene& scene, const Camera& camera, int width, int height, const LearnSettings& s);
CacheFixedPoint cache_fixed_point(const Scene& scene, const EnvironmentMap& env, const LearnSettings& s);

}  // namespace envgrid
