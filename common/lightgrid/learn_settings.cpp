// Learning's settings: their check and the contributions' names (learn_settings.h).
#include "common/lightgrid/learn_settings.h"

#include <stdexcept>

namespace envgrid {

const char* contribution_name(LearnContribution c) {
  switch (c) {
    case LearnContribution::radiance: return "radiance";
    case LearnContribution::cosine: return "cosine";
    default: return "bsdf";
  }
}

LearnContribution parse_contribution(const std::string& name) {
  if (name == "radiance") return LearnContribution::radiance;
  if (name == "cosine") return LearnContribution::cosine;
  if (name == "bsdf") return LearnContribution::bsdf;
  throw std::invalid_argument("learning contribution '" + name + "' is not one of radiance, cosine, bsdf");
}

bool learning_may_stop_early(const LearnSettings& s) { return s.gi == GiMode::brute && s.stop_change > 0; }

void check_learn_settings(const LearnSettings& s, int tile_count) {
  if (s.grid.x <= 0 || s.grid.y <= 0 || s.grid.x > 4096 || s.grid.y > 4096)
    throw std::invalid_argument("grid: " + std::to_string(s.grid.x) + "x" + std::to_string(s.grid.y) +
                                " is out of range");
  if (tile_count <= 0 || size_t(s.grid.cells()) * size_t(tile_count) > (size_t(1) << 28))
    throw std::invalid_argument("grid x tiles: too many cells x tiles (" + std::to_string(s.grid.cells()) + " x " +
                                std::to_string(tile_count) + ")");
  if (!(s.classic_fraction >= 0 && s.classic_fraction <= 1))
    throw std::invalid_argument("learning classic fraction (--learn-classic-fraction) must be in [0, 1], got " +
                                std::to_string(s.classic_fraction));
  if (s.grid_vertex_light_samples < 1 || s.grid_vertex_light_samples > 64)
    throw std::invalid_argument(
        "learning light samples at grid vertices (--learn-light-samples) must be in [1, 64], got " +
        std::to_string(s.grid_vertex_light_samples));
  if (!(s.neighbour_weight >= 0 && s.neighbour_weight <= 1))
    throw std::invalid_argument("neighbour weight must be in [0, 1], got " + std::to_string(s.neighbour_weight));
  if (s.gi == GiMode::lightcache && !(s.cache.sample_size > 0 && s.cache.sample_size <= 1))
    throw std::invalid_argument("light-cache sample size (--lc-sample-size) must be in (0, 1], got " +
                                std::to_string(s.cache.sample_size));
  if (s.gi_auto && s.gi != GiMode::lightcache)
    throw std::invalid_argument("gi auto: the prepass must trace as gi = lightcache's");
  if (!(s.stop_change >= 0 && s.stop_change <= 1))
    throw std::invalid_argument("learning stop change (--learn-stop) must be in [0, 1], got " +
                                std::to_string(s.stop_change));
  if (!(s.classic_below_gain >= 0 && s.classic_below_gain <= 100))
    throw std::invalid_argument("classic-cell gain (--classic-below-gain) must be in [0, 100], got " +
                                std::to_string(s.classic_below_gain));
  if (!(s.defensive_mix >= 0 && s.defensive_mix <= 1))
    throw std::invalid_argument("defensive mix (--learn-mix) must be in [0, 1], got " +
                                std::to_string(s.defensive_mix));
}

}  // namespace envgrid
