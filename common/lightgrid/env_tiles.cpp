#include "common/lightgrid/env_tiles.h"

#include <stdexcept>
#include <string>

namespace envgrid {

EnvTiles::EnvTiles(const EnvironmentMap& map, int tiles_u, int tiles_v) : tiles_u_(tiles_u), tiles_v_(tiles_v) {
  if (tiles_u <= 0 || tiles_v <= 0 || tiles_u > 4096 || tiles_v > 4096)
    throw std::invalid_argument("tiles: " + std::to_string(tiles_u) + "x" + std::to_string(tiles_v) +
                                " is out of range (1..4096 each)");
  const int W = map.width(), H = map.height();
  std::vector<int> col_edge(tiles_u + 1), row_edge(tiles_v + 1);
  for (int k = 0; k <= tiles_u; ++k) col_edge[k] = int(int64_t(k) * W / tiles_u);
  for (int k = 0; k <= tiles_v; ++k) row_edge[k] = int(int64_t(k) * H / tiles_v);
  tile_of_column_.resize(W);
  tile_of_row_.resize(H);
  for (int k = 0; k < tiles_u; ++k)
    for (int x = col_edge[k]; x < col_edge[k + 1]; ++x) tile_of_column_[x] = k;
  for (int k = 0; k < tiles_v; ++k)
    for (int y = row_edge[k]; y < row_edge[k + 1]; ++y) tile_of_row_[y] = k;
  rects_.resize(size_t(tiles_u) * tiles_v);
  sums_.resize(rects_.size());
  for (int v = 0; v < tiles_v; ++v)
    for (int u = 0; u < tiles_u; ++u) {
      int t = v * tiles_u + u;
      rects_[t] = {col_edge[u], row_edge[v], col_edge[u + 1], row_edge[v + 1]};
      sums_[t] = rects_[t].x0 < rects_[t].x1 && rects_[t].y0 < rects_[t].y1 ? map.sat().rect_sum(rects_[t]) : 0;
    }
  total_ = map.sat().total();
}

}  // namespace envgrid
