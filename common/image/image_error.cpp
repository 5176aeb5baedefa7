#include "common/image/image_error.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <stdexcept>

namespace envgrid {

std::vector<double> pixel_rel_mse(const Image& image, const ErrorReference& reference, double exposure,
                                  const Image* denominator) {
  const Image& ref = *reference.mean;
  const Image& den = denominator ? *denominator : ref;
  if (image.width != ref.width || image.height != ref.height || den.width != ref.width || den.height != ref.height)
    throw std::invalid_argument("pixel_rel_mse: image is " + std::to_string(image.width) + "x" +
                                std::to_string(image.height) + ", reference " + std::to_string(ref.width) + "x" +
                                std::to_string(ref.height));
  const bool split = reference.half_a && reference.half_b;
  std::vector<double> out(size_t(image.width) * size_t(image.height));
  for (size_t p = 0; p < out.size(); ++p) {
    double sum = 0;
    for (int c = 0; c < 3; ++c) {
      const size_t i = p * 4 + size_t(c);
      const double r = exposure * ref.rgba[i], d = exposure * image.rgba[i] - r;
      double e = d * d;
      if (split) {
        const double h = 0.5 * exposure * (double(reference.half_a->rgba[i]) - double(reference.half_b->rgba[i]));
        e -= h * h;
      }
      const double q = exposure * den.rgba[i];
      sum += e / (q * q + 1e-2);
    }
    out[p] = sum / 3;
  }
  return out;
}

BlockErrors block_rel_mse(const std::vector<double>& pixel_error, int width, int height, int block) {
  if (block <= 0 || width <= 0 || height <= 0 || pixel_error.size() != size_t(width) * size_t(height))
    throw std::invalid_argument("block_rel_mse: pixel errors do not match the image size or the block is empty");
  BlockErrors b;
  b.blocks_x = (width + block - 1) / block;
  b.blocks_y = (height + block - 1) / block;
  b.error.assign(size_t(b.blocks_x) * size_t(b.blocks_y), 0.0);
  std::vector<int> count(b.error.size(), 0);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      const size_t k = size_t(y / block) * size_t(b.blocks_x) + size_t(x / block);
      b.error[k] += pixel_error[size_t(y) * size_t(width) + size_t(x)];
      ++count[k];
    }
  for (size_t k = 0; k < b.error.size(); ++k) b.error[k] /= count[k];
  return b;
}

ErrorTail worst_blocks(const std::vector<double>& block_error, double fraction) {
  ErrorTail t;
  if (block_error.empty()) return t;
  std::vector<double> sorted = block_error;
  std::sort(sorted.begin(), sorted.end(), std::greater<double>());
  t.blocks = std::clamp(int(std::ceil(fraction * double(sorted.size()))), 1, int(sorted.size()));
  double total = 0, tail = 0;
  for (size_t k = 0; k < sorted.size(); ++k) {
    total += sorted[k];
    if (k < size_t(t.blocks)) tail += sorted[k];
  }
  t.share = total > 0 ? tail / total : 0;
  t.mean = tail / t.blocks;
  return t;
}

}  // namespace envgrid
