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

// Camera-space cell mapping: plain data, no scene access.
struct CellMapper {
  Vec3 origin, right, up, forward;
  GridSize size;
  CellMapper() = default;
  CellMapper(const Camera& c, GridSize s) : origin(c.position), right(c.right), up(c.up), forward(c.forward), size(s) {}
  int cell_of(Vec3 p) const {
    Vec3 v = p - origin;
    float cx = dot(v, right), cy = dot(v, up), cz = dot(v, forward);
    float len = std::sqrt(cx * cx + cy * cy + cz * cz);
    if (!(len > 0)) return (size.y / 2) * size.x + size.x / 2;  // the camera centre: the forward cell
    float azimuth = std::atan2(cx, cz);                            // [-pi, pi], 0 = forward
    float polar = std::acos(std::clamp(cy / len, -1.0f, 1.0f));    // [0, pi], 0 = up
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
