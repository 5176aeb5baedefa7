// One learning path (docs/method/algorithm.md §4): a camera path whose non-delta vertices add their
// environment sample and their BSDF sample's escape to the cells' fixed-point sums, and with the light
// cache its records. Internal to learning: learn_partial.cpp traces the paths of a range.
#pragma once
#include <atomic>
#include <cstddef>
#include <cstdint>

#include "common/lightcache/light_cache.h"
#include "common/lightgrid/learn_partial.h"
#include "common/lightgrid/light_grid.h"

namespace envgrid {

// The cells' sums that learning paths add to, with integer atomics: the same bits for any thread count
// or schedule.
struct LearnAccumulator {
  uint64_t* values = nullptr;  // cells x tiles fixed point
  uint64_t* hits = nullptr;    // per cell: learning samples that added something (unoccluded, lit)
  uint64_t* odd = nullptr;     // the odd rounds' values too (nullptr: not an odd round, or not tracked)
  uint64_t cap = 0;
  std::atomic<uint64_t> saturated{0};
  void add(size_t cell, size_t index, double value_fixed) {
    uint64_t v;
    if (value_fixed >= double(cap)) {
      v = cap;
      saturated.fetch_add(1, std::memory_order_relaxed);
    } else {
      v = uint64_t(value_fixed);
    }
    if (v) {
      std::atomic_ref<uint64_t>(values[index]).fetch_add(v, std::memory_order_relaxed);
      std::atomic_ref<uint64_t>(hits[cell]).fetch_add(1, std::memory_order_relaxed);
      if (odd) std::atomic_ref<uint64_t>(odd[index]).fetch_add(v, std::memory_order_relaxed);
    }
  }
};

struct LearnPathCounters {
  uint64_t vertices = 0, shadow = 0, rays = 0;
};

// What one thread of the prepass writes to the light cache.
struct LearnCacheOutput {
  const CacheGeometry* geometry;
  const CacheFixedPoint* fixed;
  CacheRecordMap* map;
};

// What every learning path of a frame reads.
struct LearnFrame {
  LearnInputs in;
  const CellMapper& cells;
  double inv_energy;      // 1 / the map's luminance integral: the sums are relative to it
  uint64_t pixel_stride;  // learning_pixel_stride of the frame's pixels
};

// Where a learning path's results go (one thread's counters and cache output).
struct LearnPathOutput {
  LearnAccumulator& acc;
  LearnPathCounters& counters;
  const LearnCacheOutput* cache;  // nullptr when gi = brute
};

// The pixel of learning path i is (i mod pixels) x stride mod pixels, the stride coprime to the pixel
// count and near pixels / golden ratio: consecutive paths spread over the whole image, so every round,
// and any budget below one path per pixel, samples the whole frame. In pixel order a round of a small
// budget was a band of rows: rounds compared bands, and a stop after two left the rest unlearned.
uint64_t learning_pixel_stride(uint64_t pixels);
// The pixel (y x width + x) learning path `path_index` starts from, of `pixels` with that stride.
inline uint64_t learning_path_pixel(uint64_t path_index, uint64_t pixels, uint64_t stride) {
  return uint64_t((static_cast<unsigned __int128>(path_index % pixels) * stride) % pixels);
}

// radiance: where the path's own estimate of its pixel goes (3 floats; nullptr: not kept). It is the
// render's estimator of the pixel, brute force to max_depth bounces with the learning's light samples
// (prepass_pixels.h counts it in the image).
void learn_path(const LearnFrame& frame, uint64_t path_index, const LearnPathOutput& out, float* radiance = nullptr);

}  // namespace envgrid
