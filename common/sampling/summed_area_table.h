// Integer summed-area table over a W x H grid of non-negative weights, with exact rectangle sums and
// sampling of a texel inside any rectangle with probability q_texel / Q_rect (docs/method/algorithm.md §2).
//
// Weights are quantised once, in double, to integers q with sum(q) < 2^32 and q >= 1 wherever w > 0, so
// every rectangle sum read from the uint32 table with wrap-around arithmetic is exact. Sampling and the
// pdf read the same integers, so they agree exactly.
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

#include "common/util/prefetch.h"

namespace envgrid {

struct TexelRect {
  int x0 = 0, y0 = 0, x1 = 0, y1 = 0;  // half-open: [x0, x1) x [y0, y1)
};

class SummedAreaTable {
 public:
  SummedAreaTable() = default;
  // weights: row-major, width * height, each finite and >= 0 (callers sanitise).
  void build(const std::vector<double>& weights, int width, int height);

  int width() const { return width_; }
  int height() const { return height_; }
  uint32_t total() const { return rect_sum({0, 0, width_, height_}); }
  uint32_t rect_sum(const TexelRect& r) const {
    return at(r.x1, r.y1) - at(r.x0, r.y1) - at(r.x1, r.y0) + at(r.x0, r.y0);
  }
  uint32_t texel(int x, int y) const { return rect_sum({x, y, x + 1, y + 1}); }
  // Starts loading the two table rows texel(x, y) reads.
  void prefetch_texel(int x, int y) const {
    prefetch_line(&table_[size_t(y) * size_t(width_ + 1) + size_t(x)]);
    prefetch_line(&table_[size_t(y + 1) * size_t(width_ + 1) + size_t(x)]);
  }

  // Picks a texel of r with probability texel(x, y) / rect_sum(r), from 64 uniform random bits.
  // Returns false (and touches nothing) when the rectangle's sum is 0.
  bool sample(const TexelRect& r, uint64_t random_bits, int& x, int& y) const;

  size_t memory_bytes() const { return table_.size() * sizeof(uint32_t); }

 private:
  // Prefix sum over [0, x) x [0, y), modulo 2^32.
  uint32_t at(int x, int y) const { return table_[size_t(y) * size_t(width_ + 1) + size_t(x)]; }

  int width_ = 0, height_ = 0;
  std::vector<uint32_t> table_;
};

}  // namespace envgrid
