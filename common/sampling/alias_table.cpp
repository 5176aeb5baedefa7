#include "common/sampling/alias_table.h"

#include <stdexcept>
#include <string>

namespace envgrid {

bool build_alias_buckets(const uint32_t* counts, size_t n, AliasBucket* out) {
  uint64_t total = 0;
  for (size_t i = 0; i < n; ++i) total += counts[i];
  if (total == 0) return false;
  if (total > 0xffffffffull || n > 0xffffffffull)
    throw std::invalid_argument("alias table: total " + std::to_string(total) + " over " + std::to_string(n) +
                                " entries does not fit 32 bits");
  // mass[i] = n q_i; buckets hold `total` each. Indices below capacity are "small", the rest "large".
  // The two stacks share one array: small from the front, large from the back.
  thread_local std::vector<uint64_t> mass;
  thread_local std::vector<uint32_t> stack;
  mass.resize(n);
  stack.resize(n);
  size_t small_top = 0, large_bottom = n;
  for (size_t i = 0; i < n; ++i) {
    mass[i] = uint64_t(counts[i]) * n;
    if (mass[i] < total) stack[small_top++] = uint32_t(i);
    else stack[--large_bottom] = uint32_t(i);
  }
  size_t large_top = n;  // large entries live in [large_bottom, large_top)
  while (small_top > 0 && large_top > large_bottom) {
    const uint32_t s = stack[--small_top];
    const uint32_t g = stack[large_top - 1];
    out[s] = {uint32_t(mass[s]), g, counts[s], counts[g]};  // mass[s] < total: fits 32 bits
    mass[g] -= total - mass[s];
    if (mass[g] < total) {
      --large_top;
      // g moves to the small stack; the small stack's top is below large_bottom, so there is room.
      stack[small_top++] = g;
    }
  }
  // Integer arithmetic leaves every remaining index with exactly `total`: a full bucket of its own.
  while (large_top > large_bottom) {
    const uint32_t g = stack[--large_top];
    out[g] = {uint32_t(total), g, counts[g], counts[g]};
  }
  while (small_top > 0) {  // unreachable with exact sums; kept so a bucket is never left unset
    const uint32_t s = stack[--small_top];
    out[s] = {uint32_t(mass[s]), s, counts[s], counts[s]};
  }
  return true;
}

AliasTable::AliasTable(const std::vector<uint32_t>& counts) : buckets_(counts.size(), AliasBucket{0, 0, 0, 0}) {
  uint64_t total = 0;
  for (uint32_t c : counts) total += c;
  if (total > 0xffffffffull) throw std::invalid_argument("alias table: counts sum beyond 32 bits");
  total_ = uint32_t(total);
  build_alias_buckets(counts.data(), counts.size(), buckets_.data());
}

}  // namespace envgrid
