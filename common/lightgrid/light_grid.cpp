#include "common/lightgrid/light_grid.h"

#include <algorithm>
#include <stdexcept>

#include "common/sampling/quantize.h"
#include "common/sampling/rng.h"

namespace envgrid {

LightGrid::LightGrid(GridSize grid, int tiles, std::vector<uint32_t> cdf, std::vector<uint8_t> learned)
    : grid_(grid), tiles_(tiles), cdf_(std::move(cdf)), learned_(std::move(learned)) {
  if (grid.x <= 0 || grid.y <= 0 || tiles <= 0 || cdf_.size() != size_t(grid.cells()) * tiles ||
      learned_.size() != size_t(grid.cells()))
    throw std::invalid_argument("light grid: arrays do not match the grid and tile counts");
  for (int c = 0; c < grid.cells(); ++c)
    for (int t = 1; t < tiles; ++t)
      if (cdf_[size_t(c) * tiles + t] < cdf_[size_t(c) * tiles + t - 1])
        throw std::invalid_argument("light grid: cell " + std::to_string(c) + " has a decreasing CDF");
}

bool LightGrid::sample_tile(int cell, uint64_t random_bits, int& tile) const {
  const uint32_t* c = &cdf_[size_t(cell) * tiles_];
  const uint32_t total = c[tiles_ - 1];
  if (total == 0) return false;
  const uint32_t target = uniform_below(random_bits, total);
  // First tile whose cumulative count exceeds the target: it has a non-zero count by construction.
  tile = int(std::upper_bound(c, c + tiles_, target) - c);
  return true;
}

LightGrid LightGrid::from_weights(GridSize grid, int tiles, const std::vector<double>& weights,
                                  const std::vector<double>& fallback, double defensive_mix) {
  const int cells = grid.cells();
  std::vector<uint32_t> cdf(size_t(cells) * tiles);
  std::vector<uint8_t> learned(cells, 0);
  double fallback_sum = 0;
  for (double f : fallback) fallback_sum += f;
  std::vector<double> w(tiles);
  for (int c = 0; c < cells; ++c) {
    const double* v = &weights[size_t(c) * tiles];
    double sum = 0;
    for (int t = 0; t < tiles; ++t) sum += v[t];
    learned[c] = sum > 0;
    for (int t = 0; t < tiles; ++t) {
      // Tiles without energy in the map stay impossible whatever was learned or mixed in.
      if (fallback[t] <= 0) { w[t] = 0; continue; }
      double classic = fallback_sum > 0 ? fallback[t] / fallback_sum : 0;
      w[t] = sum > 0 ? (1 - defensive_mix) * (v[t] / sum) + defensive_mix * classic : classic;
    }
    double wsum = 0;
    for (double x : w) wsum += x;
    const double scale = quantization_scale(wsum, size_t(tiles));
    uint32_t running = 0;
    for (int t = 0; t < tiles; ++t) {
      running += quantize_weight(w[t], scale);
      cdf[size_t(c) * tiles + t] = running;
    }
  }
  return LightGrid(grid, tiles, std::move(cdf), std::move(learned));
}

AdaptiveEnvSampler::AdaptiveEnvSampler(const EnvironmentMap& map, const EnvTiles& tiles, const LightGrid& grid,
                                       const CellMapper& cells)
    : map_(&map), tiles_(&tiles), grid_(&grid), cells_(cells) {
  if (tiles.count() != grid.tiles()) throw std::invalid_argument("adaptive sampler: tile counts of map and grid differ");
}

bool AdaptiveEnvSampler::sample_in_cell(int cell, uint64_t bits, float u1, float u2, EnvSample& out) const {
  int tile;
  if (!grid_->sample_tile(cell, bits, tile)) return false;
  // Fresh bits for the texel: the tile choice used the high part of `bits` through a multiply.
  int x, y;
  if (!map_->sat().sample(tiles_->rect(tile), mix64(bits ^ 0x5851f42d4c957f2dULL), x, y)) return false;
  out.direction = map_->direction_in_texel(x, y, u1, u2);
  out.radiance = map_->texel(x, y) * map_->intensity();
  const double p_tile = double(grid_->tile_count(cell, tile)) / double(grid_->cell_total(cell));
  out.pdf = float(p_tile * double(map_->sat().texel(x, y)) / double(tiles_->sum(tile)) / map_->texel_solid_angle(y));
  return true;
}

float AdaptiveEnvSampler::pdf_in_cell(int cell, Vec3 world_dir) const {
  int x, y;
  map_->texel_of(world_dir, x, y);
  const int tile = tiles_->tile_of_texel(x, y);
  const uint32_t count = grid_->tile_count(cell, tile);
  if (count == 0) return 0.0f;  // exactly 0: BSDF sampling takes this tile with full weight
  const double p_tile = double(count) / double(grid_->cell_total(cell));
  return float(p_tile * double(map_->sat().texel(x, y)) / double(tiles_->sum(tile)) / map_->texel_solid_angle(y));
}

}  // namespace envgrid
