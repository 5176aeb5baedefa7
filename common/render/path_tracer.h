// Unidirectional path tracing with next-event estimation on the environment: at every diffuse or glossy
// vertex one environment sample and one BSDF sample, combined by the power heuristic, and in a scene with
// lamps one lamp sample (a delta light: no MIS, rays never hit it); emissive surfaces count when hit;
// Russian roulette after a few bounces (russian_roulette.h); no clamping. max_depth counts bounces as
// Blender's "max bounces" does: 0 = direct lighting only (the camera vertex scatters once more only to find light).
//
// Templated on the environment light (classic or adaptive) so the hot loop has no virtual calls. The light
// provides Context context(position), at_vertex(context, bounces) (the context a vertex that deep
// samples with), sample_direction(context, bits, u1, u2, EnvSample&),
// pdf_direction(context, direction), and two cache hints with no effect on values: prefetch_at(context,
// bits) at the hit and prefetch_sample(context, bits) before the continuation ray, after which the
// vertex's light sample is finished (its table reads then have the ray's time to arrive).
#pragma once
#include <algorithm>
#include <atomic>
#include <cstdint>
#include <limits>

#include "common/env/environment_map.h"
#include "common/lightcache/light_cache.h"
#include "common/material/bsdf.h"
#include "common/math/vec.h"
#include "common/render/russian_roulette.h"
#include "common/sampling/rng.h"
#include "common/scene/scene.h"

namespace envgrid {

struct PathSettings {
  int max_depth = 8;
  int russian_roulette_from = kRussianRouletteFrom;  // bounces before roulette starts
  // gi = lightcache: a vertex after the first that a rough bounce reached from far enough away reads the
  // cache and the path stops there (docs/method/lightcache.md); nullptr = brute force everywhere.
  const LightCache* cache = nullptr;
};

struct RayCounters {
  uint64_t camera = 0, bounce = 0, shadow = 0;
  uint64_t invalid_samples = 0;                // non-finite path values, dropped (counted, never hidden)
  uint64_t cache_queries = 0, cache_hits = 0;  // gi = lightcache: vertices that asked the cache, and were answered
  uint64_t total() const { return camera + bounce + shadow; }
};

inline float power_heuristic(float a, float b) {
  if (a <= 0) return 0;
  float a2 = a * a, b2 = b * b;
  if (!std::isfinite(a2)) return 1;  // huge pdf: this strategy dominates
  return a2 / (a2 + b2);
}

// Shading data of a hit: textures applied, normals facing the incoming ray.
struct ShadingPoint {
  Vec3 position, geometric_normal, shading_normal;
  bool front_face = true;
  Vec3 emission;
  BsdfParams bsdf;
};
ShadingPoint shade(const Scene& scene, const SurfaceHit& hit, Vec3 ray_direction);

// A path vertex's surface as the render and the learning prepass sample light at it.
struct PathVertex {
  SurfaceHit surface;
  ShadingPoint sp;
  Bsdf bsdf;
  Vec3 wo;  // towards where the path came from
};

// Whether a lamp sample reaches the shading point: the one shadow-ray rule of the render and the light
// cache's prepass. The ray starts where shadow_ray_origin puts it (the terminator's lift on smooth
// meshes) and stops short of the lamp (a lamp inside a shade: the shade's inside is not between them).
inline bool lamp_unoccluded(const Scene& scene, const SurfaceHit& surface, const ShadingPoint& sp,
                            const LampSample& lamp) {
  const float tmax = std::isinf(lamp.distance) ? std::numeric_limits<float>::infinity() : lamp.distance * (1 - 1e-4f);
  const Vec3 from = shadow_ray_origin(surface, sp.position, sp.geometric_normal, sp.shading_normal, lamp.direction,
                                      scene.ray_offset_near_zero);
  return !scene.occluded(from, lamp.direction, tmax);
}

// A vertex's lamp bits: drawn only in scenes with lamps, so that a scene without keeps its images and
// its learned grids bit for bit.
inline uint64_t draw_lamp_bits(const Scene& scene, PixelRng& rng) { return scene.lamps.empty() ? 0 : rng.next_u64(); }

// A vertex's lamp sample (KHR_lights_punctual), the one rule of the render and the light cache's prepass:
// one lamp drawn by power with `bits`, a delta light (no MIS: rays never hit it). Its shadow ray is
// traced, and counted in shadow_rays, only where wanted(f, lamp) says its light would count (f: the
// BSDF towards the lamp). True when the lamp reaches the vertex; lamp and f are then its light.
template <class Wanted>
bool sample_lamp(const Scene& scene, const PathVertex& v, uint64_t bits, const Wanted& wanted, uint64_t& shadow_rays,
                 LampSample& lamp, Vec3& f) {
  if (scene.lamps.empty() || !scene.lamps.sample(v.sp.position, bits, lamp)) return false;
  f = v.bsdf.eval(v.wo, lamp.direction);
  if (!wanted(f, lamp)) return false;
  ++shadow_rays;
  return lamp_unoccluded(scene, v.surface, v.sp, lamp);
}

// A path's radiance split by where it comes from (the bench's diagnosis): [0] light reaching the camera
// hit directly (and what the camera sees), [1] light reaching it through one surface (that vertex's
// direct light, emission and light-cache answer), [2] the rest. The three sum to the path's radiance.
struct PathComponents {
  static constexpr int kCount = 3;
  Vec3 by[kCount];
  void add(int vertex, Vec3 value) { by[std::clamp(vertex, 0, kCount - 1)] += value; }
};

// A vertex's environment sample, finished after its continuation ray has been traced (or at once when
// the path ends there): the table reads its prefetches started then have a whole ray's time to arrive.
// Radiance is added as it would be if it were finished at its vertex, so every value is the same bits.
template <class EnvLight>
struct PendingLightSample {
  bool active = false;
  typename EnvLight::Context context{};
  uint64_t bits = 0;
  float u1 = 0, u2 = 0;
  Vec3 throughput;
  int vertex = 0;

