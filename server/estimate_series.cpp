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
    // error_channel's sum at every rung, its neighbour means taken once (they do not depend on the
    // floor): 41 whole error_channel passes per tile were a third of a loaded server's CPU
    // (tests/bench/farm_load.py). The same arithmetic, so the same sums.
    const size_t pixels = size_t(tile.width) * size_t(tile.height);
    std::vector<double> squared(pixels * 3);
    for (int y = 0; y < tile.height; ++y)
      for (int x = 0; x < tile.width; ++x) {
        double around[3];
        neighbour_mean(tile, x, y, around);
        for (int c = 0; c < 3; ++c) squared[(size_t(y) * tile.width + x) * 3 + size_t(c)] = around[c] * around[c];
      }
    for (int k = kTileErrorRungMin; k <= kTileErrorRungMax; ++k) {
      const double floor = relative_variance_floor(std::ldexp(1.0, k));
      double sum = 0;
      for (size_t i = 0; i < pixels; ++i) {
        double e = 0;
        for (size_t c = 0; c < 3; ++c) e += tile.noise.variance[i * 3 + c] / (squared[i * 3 + c] + floor);
        sum += double(float(e / 3));
      }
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
