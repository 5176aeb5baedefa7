// What learning is asked to do (LearnSettings) and the arithmetic of its budget, rounds and fixed point:
// what every step of learning reads, and the farm's parts and rounds agree on.
#pragma once
#include <algorithm>
#include <cstdint>
#include <string>

#include "common/lightcache/light_cache.h"
#include "common/lightgrid/light_grid.h"
#include "common/render/russian_roulette.h"

namespace envgrid {

enum class LearnContribution : uint32_t { radiance = 0, cosine = 1, bsdf = 2 };
const char* contribution_name(LearnContribution c);
LearnContribution parse_contribution(const std::string& name);  // throws on an unknown name

struct LearnSettings {
  uint64_t paths = 1000000;
  int max_depth = 8;  // bounces of a learning path (the render's max depth)
  // Bounces before roulette starts: the render's (PathSettings::russian_roulette_from), so that learning
  // paths end where render paths do.
  int russian_roulette_from = kRussianRouletteFrom;
  uint64_t seed = 0;
  LearnContribution contribution = LearnContribution::bsdf;
  float classic_fraction = 0.5f;  // share of learning samples drawn by the classic sampler; the rest by cosine
  // Environment samples (shadow rays only) per learning vertex at the bounces that sample the grid
  // (0..AdaptiveEnvSampler::kGridLastVertex); deeper vertices draw one. Issue 22's "learn enough": a
  // camera-hit sample costs a shadow ray instead of a whole path (measured, docs/adaptive_sampling.md).
  int grid_vertex_light_samples = 4;
  double defensive_mix = 0.2;         // share of the classic tile distribution mixed into every learned cell (measured,
                                      // docs/adaptive_sampling.md)
  double neighbour_weight = 0.25;     // each of a learned cell's 8 neighbours adds this share of its values (measured,
                                      // docs/adaptive_sampling.md)
  double pool_full_below_hits = 100;  // ... times min(1, this / the cell's lit samples): well-learned cells pool less
  GridSize grid;
  int tiles_u = 32, tiles_v = 16;  // azimuth x elevation
  // Rounds (kLearnRounds of paths / kLearnRounds each): learning stops after a round that changed the
  // cells' distributions by less than stop_change (hits-weighted mean total variation), from round
  // kLearnMinRounds on; 0 = always learn every path (measured: docs/adaptive_sampling.md). With the light
  // cache every round runs (the cache needs the paths).
  double stop_change = 0.05;
  // A learned cell where even a perfect tile distribution would cut the second moment of its light by
  // less than this factor against classic (estimated from independent halves of the rounds, so learning
  // noise does not count as gain) samples classic: no grid cost where the grid buys nothing. 0 = never.
  double classic_below_gain = 1.1;
  // With the light cache, the same paths also record the cache (the prepass): learning and the cache
  // share every vertex and every environment sample and shadow ray (docs/method/lightcache.md).
  GiMode gi = GiMode::brute;
  // --gi auto: the prepass runs as gi = lightcache's, then keeps its cache only where it pays
  // (gi_choice.h); the blob records the choice.
  bool gi_auto = false;
  LightCacheSettings cache;
  // Keep each path's estimate of its pixel (LearnPartial::path_radiance), for the prepass counted in the
  // image. Changes no learned bit.
  bool keep_path_radiance = true;
};

// Throws std::invalid_argument naming the first setting out of range (with tile_count tiles).
void check_learn_settings(const LearnSettings& settings, int tile_count);

// Default learning budget: 5 % of the render's planned samples (a learning path costs about what a
// render sample does), at most 1e6 [paper] and at least 16384 paths: learning stays a small share of
// small renders and is today's 1e6 from about 1920x1080 at 10 spp up (docs/adaptive_sampling.md).
inline uint64_t default_learn_paths(int width, int height, int spp) {
  const double planned = double(std::max(1, width)) * double(std::max(1, height)) * double(std::max(1, spp));
  return uint64_t(std::clamp(0.05 * planned, 16384.0, 1000000.0));
}

// Learning runs in rounds: round r is the paths [r R, (r + 1) R) of the budget, R = ceil(paths / 8).
constexpr int kLearnRounds = 8;
constexpr int kLearnMinRounds = 2;  // the classic test needs two independent halves
inline uint64_t learn_round_paths(uint64_t paths) { return (paths + kLearnRounds - 1) / kLearnRounds; }
inline int learn_round_count(uint64_t paths) {
  return paths == 0 ? 0 : int((paths + learn_round_paths(paths) - 1) / learn_round_paths(paths));
}
inline uint64_t learn_round_begin(uint64_t paths, int round) {
  return std::min(paths, uint64_t(round) * learn_round_paths(paths));
}
// Whether learning may stop before its budget: with the light cache every round runs (the cache's error
// kept falling with paths after the grid had settled: LightCache.ErrorFallsWithSampleSizeAndPrepass).
bool learning_may_stop_early(const LearnSettings& settings);

// Environment samples a learning vertex at `bounce` draws (LearnSettings::grid_vertex_light_samples).
inline int learn_light_samples(const LearnSettings& s, int bounce) {
  return bounce <= AdaptiveEnvSampler::kGridLastVertex ? s.grid_vertex_light_samples : 1;
}

// Fixed point: contributions are measured in units of the map's luminance integral E = sum(lum dOmega),
// times 2^28. One sample saturates at cap = (2^64 - 1) / (the most samples a run can add: paths x the
// light samples and the escape of each of its vertices) so that no cell accumulator can overflow
// whatever the map; saturated samples are counted in LearnStats::saturated.
constexpr double kLearnFixedPointScale = 268435456.0;  // 2^28

}  // namespace envgrid
