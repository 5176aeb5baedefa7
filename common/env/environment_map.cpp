#include "common/env/environment_map.h"

#include <OpenImageIO/imageio.h>

#include <cmath>
#include <filesystem>
#include <stdexcept>

#include "common/util/log.h"

namespace envgrid {

EnvironmentMap::EnvironmentMap(int width, int height, std::vector<Vec3> texels, float rotation_degrees, float intensity)
    : width_(width),
      height_(height),
      texels_(std::move(texels)),
      rotation_degrees_(rotation_degrees),
      intensity_(intensity) {
  if (width <= 0 || height <= 0 || texels_.size() != size_t(width) * size_t(height))
    throw std::invalid_argument("environment map: texel count does not match " + std::to_string(width) + "x" +
                                std::to_string(height));
  if (!std::isfinite(intensity) || intensity < 0)
    throw std::invalid_argument(
        "environment map: intensity (--env-intensity / env_intensity) must be finite and >= 0, got " +
        std::to_string(intensity));
  double r = double(rotation_degrees) * kPiD / 180.0;
  cos_r_ = float(std::cos(r));
  sin_r_ = float(std::sin(r));

  for (Vec3& t : texels_) {
    bool bad = false;
    for (int c = 0; c < 3; ++c)
      if (!std::isfinite(t[c]) || t[c] < 0) {
        t[c] = 0;
        bad = true;
      }
    sanitized_ += bad;
  }

  row_cos_.resize(height_ + 1);
  for (int j = 0; j <= height_; ++j) row_cos_[j] = std::cos(kPiD * j / height_);
  row_cos_[0] = 1.0;
  row_cos_[height_] = -1.0;
  // 64 x the float rounding of an angle, in texel units (see direction_in_texel).
  edge_margin_x_ = 64.0 * width_ / 16777216.0;
  edge_margin_y_ = 64.0 * height_ / 16777216.0;
  row_solid_angle_.resize(height_);
  for (int j = 0; j < height_; ++j)
    row_solid_angle_[j] = (2.0 * kPiD / width_) * (std::cos(kPiD * j / height_) - std::cos(kPiD * (j + 1) / height_));

  std::vector<double> weights(texels_.size());
  for (int j = 0; j < height_; ++j)
    for (int i = 0; i < width_; ++i) {
      size_t k = size_t(j) * width_ + i;
      weights[k] = double(luminance(texels_[k])) * row_solid_angle_[j];
    }
  for (int j = 0; j < height_; ++j) {
    double row = 0;
    for (int i = 0; i < width_; ++i) row += luminance(texels_[size_t(j) * width_ + i]);
    luminance_integral_ += row * row_solid_angle_[j];
  }
  sat_.build(weights, width_, height_);
}

EnvironmentMap EnvironmentMap::load(const std::string& path, float rotation_degrees, float intensity) {
  if (!std::filesystem::exists(path)) throw std::runtime_error(path + ": environment map file not found");
  auto in = OIIO::ImageInput::open(path);
  if (!in) throw std::runtime_error(path + ": cannot read as an image (" + OIIO::geterror() + ")");
  const OIIO::ImageSpec& spec = in->spec();
  const int w = spec.width, h = spec.height, nc = spec.nchannels;
  if (w <= 0 || h <= 0) throw std::runtime_error(path + ": image has no pixels");
  if (size_t(w) * size_t(h) > (size_t(1) << 30))  // the 32-bit SAT's limit (e.g. 32768 x 16384 + 1 row)
    throw std::runtime_error(path + ": image of " + std::to_string(w) + "x" + std::to_string(h) +
                             " texels is too large (the limit is 2^30 texels, e.g. 32768 x 16384)");
  std::vector<float> pixels(size_t(w) * h * nc);
  if (!in->read_image(0, 0, 0, nc, OIIO::TypeDesc::FLOAT, pixels.data()))
    throw std::runtime_error(path + ": failed to decode (" + in->geterror() + ")");
  in->close();
  std::vector<Vec3> texels(size_t(w) * h);
  for (size_t k = 0; k < texels.size(); ++k) {
    const float* p = &pixels[k * nc];
    texels[k] = nc >= 3 ? Vec3(p[0], p[1], p[2]) : Vec3(p[0]);
  }
  EnvironmentMap map(w, h, std::move(texels), rotation_degrees, intensity);
  if (map.sanitized_texels() > 0)
    log_warn("environment map has non-finite or negative texels, set to 0",
             {{"file", path}, {"texels", std::to_string(map.sanitized_texels())}});
  return map;
}

void EnvironmentMap::texel_of(Vec3 world_dir, int& x, int& y) const {
  // atan2 for the polar angle: acos of a float y cannot tell the top rows of an 8k-high map apart (one
  // float ulp below 1 is already 3.5e-4 rad from the pole, a whole texel).
  Vec3 d = to_map(world_dir);
  const float s = 0.5f + std::atan2(d.z, d.x) * (0.5f * kInvPi);
  const float t = std::atan2(std::sqrt(d.x * d.x + d.z * d.z), d.y) * kInvPi;
  const float fx = s * float(width_), fy = t * float(height_);
  x = fx >= 0 && fx < float(width_) ? std::min(int(fx), width_ - 1) : 0;  // s == 1 wraps to column 0; NaN to 0
  y = fy >= 0 ? std::min(int(fy), height_ - 1) : 0;
}

Vec3 EnvironmentMap::map_direction_in_texel(int x, int y, double u1, double u2) const {
  // Uniform in cos(theta) over the row = uniform in solid angle. cos and sin(theta) in double: in float,
  // the rows next to the poles of an 8k-high map collapse onto one cos value.
  const double c = std::clamp(row_cos_[y] + (row_cos_[y + 1] - row_cos_[y]) * u2, -1.0, 1.0);
  const float sin_theta = float(std::sqrt(std::max(0.0, (1.0 - c) * (1.0 + c))));
  const float alpha = 2.0f * kPi * (float((double(x) + u1) / double(width_)) - 0.5f);
  return Vec3(sin_theta * std::cos(alpha), float(c), sin_theta * std::sin(alpha));
}

Vec3 EnvironmentMap::direction_in_texel(int x, int y, float u1, float u2) const {
  double a = u1, b = u2;
  for (int attempt = 0;; ++attempt) {
    Vec3 d = to_world(map_direction_in_texel(x, y, a, b));
    // Float rounding (of s, the trigonometry and the rotation) moves a direction by a few ulps: only a
    // point that close to an edge, or in the two rows at each pole, can land in the neighbour texel.
    const bool near_edge = a < edge_margin_x_ || a > 1 - edge_margin_x_ || b < edge_margin_y_ ||
                           b > 1 - edge_margin_y_ || y < 2 || y >= height_ - 2;
    if (!near_edge || attempt == 4) return d;
    int tx, ty;
    texel_of(d, tx, ty);
    if (tx == x && ty == y) return d;
    // Pull the point towards the texel's centre so that the texel seen is the texel sampled.
    a = 0.5 + (a - 0.5) * 0.98;
    b = 0.5 + (b - 0.5) * 0.98;
  }
}

}  // namespace envgrid
