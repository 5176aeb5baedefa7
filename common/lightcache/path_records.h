// The light-cache records of one prepass path (docs/method/lightcache.md): at each of its first vertices that is
// rough enough, the indirect irradiance arriving there, estimated by the rest of the path (NEE at the
// later vertices + what the path finds after them), accumulated backwards with each record's own
// throughput.
// - Irradiance, not outgoing radiance: it does not depend on where the record was seen from, so records
//   seen from the camera and from other bounces average without bias (outgoing radiance of the demo's
//   glossy floor did not: +1.2 % on the image mean), and a lookup applies its own BSDF's albedo.
// - Direct light included (V-Ray's "store direct light"): the environment arriving at the vertex itself
//   (its NEE and what its own bounce finds) is added to every window. Sampling it at the lookup instead
//   kept sun patches sharp but made the cache pay nothing in sunlit rooms, whose noisiest term is the
//   bounce off a sun patch (docs/lightcache.md).
// Window w of a record counts what a render path reading it at its bounce w + 1 would have gone on to
// count: NEE at the next max_depth - 1 - w vertices and light found within max_depth - w bounces.
#pragma once
#include <cmath>

#include "common/lightcache/light_cache.h"

namespace envgrid {

constexpr int kCachedPathVertices = 3;  // records at path vertices 0, 1 and 2

class PathRecords {
 public:
  explicit PathRecords(int max_depth) : max_depth_(max_depth) {}
  void open(const CacheKey& key, int vertex) {
    Open& r = open_[count_++];
    r.key = key;
    r.vertex = vertex;
    r.beta = Vec3(1);
    for (Vec3& v : r.sum) v = Vec3(0);
  }
  int count() const { return count_; }
  // Environment light sampled (NEE) at `vertex`: times the BSDF over the pdf for earlier records, times
  // the cosine over the pdf for the record at the vertex (its direct light, in every window).
  void add_scattered(int vertex, Vec3 light_times_bsdf, Vec3 light_times_cosine) {
    for (int i = 0; i < count_; ++i) {
      const int d = vertex - open_[i].vertex;
      for (int w = 0; w < kCacheWindows; ++w) {
        if (d == 0) open_[i].sum[w] += light_times_cosine;
        else if (d <= max_depth_ - 1 - w) open_[i].sum[w] += open_[i].beta * light_times_bsdf;
      }
    }
  }
  // Emission or environment found at `vertex` by the BSDF ray of the vertex before (MIS weight applied).
  void add_found(int vertex, Vec3 light) {
    for (int i = 0; i < count_; ++i) {
      const int d = vertex - open_[i].vertex;
      for (int w = 0; w < kCacheWindows; ++w)
        if (d >= 1 && d <= max_depth_ - w) open_[i].sum[w] += open_[i].beta * light;
    }
  }
  // The BSDF sample leaving `vertex`: weight f cos / pdf for earlier records, cos / pdf for its own.
  void scatter(int vertex, Vec3 weight, float cosine_over_pdf) {
    for (int i = 0; i < count_; ++i) open_[i].beta *= open_[i].vertex == vertex ? Vec3(cosine_over_pdf) : weight;
  }
  float max_throughput() const {
    float m = 0;
    for (int i = 0; i < count_; ++i) m = std::max(m, max_component(open_[i].beta));
    return m;
  }
  void scale(float factor) {
    for (int i = 0; i < count_; ++i) open_[i].beta *= factor;
  }
  // Encoded and added to the thread's map.
  void flush(CacheRecordMap& map, const CacheFixedPoint& fixed) {
    for (int i = 0; i < count_; ++i) {
      const Open& r = open_[i];
      bool finite = true;
      for (const Vec3& v : r.sum) finite = finite && is_finite(v);
      if (!finite) continue;  // a non-finite path value is dropped, as the render drops it
      uint64_t v[kCacheWindows][3];
      bool saturated = false;
      for (int w = 0; w < kCacheWindows; ++w)
        for (int c = 0; c < 3; ++c) v[w][c] = fixed.encode(double(r.sum[w][c]), &saturated);
      map.add(r.key, v);
      if (saturated) ++map.saturated;
    }
    count_ = 0;
  }

 private:
  struct Open {
    CacheKey key;
    Vec3 beta, sum[kCacheWindows];
    int vertex = 0;
  };
  Open open_[kCachedPathVertices];
  int count_ = 0;
  int max_depth_;
};

}  // namespace envgrid
