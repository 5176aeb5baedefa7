// The direction inside a tile in O(1) (ALGORITHM.md §5): per tile an alias table over its rows (each
// row's count = the SAT sum of the tile's part of that row), and per row of each tile an alias table over
// the tile's columns (counts = the SAT's texel counts). Two bucket reads pick texel (x, y) of tile t with
// probability exactly q_texel / Q_tile, the same integers the pdf reads, so replacing the SAT's two
// bisections (12 dependent reads in rows far apart) changes no pdf and no image's expectation.
// Memory: 16 bytes per texel (32 MB for a 2k x 1k map), plus 20 bytes per tile row.
#pragma once
#include <cstdint>
#include <vector>

#include "common/lightgrid/env_tiles.h"
#include "common/sampling/alias_table.h"
#include "common/sampling/rng.h"

namespace envgrid {

class TileTexelSampler {
 public:
  TileTexelSampler(const EnvironmentMap& map, const EnvTiles& tiles);

  // A texel of `tile` with probability texel / tile sum, and its SAT count (read from the same bucket, so
  // the caller's pdf needs no SAT look-up); false for a tile of sum 0.
  bool sample(int tile, uint64_t random_bits, int& x, int& y, uint32_t& count) const {
    const TileLayout& t = layout_[size_t(tile)];
    if (t.total == 0) return false;
    const uint32_t row = draw_alias(&row_buckets_[t.row_offset], t.height, t.total, random_bits).index;
    // Fresh bits for the column: the row draw used both halves of the product of `random_bits`.
    const AliasDraw column = draw_alias(&column_buckets_[t.texel_offset + uint64_t(row) * t.width], t.width,
                                        row_totals_[t.row_offset + row], mix64(random_bits ^ 0x632be59bd9b4e019ULL));
    count = column.count;
    x = t.x0 + int(column.index);
    y = t.y0 + int(row);
    return true;
  }

  size_t memory_bytes() const {
    return (column_buckets_.size() + row_buckets_.size()) * sizeof(AliasBucket) + row_totals_.size() * sizeof(uint32_t) +
           layout_.size() * sizeof(TileLayout);
  }

 private:
  struct TileLayout {
    int x0 = 0, y0 = 0;
    uint32_t width = 0, height = 0, total = 0;
    uint64_t row_offset = 0, texel_offset = 0;
  };
  std::vector<TileLayout> layout_;
  std::vector<AliasBucket> row_buckets_;     // per tile, one bucket per row of the tile
  std::vector<uint32_t> row_totals_;         // per tile row: the counts of the tile's texels in it
  std::vector<AliasBucket> column_buckets_;  // per tile, per row, one bucket per column of the tile
};

}  // namespace envgrid
