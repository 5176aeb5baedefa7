// The light grid (ALGORITHM.md §3-5): a Gx x Gy spherical grid of cells in camera space, each holding an
// integer CDF over the environment tiles. A shading point's cell is the cell of the direction from the
// camera centre to it, in the camera frame: azimuth around the camera's up axis (0 = forward) across
// Gx, polar angle from up across Gy. Every point, in front of or behind the camera, has a cell.
//
// The adaptive sampler draws a tile from the point's cell (p_cj = q_cj / Q_c), then a texel inside the
// tile from the map's SAT (q_i / Q_tile), then a direction uniform in the texel's solid angle:
//   p(direction) = p_cj * q_i / Q_tile / dOmega_i.
// sample_direction and pdf_direction read the same integers. A tile with q_cj = 0 has pdf exactly 0:
// only BSDF sampling (MIS) reaches it.
#pragma once
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "common/env/environment_map.h"
#include "common/lightgrid/env_tiles.h"
#include "common/scene/scene.h"

namespace envgrid {

struct GridSize {
  int x = 100, y = 50;
  int cells() const { return x * y; }
};

// atan2(y, x) in [-pi, pi] to about 1e-5 rad: the odd polynomial of Abramowitz & Stegun 4.4.49 on the
// octant-folded ratio. A cell is 3.6 degrees (0.063 rad), and learning and rendering call the same
// function, so libm's last bits buy nothing; its atan2 and acos were ~3 % of an adaptive render.
inline float cell_atan2(float y, float x) {
  const float ax = std::fabs(x), ay = std::fabs(y);
  const float big = std::max(ax, ay), small = std::min(ax, ay);
  const float a = big > 0 ? small / big : 0.0f, s = a * a;
  float r = a * (0.9998660f + s * (-0.3302995f + s * (0.1801410f + s * (-0.0851330f + s * 0.0208351f))));
  if (ay > ax) r = 0.5f * kPi - r;
  if (x < 0) r = kPi - r;
  return y < 0 ? -r : r;
}

// Camera-space cell mapping: plain data, no scene access.
struct CellMapper {
  Vec3 origin, right, up, forward;
  GridSize size;
  CellMapper() = default;
  CellMapper(const Camera& c, GridSize s) : origin(c.position), right(c.right), up(c.up), forward(c.forward), size(s) {}
  int cell_of(Vec3 p) const {
    Vec3 v = p - origin;
    float cx = dot(v, right), cy = dot(v, up), cz = dot(v, forward);
    const float horizontal = std::sqrt(cx * cx + cz * cz);
    if (!(horizontal > 0 || std::fabs(cy) > 0)) return (size.y / 2) * size.x + size.x / 2;  // the camera centre: forward
    const float azimuth = cell_atan2(cx, cz);     // [-pi, pi], 0 = forward
    const float polar = cell_atan2(horizontal, cy);  // [0, pi], 0 = up
    int gx = int((azimuth + kPi) * (0.5f * kInvPi) * float(size.x));
    int gy = int(polar * kInvPi * float(size.y));
    gx = std::clamp(gx, 0, size.x - 1);
    gy = std::clamp(gy, 0, size.y - 1);
    return gy * size.x + gx;
  }
};

class LightGrid {
 public:
  // cdf: cells x tiles cumulative counts (entry j = sum of q over tiles [0, j]), learned: one flag per
  // cell (0 = fell back to the classic tile distribution).
  LightGrid(GridSize grid, int tiles, std::vector<uint32_t> cdf, std::vector<uint8_t> learned);

  GridSize grid() const { return grid_; }
  int tiles() const { return tiles_; }
  const std::vector<uint32_t>& cdf() const { return cdf_; }
  const std::vector<uint8_t>& learned() const { return learned_; }
  size_t memory_bytes() const { return cdf_.size() * sizeof(uint32_t) + learned_.size(); }

  uint32_t cell_total(int cell) const { return cdf_[size_t(cell) * tiles_ + (tiles_ - 1)]; }
  uint32_t tile_count(int cell, int tile) const {
    const uint32_t* c = &cdf_[size_t(cell) * tiles_];
    return tile == 0 ? c[0] : c[tile] - c[tile - 1];
  }
  // A tile with probability tile_count / cell_total; false when the cell is empty (no energy anywhere).
  bool sample_tile(int cell, uint64_t random_bits, int& tile) const;

  // Per-cell weights -> quantised CDFs (cells that learned nothing get the fallback weights).
  static LightGrid from_weights(GridSize grid, int tiles, const std::vector<double>& weights,
                                const std::vector<double>& fallback, double defensive_mix);

 private:
  GridSize grid_;
  int tiles_;
  std::vector<uint32_t> cdf_;
  std::vector<uint8_t> learned_;
};

// The render-phase sampler: the integrator's light interface, like ClassicEnvSampler's.
class AdaptiveEnvSampler {
 public:
  AdaptiveEnvSampler(const EnvironmentMap& map, const EnvTiles& tiles, const LightGrid& grid, const CellMapper& cells);

  // The integrator's light interface; the context of a shading point is its cell.
  struct Context {
    int cell = 0;
  };
  Context context(Vec3 position) const { return {cells_.cell_of(position)}; }
  bool sample_direction(Context c, uint64_t bits, float u1, float u2, EnvSample& out) const {
    return sample_in_cell(c.cell, bits, u1, u2, out);
  }
  float pdf_direction(Context c, Vec3 world_dir) const { return pdf_in_cell(c.cell, world_dir); }
  Vec3 eval(Vec3 world_dir) const { return map_->eval(world_dir); }

  // For tests: the pdf in a given cell.
  float pdf_in_cell(int cell, Vec3 world_dir) const;
  bool sample_in_cell(int cell, uint64_t bits, float u1, float u2, EnvSample& out) const;
  const CellMapper& cells() const { return cells_; }

 private:
  const EnvironmentMap* map_;
  const EnvTiles* tiles_;
  const LightGrid* grid_;
  CellMapper cells_;
};

}  // namespace envgrid