  // v: the sample's vertex (the path keeps it until this is done); add(vertex, value) takes the light.
  template <class Add>
  void finish(const Scene& scene, const EnvLight& light, const PathVertex& v, RayCounters& counters, const Add& add) {
    if (!active) return;
    active = false;
    EnvSample ls;
    if (light.sample_direction(context, bits, u1, u2, ls) && ls.pdf > 0) {
      Vec3 f = v.bsdf.eval(v.wo, ls.direction);
      // A drawn texel has a count > 0, so its radiance is not black (unless the intensity is 0, and then
      // this adds zeros): it is read only if the shadow ray escapes.
      if (!is_black(f)) {
        ++counters.shadow;
        const Vec3 from = shadow_ray_origin(v.surface, v.sp.position, v.sp.geometric_normal, v.sp.shading_normal,
                                            ls.direction, scene.ray_offset_near_zero);
        if (!scene.occluded(from, ls.direction, std::numeric_limits<float>::infinity())) {
          float w = power_heuristic(ls.pdf, v.bsdf.pdf(v.wo, ls.direction));
          add(vertex, throughput * f * ls.radiance() * (w / ls.pdf));
        }
      }
    }
  }
};

// gi = lightcache, at a vertex a rough bounce reached (bounces 1 to kCacheWindows, a cacheable surface):
// whether the cache answers there, and then the path stops. Retrace: a segment too short to leave the
// cell (corners, contact shadows) is traced for real. add(vertex, value) takes the answer.
template <class Add>
bool answered_by_cache(const Scene& scene, const LightCache& cache, const PathVertex& v, int bounces,
                       Vec3 previous_position, Vec3 throughput, PixelRng& rng, RayCounters& counters, const Add& add) {
  const float size = cache.geometry().cell_size(v.sp.position);
  if (!beyond_retrace(length(v.sp.position - previous_position), size, cache.settings())) return false;
  float ju = rng.next_float(), jv = rng.next_float();
  Vec3 irradiance;
  ++counters.cache_queries;
  if (!cache.lookup(scene, v.sp.position, v.sp.geometric_normal, size, bounces - 1, ju, jv, irradiance,
                    &counters.shadow))
    return false;
  ++counters.cache_hits;
  // Outgoing radiance = irradiance / pi x the BSDF's albedo towards wo, taking the light as uniform
  // over the hemisphere (irradiance caching's approximation). One BSDF sample's f cos / pdf
  // estimates that albedo without bias for any material (exact for Lambert).
  BsdfSample as;
  const float a0 = rng.next_float(), a1 = rng.next_float(), a2 = rng.next_float();
  if (v.bsdf.sample(v.wo, a0, a1, a2, as) && !as.delta && is_finite(as.weight))
    add(bounces, throughput * as.weight * irradiance * kInvPi);
  return true;
}

template <class EnvLight>
Vec3 trace_path(const Scene& scene, const EnvironmentMap& env, const EnvLight& light, const PathSettings& settings,
                Vec3 origin, Vec3 direction, PixelRng& rng, RayCounters& counters,
                PathComponents* components = nullptr) {
  constexpr float kInf = std::numeric_limits<float>::infinity();
  Vec3 radiance(0), throughput(1);
  bool previous_delta = true;  // the camera ray: no MIS on what it sees
  float previous_bsdf_pdf = 0;
  typename EnvLight::Context previous_context{};
  bool previous_rough = false;  // the bounce that found this vertex came from a rough, non-delta event
  Vec3 previous_position = origin;
  int bounces = 0;
  // The vertex lives across iterations for its pending light sample: it is overwritten only after
  // that is finished.
  PathVertex v;
  PendingLightSample<EnvLight> pending;
  // Every addition to the radiance goes through here: `vertex` is the path vertex the light reaches
  // (for the components only; the sum is the same bits with or without them).
  auto add = [&](int vertex, Vec3 value) {
    radiance += value;
    if (components) components->add(vertex, value);
  };
  ++counters.camera;
  for (;;) {
    RayHit hit;
    const bool found = scene.intersect(origin, direction, kInf, hit);
    pending.finish(scene, light, v, counters, add);
    if (!found) {
      Vec3 le = env.eval(direction);
      float weight = 1;
      if (!previous_delta)
        weight = power_heuristic(previous_bsdf_pdf, light.pdf_direction(previous_context, direction));
      add(bounces - 1, throughput * le * weight);
      break;
    }
    v.surface = scene.surface(hit, direction);
    // What the light needs of this vertex (the adaptive sampler: its grid cell), computed once for the
    // light sample here and the MIS weight of the BSDF sample that leaves from here.
    const typename EnvLight::Context context = light.at_vertex(light.context(v.surface.position), bounces);
    // The light sample's first table read misses the cache; start it now, before shading, with the bits
    // that sample will draw (a hint only: a wrong guess costs a wasted load, never a value).
    light.prefetch_at(context, rng.peek_u64());
    ShadingPoint& sp = v.sp;
    sp = shade(scene, v.surface, direction);
    add(bounces - 1, throughput * sp.emission);
    if (bounces > settings.max_depth) break;
    v.wo = -direction;
    v.bsdf = Bsdf(sp.bsdf, sp.shading_normal, sp.geometric_normal, sp.front_face);
    const Vec3 above = offset_ray_origin(sp.position, sp.geometric_normal, scene.ray_offset_near_zero);
    if (settings.cache && bounces >= 1 && bounces <= kCacheWindows && previous_rough &&
        is_cacheable(sp.bsdf, settings.cache->settings()) &&
        answered_by_cache(scene, *settings.cache, v, bounces, previous_position, throughput, rng, counters, add))
      break;

    // Next-event estimation (dimensions drawn always, so later dimensions do not shift).
    uint64_t light_bits = rng.next_u64();
    float lu1 = rng.next_float(), lu2 = rng.next_float();
    const bool samples_light = v.bsdf.has_non_delta();
    BsdfSample bs;
    float bu0 = rng.next_float(), bu1 = rng.next_float(), bu2 = rng.next_float();
    const bool continues = v.bsdf.sample(v.wo, bu0, bu1, bu2, bs);
    const uint64_t lamp_bits = draw_lamp_bits(scene, rng);
    LampSample lamp;
    Vec3 lamp_f;
    const auto lamp_counts = [](Vec3 f, const LampSample&) { return !is_black(f); };
    if (samples_light && sample_lamp(scene, v, lamp_bits, lamp_counts, counters.shadow, lamp, lamp_f))
      add(bounces, throughput * lamp_f * lamp.irradiance / lamp.pick_probability);
    if (samples_light) {
      pending.active = true;
      pending.context = context;
      pending.bits = light_bits;
      pending.u1 = lu1;
      pending.u2 = lu2;
      pending.throughput = throughput;
      pending.vertex = bounces;
    }
    if (!continues) break;
    throughput *= bs.weight;
    if (!is_finite(throughput) || is_black(throughput)) break;
    previous_delta = bs.delta;
    previous_bsdf_pdf = bs.pdf;
    previous_context = context;
    previous_rough = settings.cache ? bounce_is_rough(sp.bsdf, bs.delta, settings.cache->settings()) : !bs.delta;
    previous_position = sp.position;
    ++bounces;
    float survive;
    if (!survives_roulette(bounces, settings.russian_roulette_from, rng.next_float(), max_component(throughput),
                           survive))
      break;
    if (survive < 1.0f) throughput = throughput / survive;
    origin = dot(bs.wi, sp.geometric_normal) > 0
                 ? above
                 : offset_ray_origin(sp.position, -sp.geometric_normal, scene.ray_offset_near_zero);
    direction = bs.wi;
    ++counters.bounce;
    // The light sample is finished after the next ray: read its tile now (its bucket was prefetched at
    // the hit and has had the shading's time) and start loading its texel bucket, which then has the ray's.
    if (pending.active) light.prefetch_sample(pending.context, pending.bits);
  }
  pending.finish(scene, light, v, counters, add);  // the path ended at a vertex whose continuation was not traced
  if (!is_finite(radiance)) {
    ++counters.invalid_samples;
    if (components) *components = PathComponents{};  // dropped whole, its parts with it
    return Vec3(0);
  }
  return radiance;
}

}  // namespace envgrid
