#include "common/farm/tile_result.h"

#include <cstring>
#include <stdexcept>

namespace envgrid {
namespace {
constexpr char kMagic[8] = {'E', 'N', 'V', 'G', 'T', 'I', 'L', 'E'};
template <class T>
void put(std::vector<uint8_t>& b, size_t off, T v) { std::memcpy(b.data() + off, &v, sizeof v); }
template <class T>
T get(const std::vector<uint8_t>& b, size_t off) {
  T v;
  std::memcpy(&v, b.data() + off, sizeof v);
  return v;
}
}  // namespace

std::vector<uint8_t> serialize_tile(const TileResult& t) {
  std::vector<uint8_t> b(kTileHeaderBytes + t.rgba.size() * 4, 0);
  std::memcpy(b.data(), kMagic, 8);
  put<uint32_t>(b, 8, 1);
  put<uint32_t>(b, 12, uint32_t(kTileHeaderBytes));
  put<int32_t>(b, 16, t.rect.x0);
  put<int32_t>(b, 20, t.rect.y0);
  put<int32_t>(b, 24, t.rect.x1);
  put<int32_t>(b, 28, t.rect.y1);
  put<uint32_t>(b, 32, uint32_t(t.frame_width));
  put<uint32_t>(b, 36, uint32_t(t.frame_height));
  put<uint32_t>(b, 40, uint32_t(t.spp));
  put<uint32_t>(b, 44, 4);
  put<uint64_t>(b, 48, t.seed);
  std::memcpy(b.data() + kTileHeaderBytes, t.rgba.data(), t.rgba.size() * 4);
  return b;
}

TileResult parse_tile(const std::vector<uint8_t>& b, const std::string& name) {
  auto fail = [&](const std::string& why) { throw std::runtime_error(name + ": tile result refused: " + why); };
  if (b.size() < kTileHeaderBytes) fail("truncated header");
  if (std::memcmp(b.data(), kMagic, 8) != 0) fail("bad magic");
  if (get<uint32_t>(b, 8) != 1) fail("unsupported format version " + std::to_string(get<uint32_t>(b, 8)));
  if (get<uint32_t>(b, 12) != kTileHeaderBytes) fail("unexpected header size");
  TileResult t;
  t.rect = {get<int32_t>(b, 16), get<int32_t>(b, 20), get<int32_t>(b, 24), get<int32_t>(b, 28)};
  t.frame_width = int(get<uint32_t>(b, 32));
  t.frame_height = int(get<uint32_t>(b, 36));
  t.spp = int(get<uint32_t>(b, 40));
  if (get<uint32_t>(b, 44) != 4) fail("channels must be 4");
  t.seed = get<uint64_t>(b, 48);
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
