#include "common/lightcache/cache_key.h"

#include <cmath>
#include <limits>

#include "common/sampling/rng.h"

namespace envgrid {

uint64_t CacheKey::hash() const {
  uint64_t a = (uint64_t(uint32_t(ix)) << 32) | uint32_t(iy);
  uint64_t b = (uint64_t(uint32_t(iz)) << 32) | (uint64_t(uint16_t(level)) << 16) | (uint64_t(normal) << 8) | side;
  return mix64(mix64(a) ^ (b * 0x9e3779b97f4a7c15ULL));
}

CacheGeometry::CacheGeometry(const Camera& camera, int width, int height, float sample_size, const Bounds& bounds,
                             bool separate_sides)
    : separate(separate_sides) {
  camera_position = camera.position;
  const float tan_half_x = std::tan(0.5f * camera.yfov) * float(width) / float(height);
  screen_scale = sample_size * 2.0f * tan_half_x;
  float extent = 1.0f;
  if (!bounds.empty()) {
    Vec3 d = bounds.hi - bounds.lo;
    extent = std::max(1e-6f, std::max(d.x, std::max(d.y, d.z)));
    extent = std::max(extent, length(camera.position - 0.5f * (bounds.lo + bounds.hi)));
  }
  min_size = extent * 0x1.0p-20f;  // keys stay below 2^21 cells from the origin of a scene of this size
}

int CacheGeometry::level_of(Vec3 p) const {
  float t = std::max(screen_scale * length(p - camera_position), min_size);
  if (!std::isfinite(t)) t = min_size > 0 ? min_size : 1.0f;  // a non-finite point keys to some cell, never UB
  int exponent;
  std::frexp(t, &exponent);  // t = m 2^exponent, m in [0.5, 1): floor(log2 t) = exponent - 1
  return exponent - 1;
}

namespace {
int32_t cell_coordinate(float x, float inv_size) {
  const double c = std::floor(double(x) * double(inv_size));
  if (!(c == c)) return 0;  // NaN
  return int32_t(std::clamp(c, -2147483648.0, 2147483647.0));
}
}  // namespace

CacheKey CacheGeometry::key(Vec3 p, Vec3 n) const {
  CacheKey k;
  const int level = level_of(p);
  const float size = size_of_level(level);
  // A small bias along the normal so that an axis-aligned surface on a cell boundary falls in one cell.
  const Vec3 q = p + n * (1e-3f * size);
  const float inv = 1.0f / size;
  k.ix = cell_coordinate(q.x, inv);
  k.iy = cell_coordinate(q.y, inv);
  k.iz = cell_coordinate(q.z, inv);
  k.level = int16_t(level);
  const float ax = std::fabs(n.x), ay = std::fabs(n.y), az = std::fabs(n.z);
  const int axis = (ax >= ay && ax >= az) ? 0 : (ay >= az ? 1 : 2);
  k.normal = separate ? uint8_t(axis * 2 + (n[axis] < 0 ? 1 : 0)) : 0;
  return k;
}

Vec3 CacheGeometry::probe_point(const CacheKey& k, Vec3 p, int which) const {
  const float size = size_of_level(k.level);
  const float shift = (which == 0 ? -0.25f : 0.25f) * size;
  Vec3 c((float(k.ix) + 0.5f) * size + shift, (float(k.iy) + 0.5f) * size + shift, (float(k.iz) + 0.5f) * size + shift);
  const int axis = k.normal / 2;
  const float sign = (k.normal & 1) ? -1.0f : 1.0f;
  c[axis] = p[axis] + sign * 0.25f * size;
  return c;
}

CacheKey CacheGeometry::with_side(const Scene& scene, CacheKey k, Vec3 p, Vec3 n, uint64_t* shadow_rays) const {
  k.side = 0;
  if (!separate) return k;
  const Vec3 from = offset_ray_origin(p, n, scene.ray_offset_near_zero);
  for (int which = 0; which < 2; ++which) {
    const Vec3 to = probe_point(k, p, which) - from;
    const float dist = length(to);
    if (!(dist > 0)) continue;
    if (shadow_rays) ++*shadow_rays;
    if (scene.occluded(from, to / dist, dist)) k.side |= uint8_t(1u << which);
  }
  return k;
}

}  // namespace envgrid
