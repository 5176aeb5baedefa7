// The direction inside a tile in O(1) (ALGORITHM.md §5): per tile an alias table over its rows (each
// row's count = the SAT sum of the tile's part of that row), and per row of each tile an alias table over
// the tile's columns (counts = the SAT's texel counts). Two bucket reads pick texel (x, y) of tile t with
// probability exactly q_texel / Q_tile, the same integers the pdf reads, so replacing the SAT's two
// bisections (12 dependent reads in rows far apart) changes no pdf and no image's expectation.
// Memory: 16 bytes per texel (32 MB for a 2k x 1k map), plus 12 bytes per tile row.
#pragma once
#include <cstdint>
#include <vector>

#include "common/lightgrid/env_tiles.h"
#include "common/sampling/alias_table.h"

namespace envgrid {

class TileTexelSampler {
 public:
  TileTexelSampler(const EnvironmentMap& map, const EnvTiles& tiles);

  // A texel of `tile` with probability texel / tile sum, and its SAT count (read from the same bucket, so
  // the caller's pdf needs no SAT look-up); false for a tile of sum 0.
  bool sample(int tile, uint64_t random_bits, int& x, int& y, uint32_t& count) const {
    const TileLayout& t = layout_[size_t(tile)];
    if (t.total == 0) return false;
    const uint32_t row = draw_alias(&row_buckets_[t.row_offset], t.height, t.total, random_bits);
    // Fresh bits for the column: the row draw used both halves of the product of `random_bits`.
    const TexelBucket* row_buckets = &column_buckets_[t.texel_offset + uint64_t(row) * t.width];
    const unsigned __int128 scaled =
        static_cast<unsigned __int128>(mix_bits(random_bits ^ 0x632be59bd9b4e019ULL)) * t.width;
    const uint32_t bucket = uint32_t(scaled >> 64);
    const TexelBucket b = row_buckets[bucket];
    const bool own = uniform_below(uint64_t(scaled), row_totals_[t.row_offset + row]) < b.threshold;
    const uint32_t column = own ? bucket : b.alias;
    count = own ? b.own_count : b.alias_count;
    x = t.x0 + int(column);
    y = t.y0 + int(row);
    return true;
  }

  size_t memory_bytes() const {
    return column_buckets_.size() * sizeof(TexelBucket) + row_buckets_.size() * sizeof(AliasBucket) +
           row_totals_.size() * sizeof(uint32_t) + layout_.size() * sizeof(TileLayout);
  }

 private:
  static uint64_t mix_bits(uint64_t z) {  // splitmix64's finaliser
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  }
  struct TileLayout {
    int x0 = 0, y0 = 0;
    uint32_t width = 0, height = 0, total = 0;
    uint64_t row_offset = 0, texel_offset = 0;
  };
  std::vector<TileLayout> layout_;
  std::vector<AliasBucket> row_buckets_;     // per tile, one bucket per row of the tile
  std::vector<uint32_t> row_totals_;         // per tile row: the counts of the tile's texels in it
  // A column bucket with the counts of both texels it can answer: a draw touches one cache line, where a
  // separate SAT read for the pdf was a second miss (perf: a third of the sampler's time).
  struct TexelBucket {
    uint32_t threshold, alias, own_count, alias_count;
  };
  std::vector<TexelBucket> column_buckets_;  // per tile, per row, one bucket per column of the tile
};

}  // namespace envgrid
