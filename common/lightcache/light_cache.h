// The light cache (docs/method/lightcache.md): per cell of CacheGeometry, the sum of the prepass's irradiance
// records (a lookup applies the local albedo / pi, so texture detail survives) in 64-bit fixed point,
// and their count. Sums are integers, so the cache's bytes are the same for any thread count and any
// split of the prepass into parts. A record's own emission is never cached (the render adds it).
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "common/lightcache/cache_key.h"
#include "common/material/bsdf.h"

namespace envgrid {

enum class GiMode : uint32_t { brute = 0, lightcache = 1 };
const char* gi_name(GiMode m);
GiMode parse_gi(const std::string& name);  // throws std::invalid_argument naming the value

struct LightCacheSettings {
  float sample_size = 0.02f;  // fraction of the image width at a point's distance (--lc-sample-size)
  // Vertices at least this rough are cached and read. Measured (docs/lightcache.md): 0.2 against SHaRC's
  // 0.4 halved the error at equal spp on the demo room (mean vs brute force 1.0005 against 1.0040) and
  // cut it 1.45x on grey_white_room (mean unchanged), and is faster.
  float roughness = 0.2f;
  float retrace = 1.0f;      // a segment shorter than retrace * sqrt(3) * cell size is traced for real
  uint32_t min_samples = 5;  // a cell with fewer records is traced for real (V-Ray's Nearest N)
  bool separate = true;      // normal classes and side probes (CacheGeometry); off only in the leak test
};

// Vertices the cache records and answers for: opaque and at least as rough as the threshold.
inline bool is_cacheable(const BsdfParams& p, const LightCacheSettings& s) {
  return p.transmission <= 0.0f && p.roughness >= s.roughness;
}
// A bounce after which the next vertex may read the cache: a rough, non-delta scattering.
inline bool bounce_is_rough(const BsdfParams& p, bool delta, const LightCacheSettings& s) {
  return !delta && p.roughness >= s.roughness;
}
// A segment long enough to leave its end's cell (cell_size there): shorter ones (corners, contact
// shadows) are traced for real, not read.
inline bool beyond_retrace(float segment_length, float cell_size, const LightCacheSettings& s) {
  return segment_length >= s.retrace * 1.7320508f * cell_size;
}

// Sums for three depth windows: a path that reads the cache at its bounce j (1..3) gets what a brute-force
// path from there would still have counted within the render's max depth (window j - 1 holds max_depth
// - j + 1 more scatterings), so the cache never adds bounces that brute force would not trace.
constexpr int kCacheWindows = 3;

struct CacheEntry {
  CacheKey key;
  uint64_t sum[kCacheWindows][3] = {};
  uint64_t count = 0;
};

// Fixed point of one frame: a record of value v adds min(v / unit * 2^24, cap) per channel, where unit is
// the frame's light scale (map luminance integral + pi x brightest emitter) and cap keeps any cell's sum
// below 2^64 whatever the records: cap = (2^64 - 1) / (paths x records per path).
struct CacheFixedPoint {
  double unit = 1;
  uint64_t cap = 0;
  static constexpr double kScale = 16777216.0;  // 2^24
  static CacheFixedPoint for_frame(double unit, uint64_t paths, int records_per_path);
  uint64_t encode(double v, bool* saturated) const;
  double decode(double fixed) const { return fixed / kScale * unit; }
};

// What the prepass's paths say of where a render path would read the cache, for `--gi auto`
// (gi_choice.h): paths whose first bounce hit the scene, and paths that reached a vertex where a render
// path would read the cache (bounces 1-3 after a rough bounce, a cacheable surface, beyond the retrace
// distance; such a path is counted once).
struct CacheReadCounts {
  uint64_t first_bounce_hits = 0, reads = 0;
  void add(const CacheReadCounts& o) {
    first_bounce_hits += o.first_bounce_hits;
    reads += o.reads;
  }
};

// Sums of the records of some prepass paths, sorted by key: parts merge exactly, in any order.
struct LightCacheSums {
  std::vector<CacheEntry> entries;
  uint64_t records = 0, saturated = 0;
  CacheReadCounts read_counts;
  void add(const LightCacheSums& other);
};

// One thread's records before they are sorted: an open-addressing table (linear probing, power-of-two
// size, at most half full; an entry with count 0 is an empty slot). std::unordered_map here was 8 % of
// a prepass. Its slot order never leaves it: drain_into sorts.
class CacheRecordMap {
 public:
  void add(const CacheKey& key, const uint64_t value[kCacheWindows][3]);
  void drain_into(LightCacheSums& sums);  // merges (integer adds) and clears
  uint64_t records = 0, saturated = 0;
  CacheReadCounts read_counts;  // of this thread's paths

 private:
  void grow();
  std::vector<CacheEntry> slots_;
  size_t used_ = 0;
};

// The finished cache: entries and an open-addressing table over them, read-only during the render.
class LightCache {
 public:
  LightCache() = default;
  LightCache(LightCacheSums sums, CacheGeometry geometry, CacheFixedPoint fixed, LightCacheSettings settings);

  // Irradiance-like value at a surface point (normal facing the query's side), read at a point jittered
  // by (u1, u2) over one cell in the tangent plane (Binder et al. 2019: no visible blocks; the jitter's
  // noise averages over pixel samples). False when the cell is missing or holds too few records.
  // `window`: the reading path's bounce - 1 (0..kCacheWindows - 1); `cell_size`: geometry().cell_size(p),
  // which the caller has for its retrace test.
  bool lookup(const Scene& scene, Vec3 p, Vec3 geometric_normal, float cell_size, int window, float u1, float u2,
              Vec3& irradiance, uint64_t* shadow_rays = nullptr) const;
  const CacheEntry* find(const CacheKey& key) const;

  const CacheGeometry& geometry() const { return geometry_; }
  const CacheFixedPoint& fixed_point() const { return fixed_; }
  const LightCacheSettings& settings() const { return settings_; }
  const std::vector<CacheEntry>& entries() const { return sums_.entries; }
  const LightCacheSums& sums() const { return sums_; }
  size_t memory_bytes() const { return sums_.entries.size() * sizeof(CacheEntry) + table_.size() * sizeof(uint32_t); }

 private:
  LightCacheSums sums_;
  CacheGeometry geometry_;
  CacheFixedPoint fixed_;
  LightCacheSettings settings_;
  std::vector<uint32_t> table_;  // entry index + 1; 0 = empty
  uint64_t mask_ = 0;
};

// The cache as bytes (a section of the light-grid blob, proto/lightgrid_blob.md): fixed point, geometry,
// settings and the sorted entries. Parsing checks sizes and order and names the problem.
void append_cache_section(std::vector<uint8_t>& out, const LightCache& cache);
void append_sums_section(std::vector<uint8_t>& out, const LightCacheSums& sums);
LightCache parse_cache_section(const uint8_t* data, size_t size, const std::string& name);
LightCacheSums parse_sums_section(const uint8_t* data, size_t size, const std::string& name);

}  // namespace envgrid
