// The end of learning: the summed rounds become the LightGrid (neighbour pooling, the defensive mix,
// quantised CDFs) with each learned cell's choice of classic sampling where the grid would gain too little.
#pragma once
#include <cstdint>
#include <vector>

#include "common/lightgrid/learn_partial.h"
#include "common/lightgrid/light_grid.h"

namespace envgrid {

struct LearnStats {
  double seconds = 0;  // paths, pooling and tables (with AdaptiveLight: also the sampler, cache, blob, digest)
  uint64_t vertices = 0, shadow_rays = 0, rays = 0, saturated = 0;
  int learned_cells = 0, classic_cells = 0;  // classic: learned, but sampling classic (classic_below_gain)
  int rounds = 0;                            // learning rounds used (of kLearnRounds)
  uint64_t median_hits = 0;                  // over cells that learned: samples that added something
};

// The summed rounds [0, k) -> neighbour pooling, defensive mix, quantised CDFs, and each learned cell's
// choice of classic (odd: the odd rounds' sums; empty = no classic choice).
LightGrid finish_learning(const LearnPartial& all, const ZeroedArray<uint64_t>& odd, const EnvTiles& tiles,
                          const LearnSettings& settings, LearnStats* stats = nullptr);

// Cells (1 = sample classic) where even a perfect tile distribution would gain less than
// classic_below_gain over classic: sum_t f_t^2 / c_t, f the cell's normalised tile integrand, estimated
// from the independent halves (even and odd rounds) as sum a_t b_t / c_t, which learning noise does not
// inflate. even, odd: pooled weights, cells x tiles; classic: the classic tile distribution.
bool cell_gains_too_little(const double* pooled_even, const double* pooled_odd, const double* classic_distribution,
                           int tiles, double classic_below_gain);  // one cell of choose_classic_cells
std::vector<uint8_t> choose_classic_cells(const std::vector<double>& pooled_even, const std::vector<double>& pooled_odd,
                                          const std::vector<double>& classic_distribution, int cells, int tiles,
                                          double classic_below_gain);

}  // namespace envgrid
