// The farm's estimate series (a frame's estimated relMSE as its tiles come in, proto/openapi.yaml
// estimate_series): what each finished tile contributes, recorded when it is taken.
#pragma once
#include <cstdint>
#include <optional>
#include <vector>

namespace envgrid {

// A tile result's part of its frame's estimate series: its summed luminance, and its summed per-pixel
// error estimate (error_channel on the tile: neighbours inside it) for frame mean luminances L = 2^k,
// k in [kTileErrorRungMin, kTileErrorRungMax] (the floor depends on the frame's L, known only as its tiles
// come in: the series reads it off these rungs). nullopt when `bytes` are not a tile result.
constexpr int kTileErrorRungMin = -30, kTileErrorRungMax = 10;
struct TileErrors {
  double luminance_sum = 0;
  std::vector<double> error_sums;  // one per rung
};
std::optional<TileErrors> tile_errors(const std::vector<uint8_t>& bytes);
// A tile's error sum at frame mean luminance L, interpolated in log L between its rungs (clamped).
double tile_error_at(const std::vector<double>& error_sums, double mean_luminance);

}  // namespace envgrid
