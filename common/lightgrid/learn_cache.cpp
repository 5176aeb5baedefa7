// The light cache that learning's paths record: its geometry, fixed point and assembly (learn_cache.h).
#include "common/lightgrid/learn_cache.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "common/lightcache/path_records.h"

namespace envgrid {

CacheGeometry cache_geometry(const Scene& scene, const Camera& camera, int width, int height, const LearnSettings& s) {
  return CacheGeometry(camera, width, height, s.cache.sample_size, scene.bounds, s.cache.separate);
}

CacheFixedPoint cache_fixed_point(const Scene& scene, const EnvironmentMap& env, const LearnSettings& s) {
  // The frame's light scale: what the map can deliver (intensity applied) plus pi x the brightest
  // emitter's luminance.
  const double energy = env.luminance_integral() * double(env.intensity());
  double emitter = 0;
  for (const Material& m : scene.materials)
    emitter = std::max(emitter, double(luminance(m.emissive * m.emissive_strength)));
  double unit = energy + kPiD * emitter;
  if (!(unit > 0) || !std::isfinite(unit)) unit = 1;
  return CacheFixedPoint::for_frame(unit, s.paths, kCachedPathVertices);
}

LightCache finish_light_cache(const LearnPartial& all, const Scene& scene, const Camera& camera, int width, int height,
                              const EnvironmentMap& env, const LearnSettings& s) {
  if (all.path_begin != 0 || all.path_end == 0 || all.path_end > s.paths)
    throw std::invalid_argument("light-cache sums cover paths [" + std::to_string(all.path_begin) + ", " +
                                std::to_string(all.path_end) + "), not rounds of the frame's " +
                                std::to_string(s.paths));
  return LightCache(all.cache, cache_geometry(scene, camera, width, height, s), cache_fixed_point(scene, env, s),
                    s.cache);
}

}  // namespace envgrid
