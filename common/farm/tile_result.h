// Tile results: the pixels of one bucket as uploaded by a worker (format: proto/tile_result.md).
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "common/image/image.h"

namespace envgrid {

struct TileResult {
  PixelRect rect;
  int frame_width = 0, frame_height = 0, spp = 0;
  uint64_t seed = 0;
  std::vector<float> rgba;  // rect.width() * rect.height() * 4
  NoiseChannels noise;      // its sample counts and variances (no error channel)
};

constexpr size_t kTileHeaderBytes = 64;
std::vector<uint8_t> serialize_tile(const TileResult& t);
// Throws std::runtime_error naming the problem.
TileResult parse_tile(const std::vector<uint8_t>& bytes, const std::string& name = "tile");

}  // namespace envgrid
