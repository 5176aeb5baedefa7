// Walker's alias method in integers: n non-negative counts q_i with total Q (< 2^32) become n buckets of
// capacity Q, each split between its own index and one alias, so that a draw costs one bucket read and
// picks index i with probability exactly q_i / Q (up to the 2^-32 bias of uniform_below, as every
// integer draw here). Being exact, it can replace a CDF search without changing any pdf: the pdf keeps
// reading q_i / Q from the same integers, the table only decides how the draw finds them.
//
// Construction is Vose's: buckets are filled in integers (bucket capacity Q, an index's mass n q_i),
// so no rounding enters; an index with q_i = 0 keeps a threshold of 0 and is never drawn.
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

#include "common/sampling/quantize.h"

namespace envgrid {

// One bucket, with the counts of both indices it can answer: a draw reads one 16-byte bucket and gets
// the drawn index's count with it (the caller's pdf then needs no second look-up).
struct AliasBucket {
  uint32_t threshold;  // draws u in [0, Q): u < threshold keeps the bucket's own index, else its alias
  uint32_t alias;
  uint32_t own_count, alias_count;
};

// Builds the n buckets of `counts` into `out` (out[0..n)); false, with out untouched, when the total is 0.
// The total must be below 2^32 (the quantisers guarantee it).
bool build_alias_buckets(const uint32_t* counts, size_t n, AliasBucket* out);

struct AliasDraw {
  uint32_t index, count;
};

// One draw from n buckets of total Q > 0 with 64 random bits: the bucket from the bits' high part, the
// threshold test from the remainder of the same product (its fraction is uniform given the bucket).
// The bucket a draw from n buckets with these bits reads (for prefetching it).
inline uint32_t alias_bucket_of(uint32_t n, uint64_t random_bits) {
  return uint32_t((static_cast<unsigned __int128>(random_bits) * n) >> 64);
}

inline AliasDraw draw_alias(const AliasBucket* buckets, uint32_t n, uint32_t total, uint64_t random_bits) {
  const unsigned __int128 scaled = static_cast<unsigned __int128>(random_bits) * n;
  const uint32_t bucket = uint32_t(scaled >> 64);  // = alias_bucket_of(n, random_bits)
  const AliasBucket b = buckets[bucket];
  return uniform_below(uint64_t(scaled), total) < b.threshold ? AliasDraw{bucket, b.own_count}
                                                              : AliasDraw{b.alias, b.alias_count};
}

// An alias table that owns its buckets (for tests and small distributions).
class AliasTable {
 public:
  AliasTable() = default;
  explicit AliasTable(const std::vector<uint32_t>& counts);
  uint32_t total() const { return total_; }
  size_t size() const { return buckets_.size(); }
  const std::vector<AliasBucket>& buckets() const { return buckets_; }
  // False when the total is 0.
  bool sample(uint64_t random_bits, AliasDraw& draw) const {
    if (total_ == 0) return false;
    draw = draw_alias(buckets_.data(), uint32_t(buckets_.size()), total_, random_bits);
    return true;
  }

 private:
  std::vector<AliasBucket> buckets_;
  uint32_t total_ = 0;
};

}  // namespace envgrid
