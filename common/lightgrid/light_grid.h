// The light grid (docs/method/algorithm.md §3-5): a Gx x Gy spherical grid of cells in camera space, each holding an
// integer CDF over the environment tiles. A shading point's cell is the cell of the direction from the
// camera centre to it, in the camera frame: azimuth around the camera's up axis (0 = forward) across
// Gx, polar angle from up across Gy. Every point, in front of or behind the camera, has a cell.
//
// The adaptive sampler draws a tile from the point's cell (p_cj = q_cj / Q_c), then a texel inside the
// tile (q_i / Q_tile, the SAT's integers), then a direction uniform in the texel's solid angle:
//   p(direction) = p_cj * q_i / Q_tile / dOmega_i.
// Both draws are integer alias tables (one bucket read each, no search); sample_direction and
// pdf_direction read the same integers. A tile with q_cj = 0 has pdf exactly 0: only BSDF sampling (MIS)
// reaches it. Cells whose mode is classic use the classic sampler unchanged.
#pragma once
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "common/env/classic_env_sampler.h"
#include "common/env/environment_map.h"
#include "common/lightgrid/env_tiles.h"
#include "common/lightgrid/tile_texel_sampler.h"
#include "common/sampling/quantize.h"
#include "common/scene/scene.h"
#include "common/util/prefetch.h"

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
    if (!(horizontal > 0 || std::fabs(cy) > 0))
      return (size.y / 2) * size.x + size.x / 2;     // the camera centre: forward
    const float azimuth = cell_atan2(cx, cz);        // [-pi, pi], 0 = forward
    const float polar = cell_atan2(horizontal, cy);  // [0, pi], 0 = up
    int gx = int((azimuth + kPi) * (0.5f * kInvPi) * float(size.x));
    int gy = int(polar * kInvPi * float(size.y));
    gx = std::clamp(gx, 0, size.x - 1);
    gy = std::clamp(gy, 0, size.y - 1);
    return gy * size.x + gx;
  }
};

// What a cell's shading points sample (stored per cell in the blob, so every worker makes the same choice).
enum class CellMode : uint8_t {
  classic_empty = 0,   // learned nothing: the classic sampler
  learned = 1,         // the cell's learned tile distribution
  classic_chosen = 2,  // learned, but no better than classic within its learning noise: the classic sampler
};

class LightGrid {
 public:
  // modes: one per cell (CellMode values); learned_cdf: for each learned cell, in cell order, its tiles'
  // cumulative counts (entry j = sum of q over tiles [0, j]). Classic cells sample the classic sampler
  // and have no row.
  LightGrid(GridSize grid, int tiles, std::vector<uint8_t> modes, std::vector<uint32_t> learned_cdf);

  GridSize grid() const { return grid_; }
  int tiles() const { return tiles_; }
  // The learned cells' cumulative counts it was built from, in cell order (the blob's layout).
  const std::vector<uint32_t>& cdf() const { return cdf_; }
  const std::vector<uint8_t>& modes() const { return modes_; }
  CellMode mode(int cell) const { return CellMode(modes_[size_t(cell)]); }
  bool samples_classic(int cell) const { return modes_[size_t(cell)] != uint8_t(CellMode::learned); }
  size_t memory_bytes() const {
    return modes_.size() + entries_.size() * sizeof(AliasBucket) +
           (cdf_.size() + totals_.size() + entry_row_.size()) * sizeof(uint32_t);
  }

  // A learned cell's total count and tile counts (0 for a classic cell, which draws no tile).
  uint32_t cell_total(int cell) const { return totals_[size_t(cell)]; }
  uint32_t tile_count(int cell, int tile) const {
    const uint32_t row = entry_row_[size_t(cell)];
    if (row == kNoEntries) return 0;
    const size_t i = size_t(row) * tiles_ + tile;
    return tile == 0 ? cdf_[i] : cdf_[i] - cdf_[i - 1];
  }
  // A tile with probability tile_count / cell_total, and that count, in one bucket read (an integer
  // alias table per cell); false when the cell is empty (no energy anywhere).
  // (Learned cells only: the others have no buckets.)
  bool sample_tile(int cell, uint64_t random_bits, int& tile, uint32_t& count) const {
    const uint32_t total = totals_[size_t(cell)];
    if (total == 0 || entry_row_[size_t(cell)] == kNoEntries) return false;
    const AliasDraw d = draw_alias(learned_buckets(cell), uint32_t(tiles_), total, random_bits);
    tile = int(d.index);
    count = d.count;
    return true;
  }

  // A cache hint for sample_tile(cell, random_bits, ...): starts loading the bucket it will read.
  void prefetch_tile_draw(int cell, uint64_t random_bits) const {
    if (entry_row_[size_t(cell)] == kNoEntries) return;
    prefetch_line(learned_buckets(cell) + alias_bucket_of(uint32_t(tiles_), random_bits));
  }

