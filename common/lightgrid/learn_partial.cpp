// Learning's sums over a range of paths, traced in parallel, and their exact addition (learn_partial.h).
#include "common/lightgrid/learn_partial.h"

#include <algorithm>
#include <chrono>
#include <stdexcept>
#include <string>

#include "common/lightgrid/learn_cache.h"
#include "common/lightgrid/learning_path.h"
#include "common/util/interrupt.h"
#include "common/util/parallel.h"

namespace envgrid {

void LearnPartial::add(const LearnPartial& o) {
  if (o.values.size() != values.size() || o.hits.size() != hits.size())
    throw std::invalid_argument("learning parts of different grid or tile counts cannot be added");
  if (!o.path_radiance.empty() && path_begin + path_radiance.size() / 3 != o.path_begin)
    throw std::invalid_argument("learning parts' path radiance does not continue at path " +
                                std::to_string(o.path_begin));
  // Exact: every part's values were capped against the whole learning run, so no sum can wrap.
  // Cells without hits have no values: their rows stay unread (and their pages unmapped).
  const size_t T = hits.empty() ? 0 : values.size() / hits.size();
  for (size_t c = 0; c < hits.size(); ++c)
    if (o.hits[c] != 0)
      for (size_t i = c * T; i < (c + 1) * T; ++i) values[i] += o.values[i];
  for (size_t i = 0; i < hits.size(); ++i) hits[i] += o.hits[i];
  vertices += o.vertices;
  shadow_rays += o.shadow_rays;
  rays += o.rays;
  saturated += o.saturated;
  seconds += o.seconds;
  cache.add(o.cache);
  if (!o.path_radiance.empty())
    path_radiance.insert(path_radiance.end(), o.path_radiance.begin(), o.path_radiance.end());
}

namespace {

// One sample's cap: it depends on the whole run's paths, not this part's, so that parts add up
// without overflow. A vertex adds its light samples and its BSDF sample's escape at most.
uint64_t learn_sample_cap(const LearnSettings& s) {
  double per_path = 0;
  for (int bounce = 0; bounce <= s.max_depth; ++bounce) per_path += learn_light_samples(s, bounce) + 1;
  const double max_samples = std::max(1.0, double(s.paths) * per_path);
  return uint64_t(std::min(18446744073709551615.0 / max_samples, 9.0e18));
}

}  // namespace

void learn_into(const LearnInputs& in, uint64_t path_begin, uint64_t path_end, int threads,
                const std::function<void(size_t, size_t)>& progress, LearnPartial& into, uint64_t* odd_values) {
  auto start = std::chrono::steady_clock::now();
  const LearnSettings& s = in.settings;
  const CellMapper mapper(in.camera, s.grid);
  LearnAccumulator acc;
  acc.values = into.values.data();
  acc.hits = into.hits.data();
  acc.odd = odd_values;
  acc.cap = learn_sample_cap(s);
  // Luminance integral of the map: contributions are stored relative to it.
  const double energy = in.env.luminance_integral();
  const LearnFrame frame{in, mapper, energy > 0 ? 1.0 / energy : 0.0,
                         learning_pixel_stride(uint64_t(in.width) * uint64_t(in.height))};

  threads = resolve_threads(threads);
  constexpr uint64_t kChunk = 2048;
  const uint64_t count = path_end - path_begin, chunks = (count + kChunk - 1) / kChunk;
  std::vector<LearnPathCounters> per_thread(static_cast<size_t>(threads));
  // The light cache: one record map per thread, merged by integer sums (any thread count, same bits).
  const bool caching = s.gi == GiMode::lightcache;
  const CacheGeometry geometry =
      caching ? cache_geometry(in.scene, in.camera, in.width, in.height, s) : CacheGeometry();
  const CacheFixedPoint fixed = caching ? cache_fixed_point(in.scene, in.env, s) : CacheFixedPoint();
  std::vector<CacheRecordMap> maps(caching ? size_t(threads) : 0);
  std::vector<LearnCacheOutput> outputs;
  for (auto& m : maps) outputs.push_back({&geometry, &fixed, &m});
  // Each path's pixel estimate, in place: the kept radiance covers [into.path_begin, path_end).
  float* radiance = nullptr;
  if (s.keep_path_radiance) {
    if (into.path_begin + into.path_radiance.size() / 3 != path_begin)
      throw std::logic_error("learn_into: kept path radiance does not continue at path " + std::to_string(path_begin));
    into.path_radiance.resize(size_t(path_end - into.path_begin) * 3);
    radiance = into.path_radiance.data() + size_t(path_begin - into.path_begin) * 3;
  }
  parallel_for(
      size_t(chunks), threads,
      [&](size_t c, int thread) {
        if (interrupt_requested()) throw Interrupted();
        const uint64_t end = std::min(path_end, path_begin + (c + 1) * kChunk);
        const LearnPathOutput out{acc, per_thread[size_t(thread)], caching ? &outputs[size_t(thread)] : nullptr};
        for (uint64_t p = path_begin + c * kChunk; p < end; ++p)
          learn_path(frame, p, out, radiance ? radiance + size_t(p - path_begin) * 3 : nullptr);
      },
      progress);
  for (const auto& m : per_thread) {
    into.vertices += m.vertices;
    into.shadow_rays += m.shadow;
    into.rays += m.rays;
  }
  into.saturated += acc.saturated.load();
  if (caching) {
    LightCacheSums sums;
    for (auto& m : maps) m.drain_into(sums);
    into.cache.add(sums);
  }
  into.seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

LearnPartial learn_partial(const Scene& scene, const Camera& camera, int width, int height, const EnvironmentMap& env,
                           const ClassicEnvSampler& classic, const EnvTiles& tiles, const LearnSettings& s,
                           uint64_t path_begin, uint64_t path_end, int threads,
                           const std::function<void(size_t, size_t)>& progress) {
  check_learn_settings(s, tiles.count());
  if (path_begin > path_end || path_end > s.paths)
    throw std::invalid_argument("learning paths [" + std::to_string(path_begin) + ", " + std::to_string(path_end) +
                                ") are not inside the " + std::to_string(s.paths) + " paths of the frame");
  LearnPartial out;
  out.path_begin = path_begin;
  out.path_end = path_end;
  out.values = ZeroedArray<uint64_t>(size_t(s.grid.cells()) * size_t(tiles.count()));
  out.hits.assign(size_t(s.grid.cells()), 0);
  learn_into({scene, camera, width, height, env, classic, tiles, s}, path_begin, path_end, threads, progress, out,
             nullptr);
  return out;
}

}  // namespace envgrid
