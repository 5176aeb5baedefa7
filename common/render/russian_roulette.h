// Russian roulette, the one rule of the render's paths and the learning prepass's: both include this,
// so a change to when or how paths end reaches both (learning's grid must see the paths rendering traces).
#pragma once
#include <algorithm>

namespace envgrid {

// Bounces before roulette starts: PathSettings' and LearnSettings' default, one value so that learning
// paths end where render paths do (changing it changes every image and every learned grid).
constexpr int kRussianRouletteFrom = 3;

// After `bounces` bounces, from more than `from` on, a path survives with probability
// min(1, max_throughput); rr is the bounce's uniform draw, drawn whether or not roulette applies so
// that later dimensions do not shift. False: the path ends. Otherwise `survive` is what the
// survivor's weights are divided by (1 before roulette starts: callers leave that division out).
inline bool survives_roulette(int bounces, int from, float rr, float max_throughput, float& survive) {
  survive = 1.0f;
  if (bounces <= from) return true;
  survive = std::min(1.0f, max_throughput);
  return rr < survive;
}

}  // namespace envgrid
