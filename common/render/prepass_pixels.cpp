// The prepass's camera paths counted in the image (prepass_pixels.h).
#include "common/render/prepass_pixels.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>

#include "common/lightgrid/learning_path.h"

namespace envgrid {

std::string PrepassCount::summary() const {
  char text[200];
  std::snprintf(text, sizeof text, "%llu prepass paths in %llu pixels, weight %.4g (relative variance %.4g / %.4g)",
                static_cast<unsigned long long>(paths), static_cast<unsigned long long>(pixels), weight,
                render_variance, prepass_variance);
  return text;
}

namespace {

// Per pixel and channel 1 / (D^2 + floor), D the mean of its up-to-8 neighbours (error_channel's
// weighting): a pixel's squared errors in the image's relMSE units.
std::vector<double> relative_weights(const Image& image, double floor) {
  std::vector<double> w(size_t(image.width) * image.height * 3);
  for (int y = 0; y < image.height; ++y)
    for (int x = 0; x < image.width; ++x) {
      double around[3];
      neighbour_mean(image, x, y, around);
      for (int c = 0; c < 3; ++c)
        w[(size_t(y) * image.width + x) * 3 + size_t(c)] = 1.0 / (around[c] * around[c] + floor);
    }
  return w;
}

// A pixel the render reached with enough samples for a variance.
bool rendered(const Image& image, size_t i) {
  if (!(image.noise.samples[i] >= 2)) return false;
  for (int c = 0; c < 3; ++c)
    if (!std::isfinite(image.noise.variance[i * 3 + size_t(c)])) return false;
  return true;
}

}  // namespace

PrepassCount count_prepass(Image& image, const std::vector<float>& path_radiance) {
  PrepassCount out;
  const uint64_t pixels = uint64_t(image.width) * uint64_t(image.height);
  if (path_radiance.empty() || pixels == 0) return out;
  if (image.noise.samples.size() != pixels || image.noise.variance.size() != pixels * 3)
    throw std::invalid_argument("count_prepass: the image has no noise channels to weigh its samples by");
  if (path_radiance.size() % 3 != 0)
    throw std::invalid_argument("count_prepass: " + std::to_string(path_radiance.size()) +
                                " radiance values are not RGB triples");
  const std::vector<double> w = relative_weights(image, relative_variance_floor(mean_luminance(image)));
  // Per pixel: the prepass samples' sum and count, and their squared spread about the render's value
  // less the render's own variance (sum_k (x_k - R)^2 - n_p var(R) estimates n_p var(x)), relative.
  std::vector<double> sum(size_t(pixels) * 3, 0.0), spread(size_t(pixels), 0.0);
  std::vector<uint32_t> count(size_t(pixels), 0);
  const uint64_t paths = path_radiance.size() / 3, stride = learning_pixel_stride(pixels);
  for (uint64_t p = 0; p < paths; ++p) {
    const size_t i = size_t(learning_path_pixel(p, pixels, stride));
    if (!rendered(image, i)) continue;
    const float* x = &path_radiance[size_t(p) * 3];
    const float* r = image.pixel(int(i % size_t(image.width)), int(i / size_t(image.width)));
    double s = 0;
    for (int c = 0; c < 3; ++c) {
      sum[i * 3 + size_t(c)] += x[c];
      const double d = double(x[c]) - r[c];
      s += (d * d - image.noise.variance[i * 3 + size_t(c)]) * w[i * 3 + size_t(c)];
    }
    spread[i] += s / 3;
    ++count[i];
  }
  // rho from the pixels that have both: a render sample's relative variance (n_r var(R)) against a
  // prepass sample's.
  double render = 0, prepass = 0;
  for (size_t i = 0; i < size_t(pixels); ++i) {
    if (count[i] == 0) continue;
    double v = 0;
    for (int c = 0; c < 3; ++c) v += image.noise.variance[i * 3 + size_t(c)] * w[i * 3 + size_t(c)];
    render += double(image.noise.samples[i]) * v / 3;
    prepass += spread[i];
    ++out.pixels;
    out.paths += count[i];
  }
  if (out.paths == 0) return out;
  out.render_variance = render / double(out.pixels);
  out.prepass_variance = prepass / double(out.paths);
  out.weight = out.prepass_variance > 0 ? std::min(kMaxPrepassWeight, out.render_variance / out.prepass_variance)
                                        : kMaxPrepassWeight;
  const double rho = out.weight;
  for (size_t i = 0; i < size_t(pixels); ++i) {
    if (count[i] == 0) continue;
    const double n_r = image.noise.samples[i], total = n_r + rho * double(count[i]);
    float* v = &image.rgba[i * 4];
    for (int c = 0; c < 3; ++c) {
      v[c] = float((n_r * v[c] + rho * sum[i * 3 + size_t(c)]) / total);
      float& var = image.noise.variance[i * 3 + size_t(c)];
      var = float(var * n_r / total);
    }
    image.noise.samples[i] = float(n_r + double(count[i]));
  }
  error_channel(image);
  return out;
}

}  // namespace envgrid
