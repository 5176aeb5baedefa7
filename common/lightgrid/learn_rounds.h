// Learning's rounds and its stopping rule: rounds of paths in order, each compared with the one before
// by the cells' pooled distributions, until they settle or the budget is spent.
#pragma once
#include <cstddef>
#include <cstdint>
#include <functional>
#include <vector>

#include "common/lightgrid/learn_partial.h"

namespace envgrid {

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

// All of learning in one process: rounds of learn_partial until LearnRounds stops.
LearnRounds learn_in_rounds(const Scene& scene, const Camera& camera, int width, int height, const EnvironmentMap& env,
                            const ClassicEnvSampler& classic, const EnvTiles& tiles, const LearnSettings& settings,
                            int threads, const std::function<void(size_t, size_t)>& progress = {});

}  // namespace envgrid
