// Neighbour pooling of learned cells over dense rows, and the sparse sums' support (cell_pooling.h).
#include "common/lightgrid/cell_pooling.h"

#include <algorithm>

namespace envgrid {
namespace {

// One cell's pooled values (out: tiles values): its own plus w_c times each of its 8 neighbours', w_c as
// pool_neighbour_cells documents; a cell with nothing of its own gets nothing added. value(i) reads the
// weight at index i (cell x tiles + tile) of whatever sums are pooled.
template <class ValueAt>
void pool_cell(const ValueAt& value, const std::vector<uint64_t>& hits, GridSize grid, size_t T, int gx, int gy,
               double weight, double full_below_hits, double* out) {
  const size_t cell = size_t(gy) * grid.x + gx;
  double own = 0;
  for (size_t t = 0; t < T; ++t) {
    out[t] = double(value(cell * T + t));
    own += out[t];
  }
  if (!(own > 0) || weight <= 0) return;
  // A cell that learned from many samples needs its neighbours less (and is blurred less).
  const double w = weight * std::min(1.0, full_below_hits / std::max(1.0, double(hits[cell])));
  for (int dy = -1; dy <= 1; ++dy)
    for (int dx = -1; dx <= 1; ++dx) {
      const int ny = gy + dy, nx = (gx + dx + grid.x) % grid.x;
      if ((dx == 0 && dy == 0) || ny < 0 || ny >= grid.y || (nx == gx && dy == 0)) continue;
      const size_t in = (size_t(ny) * grid.x + nx) * T;
      for (size_t t = 0; t < T; ++t) out[t] += w * double(value(in + t));
    }
}

}  // namespace

std::vector<double> pool_neighbour_cells(const std::vector<double>& weights, const std::vector<uint64_t>& hits,
                                         GridSize grid, int tiles, double weight, double full_below_hits) {
  std::vector<double> out(weights.size());
  const size_t T = size_t(tiles);
  const auto value = [&](size_t i) { return weights[i]; };
  for (int gy = 0; gy < grid.y; ++gy)
    for (int gx = 0; gx < grid.x; ++gx)
      pool_cell(value, hits, grid, T, gx, gy, weight, full_below_hits, &out[(size_t(gy) * grid.x + gx) * T]);
  return out;
}

CellSupport support_of(const ZeroedArray<uint64_t>& values, const std::vector<uint64_t>& hits, size_t T) {
  CellSupport s;
  s.begin.assign(hits.size() + 1, 0);
  for (size_t c = 0; c < hits.size(); ++c) {
    if (hits[c] != 0) {
      const uint64_t* v = &values[c * T];
      for (size_t t = 0; t < T; ++t)
        if (v[t] != 0) s.tiles.push_back(uint32_t(t));
    }
    s.begin[c + 1] = s.tiles.size();
  }
  return s;
}

}  // namespace envgrid
