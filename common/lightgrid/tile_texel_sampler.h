// The direction inside a tile in O(1) (docs/method/algorithm.md §5): per tile one alias table over its texels in row
// order (counts = the SAT's texel counts). One bucket read picks texel (x, y) of tile t with probability
// exactly q_texel / Q_tile, the same integers the pdf reads, so replacing the SAT's two bisections
// (12 dependent reads in rows far apart) changes no pdf and no image's expectation. One table per tile,
// not rows then columns: each level is a dependent read that misses the cache (measured: a row table
// first cost a third more of the sampler's time).
// Memory: 16 bytes per texel (32 MB for a 2k x 1k map).
#pragma once
#include <cstdint>
#include <vector>

#include "common/lightgrid/env_tiles.h"
#include "common/sampling/alias_table.h"
#include "common/sampling/rng.h"
#include "common/util/prefetch.h"

namespace envgrid {

class TileTexelSampler {
 public:
  TileTexelSampler(const EnvironmentMap& map, const EnvTiles& tiles);

  // A texel of `tile` with probability texel / tile sum, and its SAT count (read from the same bucket, so
  // the caller's pdf needs no SAT look-up); false for a tile of sum 0.
  bool sample(int tile, uint64_t random_bits, int& x, int& y, uint32_t& count) const {
    const TileLayout& t = layout_[size_t(tile)];
    if (t.total == 0) return false;
    const AliasDraw texel = draw_alias(&texel_buckets_[t.texel_offset], t.width * t.height, t.total, random_bits);
    count = texel.count;
    x = t.x0 + int(texel.index % t.width);
    y = t.y0 + int(texel.index / t.width);
    return true;
  }

  // Starts loading the bucket sample(tile, random_bits, ...) reads.
  void prefetch(int tile, uint64_t random_bits) const {
    const TileLayout& t = layout_[size_t(tile)];
    prefetch_line(&texel_buckets_[t.texel_offset + alias_bucket_of(t.width * t.height, random_bits)]);
  }

  size_t memory_bytes() const {
    return texel_buckets_.size() * sizeof(AliasBucket) + layout_.size() * sizeof(TileLayout);
  }

 private:
  struct TileLayout {
    int x0 = 0, y0 = 0;
    uint32_t width = 0, height = 0, total = 0;
    uint64_t texel_offset = 0;
  };
  std::vector<TileLayout> layout_;
  std::vector<AliasBucket> texel_buckets_;  // per tile, one bucket per texel, rows in order
};

}  // namespace envgrid
