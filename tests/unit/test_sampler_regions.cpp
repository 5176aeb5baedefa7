// Issue 22's "never lose a region": in the window rooms where a cell's points disagree about what they
// see (a glossy floor under the sun through the window; a matte floor whose sun patch has sharp shadow
// edges, so cells straddle the boundary), the adaptive sampler's worst blocks are no worse than the
// classic sampler's, over three seeds, against a reference rendered here. Direct light (max depth 0):
// the camera hit's light sample is what the grid changes, and with bounces the worst blocks of both
// samplers are single fireflies of the sun patch's reflection (depth 1: a 2-standard-error band of
// 0.04x-13x over three seeds, no test at all). And learning's several light
// samples at the grid's vertices (LearnSettings::grid_vertex_light_samples) estimate what one does.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "common/image/image_error.h"
#include "common/lightgrid/adaptive_light.h"
#include "common/lightgrid/learn_rounds.h"
#include "common/scene/demo_scene.h"
#include "tests/unit/fixtures.h"
#include "tests/unit/stats.h"

using namespace envgrid;
using namespace envgrid::test;

namespace {

constexpr int kW = 64, kH = 48, kBlock = 8, kSpp = 64, kRefSpp = 1024, kSeeds = 3;

struct WindowRoomFixture {
  std::filesystem::path dir;
  std::unique_ptr<Scene> scene;
  std::unique_ptr<EnvironmentMap> env;
  std::unique_ptr<ClassicEnvSampler> classic;
  WindowRoomFixture(const std::string& test, WindowRoom room) {
    dir = temp_dir(test);
    room.map_width = 256;
    scene = load_gltf_scene(write_window_room(dir.string(), room));
    env = std::make_unique<EnvironmentMap>(EnvironmentMap::load((dir / "sky.exr").string()));
    classic = std::make_unique<ClassicEnvSampler>(*env);
  }
  RenderJob job(int spp, int depth, uint64_t seed) const {
    return frame_job(*scene, scene->cameras[0], *env, *classic, kW, kH, spp, depth, seed);
  }
  LearnSettings settings(int depth) const {
    LearnSettings ls;
    ls.paths = default_learn_paths(kW, kH, kSpp);
    ls.max_depth = depth;
    ls.seed = 5;
    return ls;
  }
};

// Each image's worst blocks: the mean relMSE of its worst 5 % (against the two-half reference, its
// noise subtracted). A few blocks rather than one, so that one firefly does not decide.
double worst_block(const Image& image, const Image& ref_a, const Image& ref_b, const Image& ref_mean) {
  const ErrorReference ref{&ref_mean, &ref_a, &ref_b};
  const BlockErrors b = block_rel_mse(pixel_rel_mse(image, ref), kW, kH, kBlock);
  return worst_blocks(b.error, 0.05).mean;
}

struct WorstBlocks {
  std::vector<double> classic, adaptive;
};

// The worst block of each seed's classic and adaptive image, both samplers on the same random numbers.
WorstBlocks worst_blocks_over_seeds(const WindowRoomFixture& f, const AdaptiveLight& light, int depth) {
  const Image ref_a = checked_render_frame(f.job(kRefSpp, depth, 1001), 16, 2);
  const Image ref_b = checked_render_frame(f.job(kRefSpp, depth, 1002), 16, 2);
  Image ref_mean = ref_a;
  for (size_t i = 0; i < ref_mean.rgba.size(); ++i) ref_mean.rgba[i] = 0.5f * (ref_a.rgba[i] + ref_b.rgba[i]);
  WorstBlocks w;
  for (int seed = 1; seed <= kSeeds; ++seed) {
    RenderJob j = f.job(kSpp, depth, uint64_t(seed));
    j.adaptive = light.sampler.get();
    w.classic.push_back(worst_block(checked_render_frame(j, 16, 2), ref_a, ref_b, ref_mean));
    j.sampler = SamplerKind::adaptive;
    w.adaptive.push_back(worst_block(checked_render_frame(j, 16, 2), ref_a, ref_b, ref_mean));
  }
  return w;
}

// Adaptive's worst block against classic's, seed by seed on the same random numbers, as the geometric
// mean of the seeds' ratios, with the standard error of its logarithm from their spread: a worst block
// is decided by a few fireflies, so the ratio is heavy-tailed and its logarithm is not.
struct Ratio {
  double value, log_standard_error;
  double upper() const { return value * std::exp(2 * log_standard_error); }
  double lower() const { return value * std::exp(-2 * log_standard_error); }
};
Ratio worst_block_ratio(const WorstBlocks& w) {
  std::vector<double> logs;
  for (size_t s = 0; s < w.classic.size(); ++s) logs.push_back(std::log(w.adaptive[s] / w.classic[s]));
  const auto m = mean_of(logs);
  return {std::exp(m.mean), m.standard_error};
}

std::string describe(const WorstBlocks& w) {
  std::string out;
  for (size_t s = 0; s < w.classic.size(); ++s)
    out +=
        " seed " + std::to_string(s + 1) + ": " + std::to_string(w.adaptive[s]) + " / " + std::to_string(w.classic[s]);
  return out;
}

void expect_no_region_lost(const std::string& name, WindowRoom room, int depth) {
  WindowRoomFixture f(name, room);
  const LearnSettings ls = f.settings(depth);
  const auto light =
      AdaptiveLight::learn(*f.scene, f.scene->cameras[0], kW, kH, *f.env, *f.classic, std::string(64, '0'), ls, 2);
  const WorstBlocks good = worst_blocks_over_seeds(f, light, depth);
  const Ratio r = worst_block_ratio(good);
  EXPECT_LT(r.lower(), 1.0) << name << " depth " << depth << ": adaptive's worst block " << r.value
                            << "x classic's (2 standard errors: " << r.lower() << "-" << r.upper()
                            << "); adaptive / classic" << describe(good);

  // Power: a grid that gives the light its points see almost no weight loses that region, and the
  // same bound sees it. Learned from a handful of paths with no defensive share, most tiles a cell's
  // points see have weight 0 and only BSDF sampling finds them.
  LearnSettings starved = ls;
  starved.paths = 600;
  starved.grid_vertex_light_samples = 1;
  starved.defensive_mix = 0;
  starved.neighbour_weight = 0;
  starved.classic_below_gain = 0;
  starved.stop_change = 0;
  const auto bad_light =
      AdaptiveLight::learn(*f.scene, f.scene->cameras[0], kW, kH, *f.env, *f.classic, std::string(64, '0'), starved, 2);
  const WorstBlocks bad = worst_blocks_over_seeds(f, bad_light, depth);
  const Ratio b = worst_block_ratio(bad);
  EXPECT_GT(b.lower(), 1.0) << name << " depth " << depth << ": the bound cannot see a starved grid (" << b.value
                            << "x, 2 standard errors " << b.lower() << "-" << b.upper() << "); adaptive / classic"
                            << describe(bad);
  std::printf("%s depth %d: worst block adaptive / classic %.3f (%.3f-%.3f), starved grid %.3f (%.3f-%.3f)\n",
              name.c_str(), depth, r.value, r.lower(), r.upper(), b.value, b.lower(), b.upper());
}

}  // namespace

