// The learning phase (docs/method/algorithm.md §4): camera paths traced before rendering; at every non-delta path
// vertex an environment sample and its shadow ray (four at the vertices that sample the grid); the
// samples' contributions are added to (cell of the vertex, tile of the sample) in 64-bit fixed point with integer
// atomics, so the learned grid is bit-identical for any thread count or schedule. Then per cell a quantised CDF over
// tiles. Its steps, each in its own header (all included here): learn_settings.h (settings, rounds, fixed point),
// learning_path.h (one path), learn_partial.h (a range of paths), cell_pooling.h, learn_rounds.h (the stopping rule),
// learn_finish.h (the grid) and learn_cache.h (the light cache the paths record).
#pragma once
#include <functional>

#include "common/lightgrid/cell_pooling.h"
#include "common/lightgrid/learn_cache.h"
#include "common/lightgrid/learn_finish.h"
#include "common/lightgrid/learn_partial.h"
#include "common/lightgrid/learn_rounds.h"
#include "common/lightgrid/learn_settings.h"

namespace envgrid {

// All of learning in one call: learn_in_rounds, then finish_learning.
LightGrid learn_light_grid(const Scene& scene, const Camera& camera, int width, int height, const EnvironmentMap& env,
                           const ClassicEnvSampler& classic, const EnvTiles& tiles, const LearnSettings& settings,
                           int threads, LearnStats* stats = nullptr,
                           const std::function<void(size_t, size_t)>& progress = {});

}  // namespace envgrid
