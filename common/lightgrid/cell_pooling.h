// Neighbour pooling of learned cells: each learned cell's values plus a share of its 8 neighbours', both
// over dense rows (pool_neighbour_cells) and over learning's sparse integer sums (SparsePooledRow).
#pragma once
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "common/lightgrid/light_grid.h"
#include "common/util/zeroed_array.h"

namespace envgrid {

// Neighbour pooling: a cell that learned something gets, added to its own values, w_c times the values of
// each of its 8 neighbours (azimuth wraps around; polar angle does not), w_c = weight x min(1,
// full_below_hits / hits_c), hits_c = the cell's learning samples that added something. Learning noise
// limits the sampler more than cell size does (docs/method/algorithm.md §4): in the shared interiors the median
// learned cell has 4-8 lit samples, and weight 0.25 did as much as 3x the learning paths; a small open
// object's cells (~1300 lit samples each) lost 20-30 % when blurred, hence the scaling. Cells that
// learned nothing are left empty, so they keep the classic fallback. weights: cells x tiles.
std::vector<double> pool_neighbour_cells(const std::vector<double>& weights, const std::vector<uint64_t>& hits,
                                         GridSize grid, int tiles, double weight, double full_below_hits);

// The tiles where each cell's learned sums are non-zero, ascending. Learning adds to a cell's hits with
// every value it adds (and a part's parser refuses values without hits), so a cell without hits has
// none: pooling and the stopping rule visit only these, a few per cell indoors, instead of every one of
// the grid's 2.5 million mostly empty sums in every round.
struct CellSupport {
  std::vector<size_t> begin;    // cells + 1 offsets into tiles
  std::vector<uint32_t> tiles;  // each cell's non-zero tiles
};

// Each learned cell's non-zero tiles of `values` (cells x T).
CellSupport support_of(const ZeroedArray<uint64_t>& values, const std::vector<uint64_t>& hits, size_t T);

// pool_cell for learning's sums, visiting only the tiles of CellSupport. row() holds T values, zero
// where touched() does not list a tile; the additions are pool_cell's in the same order, less those of
// zero, so every value is the same bits.
class SparsePooledRow {
 public:
  explicit SparsePooledRow(size_t tiles) : row_(tiles, 0.0), mask_((tiles + 63) / 64, 0) {}

  template <class ValueAt>
  void pool(const ValueAt& value, const std::vector<uint64_t>& hits, const CellSupport& support, GridSize grid,
            size_t T, int gx, int gy, double weight, double full_below_hits) {
    clear();
    const size_t cell = size_t(gy) * grid.x + gx;
    double own = 0;
    for (size_t i = support.begin[cell]; i < support.begin[cell + 1]; ++i) {
      const uint32_t t = support.tiles[i];
      row_[t] = double(value(cell * T + t));
      own += row_[t];
      mark(t);
    }
    if (own > 0 && weight > 0) {
      const double w = weight * std::min(1.0, full_below_hits / std::max(1.0, double(hits[cell])));
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int ny = gy + dy, nx = (gx + dx + grid.x) % grid.x;
          if ((dx == 0 && dy == 0) || ny < 0 || ny >= grid.y || (nx == gx && dy == 0)) continue;
          const size_t neighbour = size_t(ny) * grid.x + nx;
          for (size_t i = support.begin[neighbour]; i < support.begin[neighbour + 1]; ++i) {
            const uint32_t t = support.tiles[i];
            row_[t] += w * double(value(neighbour * T + t));
            mark(t);
          }
        }
    }
    for (size_t k = 0; k < mask_.size(); ++k) {
      for (uint64_t bits = mask_[k]; bits != 0; bits &= bits - 1)
        touched_.push_back(uint32_t(k * 64 + size_t(__builtin_ctzll(bits))));
      mask_[k] = 0;
    }
  }
  const double* row() const { return row_.data(); }
  const std::vector<uint32_t>& touched() const { return touched_; }

 private:
  void clear() {
    for (uint32_t t : touched_) row_[t] = 0;
    touched_.clear();
  }
  void mark(uint32_t t) { mask_[t >> 6] |= uint64_t(1) << (t & 63); }
  std::vector<double> row_;
  std::vector<uint64_t> mask_;
  std::vector<uint32_t> touched_;
};

}  // namespace envgrid
