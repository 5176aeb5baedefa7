// --gi auto's decision (common/lightcache/gi_choice.h) from the prepass's counts.
#include <gtest/gtest.h>

#include "common/lightcache/gi_choice.h"

using namespace envgrid;

namespace {

CacheEntry entry_with(uint64_t count, int32_t ix) {
  CacheEntry e;
  e.key.ix = ix;
  e.count = count;
  return e;
}

}  // namespace

// Answers per sample = the share of paths the cache would stop x the share of records in cells with
// enough records; the cache is kept from kAutoCacheMinAnswers up.
TEST(GiChoice, ExpectedAnswersAreReadsTimesAnsweredRecords) {
  LightCacheSettings s;
  s.min_samples = 5;
  LightCacheSums sums;
  sums.entries = {entry_with(4, 0), entry_with(5, 1), entry_with(11, 2)};  // 16 of 20 records answer
  sums.records = 20;
  sums.read_counts = {90, 80};
  const GiChoice kept = choose_gi(sums, 100, s);
  EXPECT_DOUBLE_EQ(kept.first_bounce_hits, 0.9);
  EXPECT_DOUBLE_EQ(kept.answered_records, 0.8);
  EXPECT_DOUBLE_EQ(kept.answers_per_sample, 0.8 * 0.8);
  EXPECT_EQ(kept.mode, GiMode::lightcache);
  EXPECT_NE(kept.reason.find("light cache: 0.64 expected cache answers per sample (>= 0.40"), std::string::npos)
      << kept.reason;
  sums.read_counts = {90, 49};  // 0.49 x 0.8 = 0.392 < 0.4
  const GiChoice dropped = choose_gi(sums, 100, s);
  EXPECT_EQ(dropped.mode, GiMode::brute);
  EXPECT_NE(dropped.reason.find("brute force: 0.39"), std::string::npos) << dropped.reason;
  // No records (nothing cacheable was seen) or no paths: brute force, no division by zero.
  EXPECT_EQ(choose_gi(LightCacheSums{}, 100, s).mode, GiMode::brute);
  EXPECT_EQ(choose_gi(LightCacheSums{}, 0, s).answers_per_sample, 0.0);
  // The choice read back from its measures is the same choice.
  const GiChoice again = gi_choice_from(kept.first_bounce_hits, kept.answered_records, kept.answers_per_sample);
  EXPECT_EQ(again.mode, kept.mode);
  EXPECT_EQ(again.reason, kept.reason);
}
