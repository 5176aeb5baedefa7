#include "common/lightgrid/tile_texel_sampler.h"

namespace envgrid {

TileTexelSampler::TileTexelSampler(const EnvironmentMap& map, const EnvTiles& tiles) {
  const SummedAreaTable& sat = map.sat();
  layout_.resize(size_t(tiles.count()));
  uint64_t texels = 0;
  for (int t = 0; t < tiles.count(); ++t) {
    const TexelRect& r = tiles.rect(t);
    TileLayout& l = layout_[size_t(t)];
    l.x0 = r.x0;
    l.y0 = r.y0;
    l.width = uint32_t(std::max(0, r.x1 - r.x0));
    l.height = uint32_t(std::max(0, r.y1 - r.y0));
    l.total = l.width > 0 && l.height > 0 ? tiles.sum(t) : 0;
    l.texel_offset = texels;
    texels += uint64_t(l.width) * l.height;
  }
  texel_buckets_.assign(texels, {0, 0, 0, 0});
  std::vector<uint32_t> counts;
  for (int t = 0; t < tiles.count(); ++t) {
    const TileLayout& l = layout_[size_t(t)];
    if (l.total == 0) continue;  // a black tile keeps zero buckets and is never drawn
    counts.resize(size_t(l.width) * l.height);
    for (uint32_t row = 0; row < l.height; ++row)
      for (uint32_t c = 0; c < l.width; ++c)
        counts[size_t(row) * l.width + c] = sat.texel(l.x0 + int(c), l.y0 + int(row));
    build_alias_buckets(counts.data(), counts.size(), &texel_buckets_[l.texel_offset]);
  }
}

}  // namespace envgrid
