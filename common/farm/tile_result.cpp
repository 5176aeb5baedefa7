#include "common/farm/tile_result.h"

#include <cstring>
#include <stdexcept>

#include "common/util/byte_fields.h"

namespace envgrid {
namespace {
constexpr char kMagic[8] = {'E', 'N', 'V', 'G', 'T', 'I', 'L', 'E'};
}  // namespace

std::vector<uint8_t> serialize_tile(const TileResult& t) {
  std::vector<uint8_t> b(kTileHeaderBytes + t.rgba.size() * 4, 0);
  std::memcpy(b.data(), kMagic, 8);
  put_field<uint32_t>(b, 8, 1);
  put_field<uint32_t>(b, 12, uint32_t(kTileHeaderBytes));
  put_field<int32_t>(b, 16, t.rect.x0);
  put_field<int32_t>(b, 20, t.rect.y0);
  put_field<int32_t>(b, 24, t.rect.x1);
  put_field<int32_t>(b, 28, t.rect.y1);
  put_field<uint32_t>(b, 32, uint32_t(t.frame_width));
  put_field<uint32_t>(b, 36, uint32_t(t.frame_height));
  put_field<uint32_t>(b, 40, uint32_t(t.spp));
  put_field<uint32_t>(b, 44, 4);
  put_field<uint64_t>(b, 48, t.seed);
  std::memcpy(b.data() + kTileHeaderBytes, t.rgba.data(), t.rgba.size() * 4);
  return b;
}

TileResult parse_tile(const std::vector<uint8_t>& b, const std::string& name) {
  auto fail = [&](const std::string& why) { throw std::runtime_error(name + ": tile result refused: " + why); };
  if (b.size() < kTileHeaderBytes) fail("truncated header");
  if (std::memcmp(b.data(), kMagic, 8) != 0) fail("bad magic");
  if (get_field<uint32_t>(b, 8) != 1) fail("unsupported format version " + std::to_string(get_field<uint32_t>(b, 8)));
  if (get_field<uint32_t>(b, 12) != kTileHeaderBytes) fail("unexpected header size");
  TileResult t;
  t.rect = {get_field<int32_t>(b, 16), get_field<int32_t>(b, 20), get_field<int32_t>(b, 24), get_field<int32_t>(b, 28)};
  t.frame_width = int(get_field<uint32_t>(b, 32));
  t.frame_height = int(get_field<uint32_t>(b, 36));
  t.spp = int(get_field<uint32_t>(b, 40));
  if (get_field<uint32_t>(b, 44) != 4) fail("channels must be 4");
  t.seed = get_field<uint64_t>(b, 48);
  for (size_t i = 56; i < 64; ++i)
    if (b[i] != 0) fail("reserved bytes are not zero");
  const PixelRect& r = t.rect;
  if (t.frame_width <= 0 || t.frame_height <= 0 || t.frame_width > 65536 || t.frame_height > 65536 || r.x0 < 0 ||
      r.y0 < 0 || r.x0 >= r.x1 || r.y0 >= r.y1 || r.x1 > t.frame_width || r.y1 > t.frame_height)
    fail("rectangle outside the frame");
  if (b.size() != kTileHeaderBytes + r.pixel_count() * 16)
    fail("size " + std::to_string(b.size()) + " does not match the rectangle (expected " +
         std::to_string(kTileHeaderBytes + r.pixel_count() * 16) + ")");
  t.rgba.resize(r.pixel_count() * 4);
  std::memcpy(t.rgba.data(), b.data() + kTileHeaderBytes, t.rgba.size() * 4);
  return t;
}

}  // namespace envgrid
