// Equirectangular environment map: radiance lookup, the direction <-> texel mapping of docs/method/algorithm.md §1
// (row 0 = zenith, +X at the image centre, -Z at s = 0.25), rotation about +Y, and the integer SAT of
// its sampling weights (luminance x solid angle) that both environment samplers draw from.
#pragma once
#include <string>
#include <vector>

#include "common/math/vec.h"
#include "common/sampling/summed_area_table.h"
#include "common/util/prefetch.h"

namespace envgrid {

class EnvironmentMap {
 public:
  // Takes linear RGB texels, row-major from the top row. Non-finite or negative values become 0;
  // their count is reported by sanitized_texels().
  EnvironmentMap(int width, int height, std::vector<Vec3> texels, float rotation_degrees = 0.0f,
                 float intensity = 1.0f);
  // Reads an .hdr or .exr (any size, tiled or mip-mapped: the top level is used). Throws
  // std::runtime_error naming the file and the problem.
  static EnvironmentMap load(const std::string& path, float rotation_degrees = 0.0f, float intensity = 1.0f);

  int width() const { return width_; }
  int height() const { return height_; }
  size_t sanitized_texels() const { return sanitized_; }
  float rotation_degrees() const { return rotation_degrees_; }
  float intensity() const { return intensity_; }
  const SummedAreaTable& sat() const { return sat_; }
  const Vec3& texel(int x, int y) const { return texels_[size_t(y) * width_ + x]; }

  // World direction -> the map's own frame (undoes the rotation) and back.
  Vec3 to_map(Vec3 world_dir) const {
    return {cos_r_ * world_dir.x - sin_r_ * world_dir.z, world_dir.y, sin_r_ * world_dir.x + cos_r_ * world_dir.z};
  }
  Vec3 to_world(Vec3 map_dir) const {
    return {cos_r_ * map_dir.x + sin_r_ * map_dir.z, map_dir.y, -sin_r_ * map_dir.x + cos_r_ * map_dir.z};
  }

  // Texel seen in a world direction (nearest lookup).
  void texel_of(Vec3 world_dir, int& x, int& y) const;
  // Radiance seen in a world direction, intensity applied.
  Vec3 eval(Vec3 world_dir) const {
    int x, y;
    texel_of(world_dir, x, y);
    return texel(x, y) * intensity_;
  }
  // A world direction uniformly distributed in solid angle over texel (x, y), from two uniforms; it
  // always maps back to (x, y) through texel_of (a point within rounding of an edge is moved inside).
  Vec3 direction_in_texel(int x, int y, float u1, float u2) const;
  double texel_solid_angle(int y) const { return row_solid_angle_[y]; }
  // sum of luminance(texel) x solid angle over the map, intensity not applied (learning's unit).
  double luminance_integral() const { return luminance_integral_; }

 private:
  int width_, height_;
  std::vector<Vec3> texels_;
  std::vector<double> row_solid_angle_;
  double luminance_integral_ = 0;
  std::vector<double> row_cos_;  // cos(pi j / H), j = 0..H
  double edge_margin_x_ = 0, edge_margin_y_ = 0;
  Vec3 map_direction_in_texel(int x, int y, double u1, double u2) const;
  SummedAreaTable sat_;
  size_t sanitized_ = 0;
  float rotation_degrees_, intensity_;
  float cos_r_, sin_r_;
};

// Plain-data environment sample: direction and solid-angle pdf, and where the texel's radiance lies.
// The radiance is read only when it is needed (after the shadow ray, which is occluded more often than
// not indoors); the samplers prefetch it, so the read does not stall the draw's chain of cache misses.
struct EnvSample {
  Vec3 direction;
  float pdf = 0;
  const Vec3* texel = nullptr;
  float intensity = 1;
  Vec3 radiance() const { return *texel * intensity; }
};

// Fills out's radiance source from texel (x, y) and starts loading it into the cache.
inline void set_sample_texel(const EnvironmentMap& map, int x, int y, EnvSample& out) {
  out.texel = &map.texel(x, y);
  out.intensity = map.intensity();
  prefetch_line(out.texel);
}

}  // namespace envgrid
