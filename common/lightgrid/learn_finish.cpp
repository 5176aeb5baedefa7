// The end of learning: the summed rounds into the LightGrid, and the classic choice (learn_finish.h).
#include "common/lightgrid/learn_finish.h"

#include <algorithm>
#include <chrono>
#include <stdexcept>
#include <string>

#include "common/lightgrid/cell_pooling.h"

namespace envgrid {

bool cell_gains_too_little(const double* a, const double* b, const double* classic, int tiles,
                           double classic_below_gain) {
  if (!(classic_below_gain > 0)) return false;
  const size_t T = size_t(tiles);
  double sum_a = 0, sum_b = 0;
  for (size_t t = 0; t < T; ++t) {
    sum_a += a[t];
    sum_b += b[t];
  }
  if (!(sum_a > 0 && sum_b > 0)) return false;  // one half saw nothing: no estimate, keep what was learned
  // The second moment of the cell's tile-level integrand f (normalised) under the classic distribution,
  // sum f^2 / c, estimated without bias by the product of independent halves: 1 when f is the classic
  // distribution, and the most any tile distribution can gain over classic (a perfect one has 1).
  double m_classic = 0;
  for (size_t t = 0; t < T; ++t)
    if (classic[t] > 0) m_classic += (a[t] / sum_a) * (b[t] / sum_b) / classic[t];
  return m_classic < classic_below_gain;
}

std::vector<uint8_t> choose_classic_cells(const std::vector<double>& even, const std::vector<double>& odd,
                                          const std::vector<double>& classic, int cells, int tiles,
                                          double classic_below_gain) {
  std::vector<uint8_t> out(size_t(cells), 0);
  for (size_t c = 0; c < size_t(cells); ++c)
    out[c] = cell_gains_too_little(&even[c * size_t(tiles)], &odd[c * size_t(tiles)], classic.data(), tiles,
                                   classic_below_gain);
  return out;
}

LightGrid finish_learning(const LearnPartial& all, const ZeroedArray<uint64_t>& odd, const EnvTiles& tiles,
                          const LearnSettings& s, LearnStats* stats) {
  auto start = std::chrono::steady_clock::now();
  check_learn_settings(s, tiles.count());
  const size_t cells = size_t(s.grid.cells()), T = size_t(tiles.count());
  if (all.values.size() != cells * T || all.hits.size() != cells || (!odd.empty() && odd.size() != cells * T))
    throw std::invalid_argument("learned sums do not match the grid and tile counts");
  int rounds = 0;
  while (rounds < kLearnRounds && learn_round_begin(s.paths, rounds) < all.path_end) ++rounds;
  if (all.path_begin != 0 || all.path_end == 0 || learn_round_begin(s.paths, rounds) != all.path_end)
    throw std::invalid_argument("learned sums cover paths [" + std::to_string(all.path_begin) + ", " +
                                std::to_string(all.path_end) + "), not whole rounds of the frame's " +
                                std::to_string(s.paths));
  // The learned cells' pooled rows (the others learned nothing: classic_empty), and from the halves
  // (even rounds = all - odd; pooling is linear, so each half pooled with the same weights) each learned
  // cell's choice of classic.
  const CellSupport support = support_of(all.values, all.hits, T);
  std::vector<int32_t> row_of_cell(cells, -1);
  std::vector<double> rows;
  std::vector<double> fallback(T);
  for (size_t t = 0; t < T; ++t) fallback[t] = double(tiles.sum(int(t)));
  double fallback_sum = 0;
  for (double f : fallback) fallback_sum += f;
  std::vector<double> classic(T, 0.0);
  for (size_t t = 0; t < T; ++t) classic[t] = fallback_sum > 0 ? fallback[t] / fallback_sum : 0;
  const bool choose_classic = !odd.empty() && s.classic_below_gain > 0;
  std::vector<uint8_t> classic_chosen(choose_classic ? cells : 0, 0);
  SparsePooledRow pooled(T), even_row(T), odd_row(T);
  const auto all_at = [&](size_t i) { return all.values[i]; };
  const auto even_at = [&](size_t i) { return all.values[i] - odd[i]; };
  const auto odd_at = [&](size_t i) { return odd[i]; };
  for (int gy = 0; gy < s.grid.y; ++gy)
    for (int gx = 0; gx < s.grid.x; ++gx) {
      const size_t cell = size_t(gy) * s.grid.x + gx;
      if (all.hits[cell] == 0) continue;
      pooled.pool(all_at, all.hits, support, s.grid, T, gx, gy, s.neighbour_weight, s.pool_full_below_hits);
      row_of_cell[cell] = int32_t(rows.size() / T);
      rows.resize(rows.size() + T, 0.0);
      double* row = &rows[size_t(row_of_cell[cell]) * T];
      for (uint32_t t : pooled.touched()) row[t] = pooled.row()[t];
      if (!choose_classic) continue;
      even_row.pool(even_at, all.hits, support, s.grid, T, gx, gy, s.neighbour_weight, s.pool_full_below_hits);
      odd_row.pool(odd_at, all.hits, support, s.grid, T, gx, gy, s.neighbour_weight, s.pool_full_below_hits);
      classic_chosen[cell] =
          cell_gains_too_little(even_row.row(), odd_row.row(), classic.data(), int(T), s.classic_below_gain);
    }
  LightGrid grid =
      LightGrid::from_weight_rows(s.grid, int(T), row_of_cell, rows, fallback, s.defensive_mix, classic_chosen);
  if (stats) {
    stats->seconds = all.seconds + std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    stats->vertices = all.vertices;
    stats->shadow_rays = all.shadow_rays;
    stats->rays = all.rays;
    stats->saturated = all.saturated;
    stats->rounds = rounds;
    stats->learned_cells = stats->classic_cells = 0;
    for (uint8_t m : grid.modes()) {
      stats->learned_cells += m != uint8_t(CellMode::classic_empty);
      stats->classic_cells += m == uint8_t(CellMode::classic_chosen);
    }
    std::vector<uint64_t> h;
    for (uint64_t x : all.hits)
      if (x) h.push_back(x);
    std::sort(h.begin(), h.end());
    stats->median_hits = h.empty() ? 0 : h[h.size() / 2];
  }
  return grid;
}

}  // namespace envgrid
