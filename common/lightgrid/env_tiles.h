// The environment map split into tiles_u x tiles_v tiles (u across the azimuth = map columns, v in
// elevation = map rows), with edges on texel boundaries: column edge k is floor(k W / tiles_u), row
// edge k is floor(k H / tiles_v). A map narrower than the tile count leaves some tiles empty (weight 0).
#pragma once
#include <cstdint>
#include <vector>

#include "common/env/environment_map.h"

namespace envgrid {

class EnvTiles {
 public:
  EnvTiles(const EnvironmentMap& map, int tiles_u, int tiles_v);

  int tiles_u() const { return tiles_u_; }
  int tiles_v() const { return tiles_v_; }
  int count() const { return tiles_u_ * tiles_v_; }
  const TexelRect& rect(int tile) const { return rects_[tile]; }
  uint32_t sum(int tile) const { return sums_[tile]; }  // the tile's SAT total
  uint32_t total() const { return total_; }             // the map's SAT total
  int tile_of_texel(int x, int y) const { return tile_of_row_[y] * tiles_u_ + tile_of_column_[x]; }

 private:
  int tiles_u_, tiles_v_;
  std::vector<TexelRect> rects_;
  std::vector<uint32_t> sums_;
  std::vector<int> tile_of_column_, tile_of_row_;
  uint32_t total_ = 0;
};

}  // namespace envgrid
