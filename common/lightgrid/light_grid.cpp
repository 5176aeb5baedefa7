#include "common/lightgrid/light_grid.h"

#include <algorithm>
#include <stdexcept>

#include "common/sampling/quantize.h"
#include "common/sampling/rng.h"

namespace envgrid {

LightGrid::LightGrid(GridSize grid, int tiles, std::vector<uint8_t> modes, std::vector<uint32_t> learned_cdf)
    : grid_(grid), tiles_(tiles), modes_(std::move(modes)) {
  if (grid.x <= 0 || grid.y <= 0 || tiles <= 0 || modes_.size() != size_t(grid.cells()))
    throw std::invalid_argument("light grid: modes do not match the grid and tile counts");
  const size_t T = size_t(tiles);
  totals_.assign(size_t(grid.cells()), 0);
  entry_row_.assign(size_t(grid.cells()), kNoEntries);
  size_t learned = 0;
  for (int c = 0; c < grid.cells(); ++c) {
    if (modes_[size_t(c)] > uint8_t(CellMode::classic_chosen))
      throw std::invalid_argument("light grid: cell " + std::to_string(c) + " has an unknown mode " +
                                  std::to_string(modes_[size_t(c)]));
    if (modes_[size_t(c)] != uint8_t(CellMode::learned)) continue;
    if ((learned + 1) * T > learned_cdf.size())
      throw std::invalid_argument("light grid: fewer CDF rows than learned cells");
    const uint32_t* cell_cdf = &learned_cdf[learned * T];
    for (size_t t = 1; t < T; ++t)
      if (cell_cdf[t] < cell_cdf[t - 1])
        throw std::invalid_argument("light grid: cell " + std::to_string(c) + " has a decreasing CDF");
    totals_[size_t(c)] = cell_cdf[T - 1];
    entry_row_[size_t(c)] = uint32_t(learned++);
  }
  if (learned * T != learned_cdf.size())
    throw std::invalid_argument("light grid: " + std::to_string(learned_cdf.size() / T) + " CDF rows for " +
                                std::to_string(learned) + " learned cells");
  // Only learned cells are drawn from (the others call the classic sampler): only they get rows and
  // alias buckets, so an open scene's grid (a few dozen learned cells) is a few hundred kilobytes. An
  // empty cell is refused by its total.
  entries_.resize(learned * T);
  std::vector<uint32_t> counts(T);
  for (size_t row = 0; row < learned; ++row) {
    const uint32_t* cell_cdf = &learned_cdf[row * T];
    for (size_t t = 0; t < T; ++t) counts[t] = t == 0 ? cell_cdf[0] : cell_cdf[t] - cell_cdf[t - 1];
    build_alias_buckets(counts.data(), T, &entries_[row * T]);
  }
  cdf_ = std::move(learned_cdf);
}

LightGrid LightGrid::from_weights(GridSize grid, int tiles, const std::vector<double>& weights,
                                  const std::vector<double>& fallback, double defensive_mix,
                                  const std::vector<uint8_t>& classic_chosen) {
  std::vector<int32_t> row_of_cell(size_t(std::max(0, grid.cells())));
  for (size_t c = 0; c < row_of_cell.size(); ++c) row_of_cell[c] = int32_t(c);
  if (weights.size() != row_of_cell.size() * size_t(std::max(0, tiles)))
    throw std::invalid_argument("light grid: weights do not match the grid and tile counts");
  return from_weight_rows(grid, tiles, row_of_cell, weights, fallback, defensive_mix, classic_chosen);
}

LightGrid LightGrid::from_weight_rows(GridSize grid, int tiles, const std::vector<int32_t>& row_of_cell,
                                      const std::vector<double>& weights, const std::vector<double>& fallback,
                                      double defensive_mix, const std::vector<uint8_t>& classic_chosen) {
  const int cells = grid.cells();
  if (row_of_cell.size() != size_t(cells) || fallback.size() != size_t(tiles))
    throw std::invalid_argument("light grid: weight rows do not match the grid and tile counts");
  for (int32_t r : row_of_cell)
    if (r >= 0 && (size_t(r) + 1) * size_t(tiles) > weights.size())
      throw std::invalid_argument("light grid: a cell's weight row is outside the rows given");
  std::vector<uint32_t> cdf;
  std::vector<uint8_t> modes(static_cast<size_t>(cells), uint8_t(CellMode::classic_empty));
  double fallback_sum = 0;
  for (double f : fallback) fallback_sum += f;
  std::vector<double> w(static_cast<size_t>(tiles));
  for (int c = 0; c < cells; ++c) {
    const int32_t row = row_of_cell[size_t(c)];
    const double* v = row >= 0 ? &weights[size_t(row) * tiles] : nullptr;
    double sum = 0;
    if (v)
      for (int t = 0; t < tiles; ++t) sum += v[t];
    if (!(sum > 0)) continue;  // learned nothing: classic_empty
    if (!classic_chosen.empty() && classic_chosen[size_t(c)]) {
      modes[size_t(c)] = uint8_t(CellMode::classic_chosen);
      continue;
    }
    modes[size_t(c)] = uint8_t(CellMode::learned);
    for (int t = 0; t < tiles; ++t) {
      // Tiles without energy in the map stay impossible whatever was learned or mixed in.
      if (fallback[t] <= 0) {
        w[t] = 0;
        continue;
      }
      const double classic = fallback_sum > 0 ? fallback[t] / fallback_sum : 0;
      w[t] = (1 - defensive_mix) * (v[t] / sum) + defensive_mix * classic;
    }
    double wsum = 0;
    for (double x : w) wsum += x;
    const double scale = quantization_scale(wsum, size_t(tiles));
    uint32_t running = 0;
    for (int t = 0; t < tiles; ++t) {
      running += quantize_weight(w[t], scale);
      cdf.push_back(running);
    }
  }
  return LightGrid(grid, tiles, std::move(modes), std::move(cdf));
}

AdaptiveEnvSampler::AdaptiveEnvSampler(const EnvironmentMap& map, const EnvTiles& tiles, const LightGrid& grid,
                                       const CellMapper& cells, const ClassicEnvSampler& classic)
    : map_(&map), tiles_(&tiles), grid_(&grid), classic_(&classic), cells_(cells), texels_(map, tiles) {
  if (tiles.count() != grid.tiles())
    throw std::invalid_argument("adaptive sampler: tile counts of map and grid differ");
  if (&classic.map() != &map) throw std::invalid_argument("adaptive sampler: the classic sampler is of another map");
}

bool AdaptiveEnvSampler::sample_learned(int cell, uint64_t bits, float u1, float u2, EnvSample& out) const {
  int tile;
  uint32_t count;
  if (!grid_->sample_tile(cell, bits, tile, count)) return false;
  // Fresh bits for the texel: the tile choice used both halves of the product of `bits`.
  int x, y;
  uint32_t texel_count;
  if (!texels_.sample(tile, texel_bits(bits), x, y, texel_count)) return false;
  out.direction = map_->direction_in_texel(x, y, u1, u2);
  set_sample_texel(*map_, x, y, out);
  out.pdf = learned_pdf(count, cell, tile, texel_count, y);
  return true;
}

float AdaptiveEnvSampler::pdf_learned(int cell, Vec3 world_dir) const {
  int x, y;
  map_->texel_of(world_dir, x, y);
  const int tile = tiles_->tile_of_texel(x, y);
  const uint32_t count = grid_->tile_count(cell, tile);
  if (count == 0) return 0.0f;  // exactly 0: BSDF sampling takes this tile with full weight
  return learned_pdf(count, cell, tile, map_->sat().texel(x, y), y);
}

}  // namespace envgrid
