// Quantises non-negative double weights to uint32 counts whose sum stays below 2^32, with every
// positive weight kept at >= 1 (docs/method/algorithm.md §2): the rule the SAT and the light grid's CDFs share,
// so that sampling and pdf read the same exact integers.
#pragma once
#include <cmath>
#include <cstddef>
#include <cstdint>

namespace envgrid {

// Scale for `count` weights of total `sum`: q = floor(w * scale), then max(q, 1) when w > 0.
// The budget keeps `count` for the round-ups to 1 and another `count` for floating-point rounding of the
// products, so the integer sum is below 2^32 whatever the weights (count must be below 2^30).
inline double quantization_scale(double sum, size_t count) {
  const double budget = 4294967295.0 - 2.0 * double(count);
  return sum > 0 ? budget / sum : 0.0;
}

inline uint32_t quantize_weight(double w, double scale) {
  if (!(w > 0) || scale <= 0) return 0;
  double q = std::floor(w * scale);
  return q < 1.0 ? 1u : uint32_t(q);
}

// The high 32 bits of a 64 x 32-bit product: a uniform integer in [0, total) (bias below 2^-32).
inline uint32_t uniform_below(uint64_t random_bits, uint32_t total) {
  return uint32_t((static_cast<unsigned __int128>(random_bits) * total) >> 64);
}

}  // namespace envgrid
