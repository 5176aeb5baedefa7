// The learning phase (docs/method/algorithm.md §4): camera paths traced before rendering; at every non-delta path
// vertex one environment sample and its shadow ray; the sample's contribution is added to (cell of the
// vertex, tile of the sample) in 64-bit fixed point with integer atomics, so the learned grid is
// bit-identical for any thread count or schedule. Then per cell a quantised CDF over tiles.
#pragma once
#include <algorithm>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "common/env/classic_env_sampler.h"
#include "common/lightcache/light_cache.h"
#include "common/lightgrid/light_grid.h"
#include "common/scene/scene.h"
#include "common/util/zeroed_array.h"

namespace envgrid {

enum class LearnContribution : uint32_t { radiance = 0, cosine = 1, bsdf = 2 };
const char* contribution_name(LearnContribution c);
LearnContribution parse_contribution(const std::string& name);  // throws on an unknown name

struct LearnSettings {
  uint64_t paths = 1000000;
  int max_depth = 8;  // bounces of a learning path (the render's max depth)
  uint64_t seed = 0;
  LearnContribution contribution = LearnContribution::bsdf;
  float classic_fraction = 0.5f;      // share of learning samples drawn by the classic sampler; the rest by cosine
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
  LightCacheSettings cache;
};

struct LearnStats {
  double seconds = 0;  // paths, pooling and tables (with AdaptiveLight: also the sampler, cache, blob, digest)
  uint64_t vertices = 0, shadow_rays = 0, rays = 0, saturated = 0;
  int learned_cells = 0, classic_cells = 0;  // classic: learned, but sampling classic (classic_below_gain)
  int rounds = 0;                            // learning rounds used (of kLearnRounds)
  uint64_t median_hits = 0;                  // over cells that learned: samples that added something
};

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

// Fixed point: contributions are measured in units of the map's luminance integral E = sum(lum dOmega),
// times 2^28. One sample saturates at cap = (2^64 - 1) / (paths * (max_depth + 1)) so that no cell
// accumulator can overflow whatever the map; saturated samples are counted in LearnStats::saturated.
constexpr double kLearnFixedPointScale = 268435456.0;  // 2^28

// Neighbour pooling: a cell that learned something gets, added to its own values, w_c times the values of
// each of its 8 neighbours (azimuth wraps around; polar angle does not), w_c = weight x min(1,
// full_below_hits / hits_c), hits_c = the cell's learning samples that added something. Learning noise
// limits the sampler more than cell size does (docs/method/algorithm.md §4): in the shared interiors the median
// learned cell has 4-8 lit samples, and weight 0.25 did as much as 3x the learning paths; a small open
// object's cells (~1300 lit samples each) lost 20-30 % when blurred, hence the scaling. Cells that
// learned nothing are left empty, so they keep the classic fallback. weights: cells x tiles.
std::vector<double> pool_neighbour_cells(const std::vector<double>& weights, const std::vector<uint64_t>& hits,
                                         GridSize grid, int tiles, double weight, double full_below_hits);

// Learning's integer sums over the paths [path_begin, path_end) of the settings' `paths`. Parts add up
// exactly (integers, each capped against the whole run), so a frame learned as any number of parts, on
// any number of farm workers, gets the same grid bits as one pass.
struct LearnPartial {
  uint64_t path_begin = 0, path_end = 0;
  ZeroedArray<uint64_t> values;  // cells x tiles, fixed point (zero outside cells with hits)
  std::vector<uint64_t> hits;    // cells: learning samples that added something
  uint64_t vertices = 0, shadow_rays = 0, rays = 0, saturated = 0;
  double seconds = 0;                   // compute time of the part(s)
  LightCacheSums cache;                 // the light-cache records of these paths (gi = lightcache), sorted by key
  void add(const LearnPartial& other);  // sizes must match; ranges are the caller's to check
};

LearnPartial learn_partial(const Scene& scene, const Camera& camera, int width, int height, const EnvironmentMap& env,
                           const ClassicEnvSampler& classic, const EnvTiles& tiles, const LearnSettings& settings,
                           uint64_t path_begin, uint64_t path_end, int threads,
                           const std::function<void(size_t, size_t)>& progress = {});
// The learned cells' normalised pooled distributions after a round (rows for learned cells only).
struct LearnedDistributions {
  std::vector<int32_t> row_of_cell;  // per cell: its row in rows, -1 while it has learned nothing
  std::vector<double> rows;          // tiles values per row
};

// Rounds in order -> the stopping rule, from integer sums only (so the same rounds and bytes for any
// thread count and any split of a round into parts). Feed each round's summed parts to add_round until
// it returns true (converged, or the budget is spent); then finish with all() and odd().
class LearnRounds {
 public:
  LearnRounds(const LearnSettings& settings, int tile_count);
  bool add_round(const LearnPartial& round);  // rounds must come in order, each whole
  // Learns the next round in place (no per-round copy of the sums); the same bits as add_round.
  bool learn_round(const Scene& scene, const Camera& camera, int width, int height, const EnvironmentMap& env,
                   const ClassicEnvSampler& classic, const EnvTiles& tiles, int threads,
                   const std::function<void(size_t, size_t)>& progress = {});
  int rounds() const { return rounds_; }
  bool done() const { return done_; }
  const LearnPartial& all() const { return all_; }
  const ZeroedArray<uint64_t>& odd() const { return odd_; }  // sums of the odd rounds only

