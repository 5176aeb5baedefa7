#include "common/lightgrid/tile_texel_sampler.h"

namespace envgrid {

TileTexelSampler::TileTexelSampler(const EnvironmentMap& map, const EnvTiles& tiles) {
  const SummedAreaTable& sat = map.sat();
  layout_.resize(size_t(tiles.count()));
  uint64_t rows = 0, texels = 0;
  for (int t = 0; t < tiles.count(); ++t) {
    const TexelRect& r = tiles.rect(t);
    TileLayout& l = layout_[size_t(t)];
    l.x0 = r.x0;
    l.y0 = r.y0;
    l.width = uint32_t(std::max(0, r.x1 - r.x0));
    l.height = uint32_t(std::max(0, r.y1 - r.y0));
    l.total = l.width > 0 && l.height > 0 ? tiles.sum(t) : 0;
    l.row_offset = rows;
    l.texel_offset = texels;
    rows += l.height;
    texels += uint64_t(l.width) * l.height;
  }
  row_buckets_.assign(rows, {0, 0, 0, 0});
  row_totals_.assign(rows, 0);
  column_buckets_.assign(texels, {0, 0, 0, 0});
  std::vector<uint32_t> counts;
  for (int t = 0; t < tiles.count(); ++t) {
    const TileLayout& l = layout_[size_t(t)];
    if (l.total == 0) continue;
    counts.resize(l.width);
    for (uint32_t row = 0; row < l.height; ++row) {
      const int y = l.y0 + int(row);
      for (uint32_t c = 0; c < l.width; ++c) counts[c] = sat.texel(l.x0 + int(c), y);
      row_totals_[l.row_offset + row] = sat.rect_sum({l.x0, y, l.x0 + int(l.width), y + 1});
      // A black row keeps zero buckets: its count is 0, so it is never drawn.
      build_alias_buckets(counts.data(), l.width, &column_buckets_[l.texel_offset + uint64_t(row) * l.width]);
    }
    build_alias_buckets(&row_totals_[l.row_offset], l.height, &row_buckets_[l.row_offset]);
  }
}

}  // namespace envgrid
