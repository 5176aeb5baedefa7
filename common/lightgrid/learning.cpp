#include "common/lightgrid/learning.h"

namespace envgrid {

LightGrid learn_light_grid(const Scene& scene, const Camera& camera, int width, int height, const EnvironmentMap& env,
                           const ClassicEnvSampler& classic, const EnvTiles& tiles, const LearnSettings& s, int threads,
                           LearnStats* stats, const std::function<void(size_t, size_t)>& progress) {
  const LearnRounds rounds = learn_in_rounds(scene, camera, width, height, env, classic, tiles, s, threads, progress);
  return finish_learning(rounds.all(), rounds.odd(), tiles, s, stats);
}

}  // namespace envgrid
