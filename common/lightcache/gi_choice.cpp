#include "common/lightcache/gi_choice.h"

#include <cstdio>

namespace envgrid {

GiChoice choose_gi(const LightCacheSums& sums, uint64_t paths, const LightCacheSettings& settings) {
  uint64_t answered = 0;
  for (const CacheEntry& e : sums.entries)
    if (e.count >= settings.min_samples) answered += e.count;
  const double n = double(paths > 0 ? paths : 1);
  const double answered_records = sums.records > 0 ? double(answered) / double(sums.records) : 0.0;
  return gi_choice_from(double(sums.read_counts.first_bounce_hits) / n, answered_records,
                        double(sums.read_counts.reads) / n * answered_records);
}

GiChoice gi_choice_from(double first_bounce_hits, double answered_records, double answers_per_sample) {
  GiChoice c;
  c.first_bounce_hits = first_bounce_hits;
  c.answered_records = answered_records;
  c.answers_per_sample = answers_per_sample;
  c.mode = c.answers_per_sample >= kAutoCacheMinAnswers ? GiMode::lightcache : GiMode::brute;
  char text[256];
  std::snprintf(text, sizeof text,
                "%s: %.2f expected cache answers per sample (%s %.2f; first bounces that hit the scene %.2f, "
                "records in cells that answer %.2f)",
                c.mode == GiMode::lightcache ? "light cache" : "brute force", c.answers_per_sample,
                c.mode == GiMode::lightcache ? ">=" : "<", kAutoCacheMinAnswers, c.first_bounce_hits,
                c.answered_records);
  c.reason = text;
  return c;
}

}  // namespace envgrid
