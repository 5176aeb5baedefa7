#include "server/estimate_series.h"

#include <algorithm>
#include <cmath>

#include "common/farm/tile_result.h"

namespace envgrid {

std::optional<TileErrors> tile_errors(const std::vector<uint8_t>& bytes) {
  try {
    TileResult t = parse_tile(bytes);
    Image tile(t.rect.width(), t.rect.height());
    tile.rgba = std::move(t.rgba);
    tile.noise = std::move(t.noise);
    TileErrors out;
    out.luminance_sum = mean_luminance(tile) * double(tile.width) * double(tile.height);
    for (int k = kTileErrorRungMin; k <= kTileErrorRungMax; ++k) {
      error_channel(tile, relative_variance_floor(std::ldexp(1.0, k)));
      double sum = 0;
      for (float e : tile.noise.error) sum += double(e);
      out.error_sums.push_back(sum);
    }
    return out;
  } catch (const std::exception&) {
    return std::nullopt;
  }
}

double tile_error_at(const std::vector<double>& error_sums, double mean_luminance) {
  if (error_sums.empty()) return 0;
  const double at = std::clamp(mean_luminance > 0 ? std::log2(mean_luminance) : double(kTileErrorRungMin),
                               double(kTileErrorRungMin), double(kTileErrorRungMax)) -
                    kTileErrorRungMin;
  const size_t below = std::min(size_t(at), error_sums.size() - 1), above = std::min(below + 1, error_sums.size() - 1);
  const double t = at - double(below);
  return (1 - t) * error_sums[below] + t * error_sums[above];
}

}  // namespace envgrid