 private:
  bool close_round(uint64_t end);
  LearnSettings settings_;
  int tiles_;
  int rounds_ = 0;
  bool done_ = false;
  LearnPartial all_;
  ZeroedArray<uint64_t> odd_;
  LearnedDistributions previous_;  // the cells' normalised pooled distributions after the previous round
};

// The distribution change between rounds: the hits-weighted mean over learned cells of the total
// variation between the normalised pooled distributions of now and of `previous` (the previous
// round's, empty at the first: change 1), which is then overwritten with now's.
double learned_change(const LearnPartial& all, LearnedDistributions& previous, const LearnSettings& s, int tiles);

// The summed rounds [0, k) -> neighbour pooling, defensive mix, quantised CDFs, and each learned cell's
// choice of classic (odd: the odd rounds' sums; empty = no classic choice).
LightGrid finish_learning(const LearnPartial& all, const ZeroedArray<uint64_t>& odd, const EnvTiles& tiles,
                          const LearnSettings& settings, LearnStats* stats = nullptr);

// Cells (1 = sample classic) where even a perfect tile distribution would gain less than
// classic_below_gain over classic: sum_t f_t^2 / c_t, f the cell's normalised tile integrand, estimated
// from the independent halves (even and odd rounds) as sum a_t b_t / c_t, which learning noise does not
// inflate. even, odd: pooled weights, cells x tiles; classic: the classic tile distribution.
bool cell_gains_too_little(const double* pooled_even, const double* pooled_odd, const double* classic_distribution,
                           int tiles, double classic_below_gain);  // one cell of choose_classic_cells
std::vector<uint8_t> choose_classic_cells(const std::vector<double>& pooled_even, const std::vector<double>& pooled_odd,
                                          const std::vector<double>& classic_distribution, int cells, int tiles,
                                          double classic_below_gain);

// The light cache from the summed parts of all paths (gi = lightcache).
LightCache finish_light_cache(const LearnPartial& all, const Scene& scene, const Camera& camera, int width, int height,
                              const EnvironmentMap& env, const LearnSettings& settings);
// The frame's cache geometry and fixed point: pure functions of the frame, so every worker agrees.
CacheGeometry cache_geometry(const Scene& scene, const Camera& camera, int width, int height, const LearnSettings& s);
CacheFixedPoint cache_fixed_point(const Scene& scene, const EnvironmentMap& env, const LearnSettings& s);

// All of learning in one process: rounds of learn_partial until LearnRounds stops.
LearnRounds learn_in_rounds(const Scene& scene, const Camera& camera, int width, int height, const EnvironmentMap& env,
                            const ClassicEnvSampler& classic, const EnvTiles& tiles, const LearnSettings& settings,
                            int threads, const std::function<void(size_t, size_t)>& progress = {});

LightGrid learn_light_grid(const Scene& scene, const Camera& camera, int width, int height, const EnvironmentMap& env,
                           const ClassicEnvSampler& classic, const EnvTiles& tiles, const LearnSettings& settings,
                           int threads, LearnStats* stats = nullptr,
                           const std::function<void(size_t, size_t)>& progress = {});

}  // namespace envgrid