  // Per-cell weights -> quantised CDFs (cells that learned nothing get the fallback weights and mode
  // classic_empty). classic_chosen: cells to mark classic_chosen (empty = none).
  static LightGrid from_weights(GridSize grid, int tiles, const std::vector<double>& weights,
                                const std::vector<double>& fallback, double defensive_mix,
                                const std::vector<uint8_t>& classic_chosen = {});
  // The same from weights given for some cells only: row_of_cell[c] is c's row in rows (tiles values
  // each), or -1 for a cell with no weights (learning's few learned cells, without a dense copy).
  static LightGrid from_weight_rows(GridSize grid, int tiles, const std::vector<int32_t>& row_of_cell,
                                    const std::vector<double>& rows, const std::vector<double>& fallback,
                                    double defensive_mix, const std::vector<uint8_t>& classic_chosen = {});

 private:
  GridSize grid_;
  int tiles_;
  std::vector<uint8_t> modes_;
  static constexpr uint32_t kNoEntries = 0xffffffffu;
  const AliasBucket* learned_buckets(int cell) const { return &entries_[size_t(entry_row_[size_t(cell)]) * tiles_]; }
  std::vector<uint32_t> cdf_;         // learned cells x tiles cumulative counts (the blob's layout)
  std::vector<uint32_t> totals_;      // per cell: its total count (0 when not learned)
  std::vector<uint32_t> entry_row_;   // per cell: its row in cdf_ and entries_, kNoEntries if not learned
  std::vector<AliasBucket> entries_;  // per learned cell, one bucket per tile: a draw reads one of them
};

// The render-phase sampler: the integrator's light interface, like ClassicEnvSampler's. Cells marked
// classic call the classic sampler itself (same bits, same pdf), so they cost nothing over it.
class AdaptiveEnvSampler {
 public:
  AdaptiveEnvSampler(const EnvironmentMap& map, const EnvTiles& tiles, const LightGrid& grid, const CellMapper& cells,
                     const ClassicEnvSampler& classic);

  // The integrator's light interface; the context of a shading point is its cell (-1: a classic cell).
  struct Context {
    int cell = -1;
  };
  Context context(Vec3 position) const {
    const int cell = cells_.cell_of(position);
    return {grid_->samples_classic(cell) ? -1 : cell};
  }
  // Vertices after kGridLastVertex sample classic: a cell's tiles are learned from the points it pools,
  // and a deep vertex (a sill, a shelf's underside, a grazing glossy lobe) is where one point sees light
  // its cell's others do not; its throughput is small, so the grid gains little there, while a tile the
  // cell under-weights made a firefly (grey_white_room: one pixel of one seed held 92 % of the image's
  // error; measured in docs/adaptive_sampling.md, issue 22).
  static constexpr int kGridLastVertex = 1;
  Context at_vertex(Context c, int vertex) const { return vertex > kGridLastVertex ? Context{-1} : c; }
  bool sample_direction(Context c, uint64_t bits, float u1, float u2, EnvSample& out) const {
    return c.cell < 0 ? classic_->sample_direction(bits, u1, u2, out) : sample_learned(c.cell, bits, u1, u2, out);
  }
  float pdf_direction(Context c, Vec3 world_dir) const {
    return c.cell < 0 ? classic_->pdf_direction(world_dir) : pdf_learned(c.cell, world_dir);
  }
  Vec3 eval(Vec3 world_dir) const { return map_->eval(world_dir); }
  // Cache hints (no effect on values). At the hit: starts loading the tile bucket that
  // sample_direction(c, bits, ...) reads first. Before the light sample: reads it and starts loading the
  // texel bucket it leads to.
  void prefetch_at(Context c, uint64_t bits) const {
    if (c.cell >= 0) grid_->prefetch_tile_draw(c.cell, bits);
  }
  void prefetch_sample(Context c, uint64_t bits) const {
    int tile;
    uint32_t count;
    if (c.cell >= 0 && grid_->sample_tile(c.cell, bits, tile, count)) texels_.prefetch(tile, texel_bits(bits));
  }

  // For tests: the pdf in a given cell, and a sample from it (classic cells included).
  float pdf_in_cell(int cell, Vec3 world_dir) const {
    return pdf_direction({grid_->samples_classic(cell) ? -1 : cell}, world_dir);
  }
  bool sample_in_cell(int cell, uint64_t bits, float u1, float u2, EnvSample& out) const {
    return sample_direction({grid_->samples_classic(cell) ? -1 : cell}, bits, u1, u2, out);
  }
  const CellMapper& cells() const { return cells_; }
  size_t memory_bytes() const { return texels_.memory_bytes(); }

 private:
  bool sample_learned(int cell, uint64_t bits, float u1, float u2, EnvSample& out) const;
  float pdf_learned(int cell, Vec3 world_dir) const;
  static uint64_t texel_bits(uint64_t bits) { return mix64(bits ^ 0x5851f42d4c957f2dULL); }
  // p_cj q_i / Q_j / dOmega_i: one expression for the sample and the pdf, so they agree bit for bit.
  float learned_pdf(uint32_t tile_count, int cell, int tile, uint32_t texel_count, int y) const {
    const double p_tile = double(tile_count) / double(grid_->cell_total(cell));
    return float(p_tile * double(texel_count) / double(tiles_->sum(tile)) / map_->texel_solid_angle(y));
  }

  const EnvironmentMap* map_;
  const EnvTiles* tiles_;
  const LightGrid* grid_;
  const ClassicEnvSampler* classic_;
  CellMapper cells_;
  TileTexelSampler texels_;
};

}  // namespace envgrid