TEST(SamplerRegions, GlossyFloorUnderTheSunLosesNoRegion) {
  expect_no_region_lost("regions_glossy", WindowRoom{.name = "glossy_floor", .floor_roughness = 0.15f}, 0);
}

TEST(SamplerRegions, SunShadowBoundaryLosesNoRegion) {
  expect_no_region_lost("regions_matte", WindowRoom{.name = "matte_floor", .floor_roughness = 1.0f}, 0);
}

// Learning with several light samples at the grid's vertices estimates the same (cell, tile) integrals
// as with one: the learned totals over independent runs agree within their noise, and the extra samples
// add lit samples.
TEST(Learning, SeveralLightSamplesAtGridVerticesEstimateTheSameLight) {
  // The room under a uniform sky: no sun, whose rare cosine-drawn hits would make the totals heavy-tailed.
  WindowRoomFixture f("learn_light_samples", WindowRoom{.name = "matte_floor", .floor_roughness = 1.0f});
  f.env = std::make_unique<EnvironmentMap>(constant_map(Vec3(1.0f), 64, 32));
  f.classic = std::make_unique<ClassicEnvSampler>(*f.env);
  const EnvTiles tiles(*f.env, 32, 16);
  constexpr int kRuns = 16;
  auto learn = [&](int light_samples, std::vector<double>& totals) {
    uint64_t hits = 0;
    for (int run = 0; run < kRuns; ++run) {
      LearnSettings ls = f.settings(2);
      ls.paths = 16384;
      ls.seed = uint64_t(100 * light_samples + run);
      ls.stop_change = 0;
      ls.grid_vertex_light_samples = light_samples;
      const LearnRounds rounds =
          learn_in_rounds(*f.scene, f.scene->cameras[0], kW, kH, *f.env, *f.classic, tiles, ls, 2);
      double total = 0;
      for (size_t i = 0; i < rounds.all().values.size(); ++i) total += double(rounds.all().values[i]);
      totals.push_back(total);
      for (size_t c = 0; c < rounds.all().hits.size(); ++c) hits += rounds.all().hits[c];
    }
    return hits;
  };
  std::vector<double> one, four;
  const uint64_t hits_one = learn(1, one), hits_four = learn(4, four);
  const auto m1 = mean_of(one), m4 = mean_of(four);
  const double se = std::sqrt(m1.standard_error * m1.standard_error + m4.standard_error * m4.standard_error);
  EXPECT_LT(std::abs(m4.mean - m1.mean), 4.5 * se)
      << "learned light with 4 samples " << m4.mean << ", with 1 " << m1.mean << " (standard error " << se << ")";
  // Power: the comparison resolves a few percent (a weight that ignored the count would be off 2-4x).
  EXPECT_LT(se, 0.03 * m1.mean);
  EXPECT_GT(double(hits_four), 1.5 * double(hits_one)) << "the extra samples add lit samples";
}
