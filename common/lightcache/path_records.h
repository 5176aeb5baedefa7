// The light-cache records of one prepass path (LIGHTCACHE.md §6): at each of its first vertices that is
// rough enough, the radiance leaving the vertex towards the previous one, estimated by the rest of the
// path (NEE + what the path finds after it), accumulated backwards with each record's own throughput.
// A record counts exactly what a render path started at the first bounce counts: NEE at itself and the
// next max_depth - 1 vertices, and light found by the next max_depth bounces, so the cache answers
// with the render's max depth (a brute-force path read at bounce 1 would have gone that far).
#pragma once
#include <cmath>

#include "common/lightcache/light_cache.h"

namespace envgrid {

constexpr int kCachedPathVertices = 3;  // records at path vertices 0, 1 and 2

class PathRecords {
 public:
  explicit PathRecords(int max_depth) : max_depth_(max_depth) {}
  void open(const CacheKey& key, Vec3 albedo, int vertex) {
    Open& r = open_[count_++];
    r.key = key;
    r.albedo = albedo;
    r.vertex = vertex;
    r.beta = Vec3(1);
    r.sum = Vec3(0);
  }
  int count() const { return count_; }
  // Light sampled (NEE) at `vertex`, already multiplied by the BSDF and divided by its pdf.
  void add_scattered(int vertex, Vec3 light) {
    for (int i = 0; i < count_; ++i)
      if (vertex - open_[i].vertex <= max_depth_ - 1) open_[i].sum += open_[i].beta * light;
  }
  // Emission or environment found at `vertex` by the BSDF ray of the vertex before (MIS weight applied).
  void add_found(int vertex, Vec3 light) {
    for (int i = 0; i < count_; ++i) {
      const int d = vertex - open_[i].vertex;
      if (d >= 1 && d <= max_depth_) open_[i].sum += open_[i].beta * light;
    }
  }
  void scale(Vec3 weight) {
    for (int i = 0; i < count_; ++i) open_[i].beta *= weight;
  }
  // Demodulated (x pi / albedo), encoded and added to the thread's map.
  void flush(CacheRecordMap& map, const CacheFixedPoint& fixed) {
    for (int i = 0; i < count_; ++i) {
      const Open& r = open_[i];
      if (!is_finite(r.sum)) continue;  // a non-finite path value is dropped, as the render drops it
      uint64_t v[3];
      bool saturated = false;
      for (int c = 0; c < 3; ++c) v[c] = fixed.encode(double(r.sum[c]) * kPiD / double(r.albedo[c]), &saturated);
      map.add(r.key, v);
      if (saturated) ++map.saturated;
    }
    count_ = 0;
  }

 private:
  struct Open {
    CacheKey key;
    Vec3 albedo, beta, sum;
    int vertex = 0;
  };
  Open open_[kCachedPathVertices];
  int count_ = 0;
  int max_depth_;
};

}  // namespace envgrid
