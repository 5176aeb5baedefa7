// Counter-based random numbers: every value is a pure function of (seed, pixel, sample, dimension),
// so an image does not depend on thread count, bucket size or bucket order.
#pragma once
#include <cstdint>

namespace envgrid {

// MurmurHash3's 64-bit finaliser: a bijective mixer with full avalanche.
inline uint64_t mix64(uint64_t k) {
  k ^= k >> 33;
  k *= 0xff51afd7ed558ccdULL;
  k ^= k >> 33;
  k *= 0xc4ceb9fe1a85ec53ULL;
  k ^= k >> 33;
  return k;
}

class PixelRng {
 public:
  PixelRng(uint64_t seed, uint32_t px, uint32_t py, uint32_t sample) {
    uint64_t pixel_key = (uint64_t(py) << 32) | px;
    key_ = mix64(mix64(seed * 0x9e3779b97f4a7c15ULL + 0x632be59bd9b4e019ULL) ^ pixel_key);
    key_ = mix64(key_ ^ (uint64_t(sample) * 0xd1b54a32d192ed03ULL));
  }
  // Next dimension as 64 random bits.
  uint64_t next_u64() { return mix64(key_ + (++dimension_) * 0x9e3779b97f4a7c15ULL); }
  // Uniform float in [0, 1).
  float next_float() { return float(next_u64() >> 40) * 0x1.0p-24f; }
  // The bits next_u64 will return `ahead` draws from now, without drawing them (for prefetch hints).
  uint64_t peek_u64(uint32_t ahead = 1) const { return mix64(key_ + (dimension_ + ahead) * 0x9e3779b97f4a7c15ULL); }
  uint32_t dimension() const { return dimension_; }

 private:
  uint64_t key_;
  uint32_t dimension_ = 0;
};

}  // namespace envgrid
