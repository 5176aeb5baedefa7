#include "common/farm/tile_result.h"

#include <cstring>
#include <stdexcept>

#include "common/util/byte_fields.h"

namespace envgrid {
namespace {
constexpr char kMagic[8] = {'E', 'N', 'V', 'G', 'T', 'I', 'L', 'E'};
constexpr uint32_t kFormatVersion = 2, kChannels = 8;  // RGBA, then the sample counts, then the variances
}  // namespace

std::vector<uint8_t> serialize_tile(const TileResult& t) {
  const size_t pixels = t.rect.pixel_count();
  if (t.rgba.size() != pixels * 4 || t.noise.samples.size() != pixels || t.noise.variance.size() != pixels * 3)
    throw std::invalid_argument("serialize_tile: pixels or noise channels do not match the rectangle");
  std::vector<uint8_t> b(kTileHeaderBytes + pixels * kChannels * 4, 0);
  std::memcpy(b.data(), kMagic, 8);
  put_field<uint32_t>(b, 8, kFormatVersion);
  put_field<uint32_t>(b, 12, uint32_t(kTileHeaderBytes));
  put_field<int32_t>(b, 16, t.rect.x0);
  put_field<int32_t>(b, 20, t.rect.y0);
  put_field<int32_t>(b, 24, t.rect.x1);
  put_field<int32_t>(b, 28, t.rect.y1);
  put_field<uint32_t>(b, 32, uint32_t(t.frame_width));
  put_field<uint32_t>(b, 36, uint32_t(t.frame_height));
  put_field<uint32_t>(b, 40, uint32_t(t.spp));
  put_field<uint32_t>(b, 44, kChannels);
  put_field<uint64_t>(b, 48, t.seed);
  uint8_t* payload = b.data() + kTileHeaderBytes;
  std::memcpy(payload, t.rgba.data(), pixels * 16);
  std::memcpy(payload + pixels * 16, t.noise.samples.data(), pixels * 4);
  std::memcpy(payload + pixels * 20, t.noise.variance.data(), pixels * 12);
  return b;
}

TileResult parse_tile(const std::vector<uint8_t>& b, const std::string& name) {
  auto fail = [&](const std::string& why) { throw std::runtime_error(name + ": tile result refused: " + why); };
  if (b.size() < kTileHeaderBytes) fail("truncated header");
  if (std::memcmp(b.data(), kMagic, 8) != 0) fail("bad magic");
  if (get_field<uint32_t>(b, 8) != kFormatVersion)
    fail("unsupported format version " + std::to_string(get_field<uint32_t>(b, 8)) + " (this server reads " +
         std::to_string(kFormatVersion) + ": is the worker older or newer than the server?)");
  if (get_field<uint32_t>(b, 12) != kTileHeaderBytes) fail("unexpected header size");
  TileResult t;
  t.rect = {get_field<int32_t>(b, 16), get_field<int32_t>(b, 20), get_field<int32_t>(b, 24), get_field<int32_t>(b, 28)};
  t.frame_width = int(get_field<uint32_t>(b, 32));
  t.frame_height = int(get_field<uint32_t>(b, 36));
  t.spp = int(get_field<uint32_t>(b, 40));
  if (get_field<uint32_t>(b, 44) != kChannels) fail("channels must be " + std::to_string(kChannels));
  t.seed = get_field<uint64_t>(b, 48);
  for (size_t i = 56; i < 64; ++i)
    if (b[i] != 0) fail("reserved bytes are not zero");
  const PixelRect& r = t.rect;
  if (t.frame_width <= 0 || t.frame_height <= 0 || t.frame_width > 65536 || t.frame_height > 65536 || r.x0 < 0 ||
      r.y0 < 0 || r.x0 >= r.x1 || r.y0 >= r.y1 || r.x1 > t.frame_width || r.y1 > t.frame_height)
    fail("rectangle outside the frame");
  const size_t pixels = r.pixel_count();
  if (b.size() != kTileHeaderBytes + pixels * kChannels * 4)
    fail("size " + std::to_string(b.size()) + " does not match the rectangle (expected " +
         std::to_string(kTileHeaderBytes + pixels * kChannels * 4) + ")");
  const uint8_t* payload = b.data() + kTileHeaderBytes;
  t.rgba.resize(pixels * 4);
  t.noise.samples.resize(pixels);
  t.noise.variance.resize(pixels * 3);
  std::memcpy(t.rgba.data(), payload, pixels * 16);
  std::memcpy(t.noise.samples.data(), payload + pixels * 16, pixels * 4);
  std::memcpy(t.noise.variance.data(), payload + pixels * 20, pixels * 12);
  for (size_t i = 0; i < pixels; ++i) {
    if (!(t.noise.samples[i] >= 1 && t.noise.samples[i] <= float(t.spp)))
      fail("pixel " + std::to_string(i) + "'s sample count " + std::to_string(t.noise.samples[i]) +
           " is not in [1, spp]");
    for (int c = 0; c < 3; ++c)
      if (!(t.noise.variance[i * 3 + size_t(c)] >= 0))  // +infinity is allowed: a pixel of one sample
        fail("pixel " + std::to_string(i) + "'s variance " + std::to_string(t.noise.variance[i * 3 + size_t(c)]) +
             " is negative or not a number");
  }
  return t;
}

}  // namespace envgrid
