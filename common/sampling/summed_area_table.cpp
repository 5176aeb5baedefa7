#include "common/sampling/summed_area_table.h"

#include <cmath>
#include <stdexcept>

#include "common/sampling/quantize.h"

namespace envgrid {

void SummedAreaTable::build(const std::vector<double>& weights, int width, int height) {
  if (width <= 0 || height <= 0 || weights.size() != size_t(width) * size_t(height))
    throw std::invalid_argument("SummedAreaTable: weights do not match the size " + std::to_string(width) + "x" +
                                std::to_string(height));
  width_ = width;
  height_ = height;
  double sum = 0;
  for (double w : weights) sum += w;
  if (weights.size() >= (size_t(1) << 30))
    throw std::invalid_argument("SummedAreaTable: too many texels for a 32-bit table");
  const double scale = quantization_scale(sum, weights.size());
  table_.assign(size_t(width + 1) * size_t(height + 1), 0u);
  for (int y = 0; y < height; ++y) {
    uint32_t row_prefix = 0;
    for (int x = 0; x < width; ++x) {
      row_prefix += quantize_weight(weights[size_t(y) * width + x], scale);
      table_[size_t(y + 1) * (width + 1) + (x + 1)] = table_[size_t(y) * (width + 1) + (x + 1)] + row_prefix;
    }
  }
}

bool SummedAreaTable::sample(const TexelRect& r, uint64_t random_bits, int& x, int& y) const {
  const uint32_t total = rect_sum(r);
  if (total == 0) return false;
  uint32_t target = uniform_below(random_bits, total);

  // Column: the last c in [x0, x1) whose prefix over [x0, c) x [y0, y1) is <= target.
  const uint32_t corner = at(r.x0, r.y1) - at(r.x0, r.y0);
  auto column_prefix = [&](int c) { return at(c, r.y1) - at(c, r.y0) - corner; };
  int lo = r.x0, hi = r.x1 - 1;
  while (lo < hi) {
    int mid = (lo + hi + 1) / 2;
    if (column_prefix(mid) <= target) lo = mid;
    else hi = mid - 1;
  }
  x = lo;
  target -= column_prefix(x);

  // Row inside column x: the last row in [y0, y1) whose prefix over [y0, row) is <= target.
  const uint32_t column_base = at(x + 1, r.y0) - at(x, r.y0);
  auto row_prefix = [&](int row) { return at(x + 1, row) - at(x, row) - column_base; };
  lo = r.y0;
  hi = r.y1 - 1;
  while (lo < hi) {
    int mid = (lo + hi + 1) / 2;
    if (row_prefix(mid) <= target) lo = mid;
    else hi = mid - 1;
  }
  y = lo;
  return true;
}

}  // namespace envgrid
