// A cache hint that the optimiser keeps. GCC 12's dead-code elimination deletes a __builtin_prefetch
// whose function has no other effect (AdaptiveEnvSampler::prefetch_sample compiled to a bare `ret`
// from session 6 on, so the texel bucket it was meant to load was never prefetched); a volatile asm
// is never deleted. Elsewhere than x86 the builtin is used.
#pragma once

namespace envgrid {

inline void prefetch_line(const void* address) {
#if defined(__x86_64__) || defined(__i386__)
  asm volatile("prefetcht0 %0" : : "m"(*static_cast<const char*>(address)));
#else
  __builtin_prefetch(address);
#endif
}

}  // namespace envgrid
