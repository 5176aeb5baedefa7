#include "common/scene/texture.h"

#include <algorithm>
#include <cmath>

namespace envgrid {
namespace {
float srgb_to_linear(float c) { return c <= 0.04045f ? c / 12.92f : std::pow((c + 0.055f) / 1.055f, 2.4f); }

// 8-bit values as floats; sRGB colour channels are decoded after interpolation (sample()).
struct Luts {
  std::array<float, 256> linear;
  Luts() {
    for (int i = 0; i < 256; ++i) linear[i] = float(i) / 255.0f;
  }
};
const Luts& luts() {
  static const Luts l;
  return l;
}

int wrap(int i, int n, WrapMode mode) {
  switch (mode) {
    case WrapMode::clamp: return i < 0 ? 0 : (i >= n ? n - 1 : i);
    case WrapMode::mirror: {
      int period = 2 * n;
      int k = ((i % period) + period) % period;
      return k < n ? k : period - 1 - k;
    }
    case WrapMode::repeat:
    default: return ((i % n) + n) % n;
  }
}
}  // namespace

Texture Texture::sized(int width, int height, int channels, WrapMode wrap_s, WrapMode wrap_t, std::string name) {
  Texture t;
  t.width_ = width;
  t.height_ = height;
  t.channels_ = channels;
  t.wrap_s_ = wrap_s;
  t.wrap_t_ = wrap_t;
  t.name_ = std::move(name);
  return t;
}

Texture Texture::from_8bit(int width, int height, int channels, const uint8_t* pixels, bool srgb, WrapMode wrap_s,
                           WrapMode wrap_t, std::string name) {
  Texture t = sized(width, height, channels, wrap_s, wrap_t, std::move(name));
  t.bytes_.assign(pixels, pixels + size_t(width) * height * channels);
  t.decode_after_ = srgb;
  return t;
}

Texture Texture::from_16bit(int width, int height, int channels, const uint16_t* pixels, bool srgb, WrapMode wrap_s,
                            WrapMode wrap_t, std::string name) {
  Texture t = sized(width, height, channels, wrap_s, wrap_t, std::move(name));
  size_t n = size_t(width) * height * channels;
  t.floats_.resize(n);
  for (size_t i = 0; i < n; ++i) {
    float v = float(pixels[i]) / 65535.0f;
    bool colour = channels < 3 ? (i % channels) == 0 || channels == 1 : (i % channels) < 3;
    t.floats_[i] = (srgb && colour) ? srgb_to_linear(v) : v;
  }
  return t;
}

Rgba Texture::texel(int x, int y) const {
  size_t k = (size_t(y) * width_ + x) * channels_;
  float c[4] = {0, 0, 0, 1};
  if (!bytes_.empty()) {
    for (int i = 0; i < channels_ && i < 4; ++i) c[i] = luts().linear[bytes_[k + i]];
  } else {
    for (int i = 0; i < channels_ && i < 4; ++i) c[i] = floats_[k + i];
  }
  switch (channels_) {
    case 1: return {c[0], c[0], c[0], 1};
    case 2: return {c[0], c[0], c[0], c[1]};
    case 3: return {c[0], c[1], c[2], 1};
    default: return {c[0], c[1], c[2], c[3]};
  }
}

Rgba Texture::sample(Vec2 uv) const {
  float fx = uv.x * width_ - 0.5f, fy = uv.y * height_ - 0.5f;
  if (!std::isfinite(fx) || !std::isfinite(fy)) fx = fy = 0;  // a broken uv reads the first texel
  float flx = std::floor(fx), fly = std::floor(fy);
  float tx = fx - flx, ty = fy - fly;
  // Keep the integer part bounded before wrapping (huge uvs must not overflow int).
  flx = wrap_s_ == WrapMode::clamp ? std::clamp(flx, -1.0f, float(width_)) : std::fmod(flx, float(2 * width_));
  fly = wrap_t_ == WrapMode::clamp ? std::clamp(fly, -1.0f, float(height_)) : std::fmod(fly, float(2 * height_));
  int x0 = int(flx), y0 = int(fly);
  int xa = wrap(x0, width_, wrap_s_), xb = wrap(x0 + 1, width_, wrap_s_);
  int ya = wrap(y0, height_, wrap_t_), yb = wrap(y0 + 1, height_, wrap_t_);
  Rgba a = texel(xa, ya), b = texel(xb, ya), c = texel(xa, yb), d = texel(xb, yb);
  auto lerp2 = [&](float p, float q, float r, float s) {
    return (p * (1 - tx) + q * tx) * (1 - ty) + (r * (1 - tx) + s * tx) * ty;
  };
  Rgba out{lerp2(a.r, b.r, c.r, d.r), lerp2(a.g, b.g, c.g, d.g), lerp2(a.b, b.b, c.b, d.b), lerp2(a.a, b.a, c.a, d.a)};
  if (decode_after_) {
    out.r = srgb_to_linear(out.r);
    out.g = srgb_to_linear(out.g);
    out.b = srgb_to_linear(out.b);
  }
  return out;
}

}  // namespace envgrid
