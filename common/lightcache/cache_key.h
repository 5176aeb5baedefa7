// Where a light-cache sample lives (docs/method/lightcache.md): a cube of the world whose size grows with the
// distance from the camera (V-Ray's "screen" sample size: a fraction of the image width at that
// distance, on power-of-two levels as in SHaRC), the dominant axis and sign of the geometric normal
// (six classes: the two sides of a wall, or floor and wall, never share a cell) and two side bits from
// visibility probes (samples are kept apart by which of the cell's two probe points they see: a floor
// running under a thin wall is one cell per room; the probes are half a cell apart along both tangent
// axes, so a wall thinner than that cannot hold both). The key depends only on the position,
// the normal and the fixed camera, never on the path, so prepass and render agree.
#pragma once
#include <cstdint>

#include "common/math/vec.h"
#include "common/scene/scene.h"

namespace envgrid {

struct CacheKey {
  int32_t ix = 0, iy = 0, iz = 0;
  int16_t level = 0;   // cell size 2^level world units
  uint8_t normal = 0;  // 0..5: axis * 2 + (component < 0)
  uint8_t side = 0;    // bit k: the sample does not see the cell's probe point k
  bool operator==(const CacheKey& o) const {
    return ix == o.ix && iy == o.iy && iz == o.iz && level == o.level && normal == o.normal && side == o.side;
  }
  bool operator<(const CacheKey& o) const {
    if (level != o.level) return level < o.level;
    if (normal != o.normal) return normal < o.normal;
    if (side != o.side) return side < o.side;
    if (ix != o.ix) return ix < o.ix;
    if (iy != o.iy) return iy < o.iy;
    return iz < o.iz;
  }
  uint64_t hash() const;
};

// The cell-size rule of one frame: size(p) = 2^floor(log2(max(scale * |p - camera|, min_size))).
class CacheGeometry {
 public:
  CacheGeometry() = default;
  // sample_size: fraction of the image width at the point's distance (V-Ray's default 0.02).
  CacheGeometry(const Camera& camera, int width, int height, float sample_size, const Bounds& scene_bounds,
                bool separate = true);
  int level_of(Vec3 p) const;
  static float size_of_level(int level) { return std::ldexp(1.0f, level); }
  float cell_size(Vec3 p) const { return size_of_level(level_of(p)); }
  // The key of a point on a surface, side bits 0 (with_side sets them).
  CacheKey key(Vec3 p, Vec3 geometric_normal) const;
  // Probe point k (0, 1) of a key's cell for a sample at p: the cell's centre moved a quarter cell back
  // (k = 0) or forward (k = 1) along both tangent axes, and along the normal axis to a quarter cell
  // above p (above the surface on the sample's side, for flat cells).
  Vec3 probe_point(const CacheKey& key, Vec3 p, int k) const;
  // Keys the sample at p (normal facing its side) with its side bits, one shadow ray per probe.
  CacheKey key_with_side(const Scene& scene, Vec3 p, Vec3 geometric_normal, uint64_t* shadow_rays = nullptr) const {
    return with_side(scene, key(p, geometric_normal), p, geometric_normal, shadow_rays);
  }
  // `key` with its side bits set as seen from p (the lookup's key comes from a jittered point).
  CacheKey with_side(const Scene& scene, CacheKey key, Vec3 p, Vec3 geometric_normal, uint64_t* shadow_rays) const;

  Vec3 camera_position;
  float screen_scale = 0;  // sample_size * image width at distance 1 (2 tan(horizontal fov / 2))
  float min_size = 0;      // a floor from the scene's size, so keys stay within int32
  // Normal classes and side probes; off only to show what they prevent (the leak test's leaking key).
  bool separate = true;
};

}  // namespace envgrid
