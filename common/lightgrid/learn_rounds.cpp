// Learning's rounds and its stopping rule (learn_rounds.h).
#include "common/lightgrid/learn_rounds.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "common/lightgrid/cell_pooling.h"

namespace envgrid {

double learned_change(const LearnPartial& all, LearnedDistributions& previous, const LearnSettings& s, int tiles) {
  const size_t cells = size_t(s.grid.cells()), T = size_t(tiles);
  const bool first = previous.row_of_cell.size() != cells;
  if (first) {
    previous.row_of_cell.assign(cells, -1);
    previous.rows.clear();
  }
  const CellSupport support = support_of(all.values, all.hits, T);
  SparsePooledRow pooled(T);
  double weighted = 0, weight = 0;
  for (int gy = 0; gy < s.grid.y; ++gy)
    for (int gx = 0; gx < s.grid.x; ++gx) {
      const size_t cell = size_t(gy) * s.grid.x + gx;
      if (all.hits[cell] == 0) continue;  // cells that learned nothing stay 0 (pooling adds only to learned cells)
      pooled.pool([&](size_t i) { return all.values[i]; }, all.hits, support, s.grid, T, gx, gy, s.neighbour_weight,
                  s.pool_full_below_hits);
      const double* row = pooled.row();
      double sum = 0;
      for (uint32_t t : pooled.touched()) sum += row[t];
      int32_t& r = previous.row_of_cell[cell];
      if (r < 0) {
        r = int32_t(previous.rows.size() / T);
        previous.rows.resize(previous.rows.size() + T, 0.0);
      }
      // A pooled row's non-zero tiles only grow from round to round (sums and weights are positive), so
      // the tiles it touches now hold every difference from the previous round's distribution.
      double* before = &previous.rows[size_t(r) * T];
      double tv = 0;
      for (uint32_t t : pooled.touched()) {
        const double p = sum > 0 ? row[t] / sum : 0.0;
        tv += std::fabs(p - before[t]);
        before[t] = p;
      }
      weighted += double(all.hits[cell]) * 0.5 * (first ? 2.0 : tv);
      weight += double(all.hits[cell]);
    }
  return weight > 0 ? weighted / weight : 1.0;  // nothing learned yet: no sign of convergence
}

LearnRounds::LearnRounds(const LearnSettings& s, int tile_count) : settings_(s), tiles_(tile_count) {
  check_learn_settings(s, tile_count);
  const size_t cells = size_t(s.grid.cells()), T = size_t(tile_count);
  all_.values = ZeroedArray<uint64_t>(cells * T);
  all_.hits.assign(cells, 0);
  odd_ = ZeroedArray<uint64_t>(cells * T);
  done_ = s.paths == 0;
}

bool LearnRounds::add_round(const LearnPartial& round) {
  if (done_) throw std::logic_error("learning rounds: a round after learning stopped");
  const uint64_t begin = learn_round_begin(settings_.paths, rounds_),
                 end = learn_round_begin(settings_.paths, rounds_ + 1);
  if (round.path_begin != begin || round.path_end != end)
    throw std::invalid_argument("learning round " + std::to_string(rounds_) + " covers paths [" +
                                std::to_string(round.path_begin) + ", " + std::to_string(round.path_end) + "), not [" +
                                std::to_string(begin) + ", " + std::to_string(end) + ")");
  all_.add(round);
  if (rounds_ % 2 == 1)
    for (size_t c = 0; c < round.hits.size(); ++c)
      if (round.hits[c] != 0)
        for (size_t i = c * size_t(tiles_); i < (c + 1) * size_t(tiles_); ++i) odd_[i] += round.values[i];
  return close_round(end);
}

bool LearnRounds::learn_round(const Scene& scene, const Camera& camera, int width, int height,
                              const EnvironmentMap& env, const ClassicEnvSampler& classic, const EnvTiles& tiles,
                              int threads, const std::function<void(size_t, size_t)>& progress) {
  if (done_) throw std::logic_error("learning rounds: a round after learning stopped");
  const uint64_t begin = learn_round_begin(settings_.paths, rounds_),
                 end = learn_round_begin(settings_.paths, rounds_ + 1);
  learn_into({scene, camera, width, height, env, classic, tiles, settings_}, begin, end, threads, progress, all_,
             rounds_ % 2 == 1 ? odd_.data() : nullptr);
  return close_round(end);
}

bool LearnRounds::close_round(uint64_t end) {
  all_.path_begin = 0;
  all_.path_end = end;
  ++rounds_;
  const double change = learned_change(all_, previous_, settings_, tiles_);
  const bool budget_spent = end >= settings_.paths;
  const bool converged =
      learning_may_stop_early(settings_) && rounds_ >= kLearnMinRounds && change < settings_.stop_change;
  done_ = budget_spent || converged;
  if (done_) previous_ = {};
  return done_;
}

LearnRounds learn_in_rounds(const Scene& scene, const Camera& camera, int width, int height, const EnvironmentMap& env,
                            const ClassicEnvSampler& classic, const EnvTiles& tiles, const LearnSettings& s,
                            int threads, const std::function<void(size_t, size_t)>& progress) {
  LearnRounds rounds(s, tiles.count());
  // Progress counts paths of the whole budget; a stop early jumps to the end.
  const uint64_t budget = std::max<uint64_t>(1, s.paths);
  while (!rounds.done()) {
    const int r = rounds.rounds();
    const uint64_t begin = learn_round_begin(s.paths, r), end = learn_round_begin(s.paths, r + 1);
    std::function<void(size_t, size_t)> round_progress;
    if (progress)
      round_progress = [&](size_t done, size_t total) {
        const double f = total ? double(done) / double(total) : 1.0;
        progress(size_t(double(begin) + f * double(end - begin)), size_t(budget));
      };
    rounds.learn_round(scene, camera, width, height, env, classic, tiles, threads, round_progress);
  }
  if (progress) progress(size_t(budget), size_t(budget));
  return rounds;
}

}  // namespace envgrid
