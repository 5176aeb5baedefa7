// A decoded glTF texture image with its sampler: bilinear lookups with REPEAT / CLAMP / MIRROR wrap,
// no mip-mapping (docs/method/algorithm.md §1). 8-bit images stay 8-bit and decode through a lookup table; an 8-bit
// sRGB image is interpolated in its sRGB values and decoded after, as Cycles samples byte images (it
// keeps them as sRGB bytes and converts the filtered value), so a texture's edges blend as in Blender.
#pragma once
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "common/math/vec.h"

namespace envgrid {

enum class WrapMode { repeat, clamp, mirror };

struct Rgba {
  float r = 1, g = 1, b = 1, a = 1;
  Vec3 rgb() const { return {r, g, b}; }
};

class Texture {
 public:
  // pixels: width * height * channels, 8 bits (uint8) or 16 bits (uint16 widened to float here).
  // srgb: the colour channels are sRGB-encoded (base colour, emissive); alpha is always linear.
  static Texture from_8bit(int width, int height, int channels, const uint8_t* pixels, bool srgb, WrapMode wrap_s,
                           WrapMode wrap_t, std::string name);
  static Texture from_16bit(int width, int height, int channels, const uint16_t* pixels, bool srgb, WrapMode wrap_s,
                            WrapMode wrap_t, std::string name);

  // uv as glTF stores it: (0, 0) is the top-left corner of the image.
  Rgba sample(Vec2 uv) const;
  int width() const { return width_; }
  int height() const { return height_; }
  const std::string& name() const { return name_; }

 private:
  // Its size, wrap modes and name; no pixels yet.
  static Texture sized(int width, int height, int channels, WrapMode wrap_s, WrapMode wrap_t, std::string name);
  Rgba texel(int x, int y) const;
  int width_ = 0, height_ = 0, channels_ = 0;
  WrapMode wrap_s_ = WrapMode::repeat, wrap_t_ = WrapMode::repeat;
  std::vector<uint8_t> bytes_;  // 8-bit source
  std::vector<float> floats_;   // 16-bit source, already linearised
  bool decode_after_ = false;   // 8-bit sRGB: interpolate the encoded values, then decode
  std::string name_;
};

}  // namespace envgrid
