// `--gi auto`: whether the light cache pays for a frame, decided from what its prepass traced
// (docs/lightcache.md, "gi auto"). The cache saves a render path everything after its first bounce
// where it answers, and costs its bias and its records; it pays where most first bounces are answered.
#pragma once
#include <cstdint>
#include <string>

#include "common/lightcache/light_cache.h"

namespace envgrid {

// The share of render samples the cache is expected to answer at their first bounce, from which auto
// keeps the cache (measured on the shared scenes: docs/lightcache.md).
constexpr double kAutoCacheMinAnswers = 0.4;

struct GiChoice {
  GiMode mode = GiMode::brute;
  double first_bounce_hits = 0;   // share of prepass paths whose first bounce hit the scene (enclosure)
  double answered_records = 0;    // share of records in cells that answer (enough records)
  double answers_per_sample = 0;  // expected cache answers per render sample: the decision
  std::string reason;             // one sentence for the log and the EXR
};

// From the prepass's sums of `paths` paths (a cache with gi = lightcache's settings).
GiChoice choose_gi(const LightCacheSums& sums, uint64_t paths, const LightCacheSettings& settings);
// The choice and its reason from its three measures (as a blob stores them).
GiChoice gi_choice_from(double first_bounce_hits, double answered_records, double answers_per_sample);

}  // namespace envgrid
