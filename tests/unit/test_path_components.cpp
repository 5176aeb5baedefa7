// The path split by where its light comes from (PathComponents: the bench's diagnosis), and the rule it
// showed: vertices after the first bounce sample classic (AdaptiveEnvSampler::kGridLastVertex), so their
// light is the classic sampler's to the bit while the camera hit and the first bounce use the grid.
#include <gtest/gtest.h>

#include <cstring>

#include "common/lightgrid/adaptive_light.h"
#include "common/scene/demo_scene.h"
#include "tests/unit/fixtures.h"

using namespace envgrid;
using namespace envgrid::test;

namespace {

struct Room {
  std::filesystem::path dir;
  std::unique_ptr<Scene> scene;
  std::unique_ptr<EnvironmentMap> env;
  std::unique_ptr<ClassicEnvSampler> classic;
  explicit Room(const std::string& name) {
    dir = temp_dir(name);
    scene = load_gltf_scene(write_window_room(dir.string(), WindowRoom{.map_width = 256}));
    env = std::make_unique<EnvironmentMap>(EnvironmentMap::load((dir / "sky.exr").string()));
    classic = std::make_unique<ClassicEnvSampler>(*env);
  }
};

bool same_bits(const Image& a, const Image& b) {
  return a.rgba.size() == b.rgba.size() && std::memcmp(a.rgba.data(), b.rgba.data(), a.rgba.size() * 4) == 0;
}

}  // namespace

// The three parts add up to the image, and each is what it says: a direct-only render (max depth 0) is
// part 0 alone.
TEST(PathComponents, SumToTheImageAndDirectLightIsTheFirst) {
  Room room("components");
  RenderJob j = frame_job(*room.scene, room.scene->cameras[0], *room.env, *room.classic, 20, 15, 4, 3, 9);
  const Image full = checked_render_frame(j, 16, 2);
  const auto parts = render_frame_components(j, 2);
  double diff = 0, total = 0;
  for (size_t i = 0; i < full.rgba.size(); i += 4)
    for (int c = 0; c < 3; ++c) {
      const double sum = double(parts[0].rgba[i + c]) + parts[1].rgba[i + c] + parts[2].rgba[i + c];
      diff = std::max(diff, std::abs(sum - full.rgba[i + c]));
      total += full.rgba[i + c];
    }
  EXPECT_LT(diff, 1e-4 * std::max(1.0, total / double(full.rgba.size())));
  double through_surfaces[2] = {0, 0};
  for (size_t i = 0; i < full.rgba.size(); ++i) {
    through_surfaces[0] += parts[1].rgba[i];
    through_surfaces[1] += parts[2].rgba[i];
  }
  EXPECT_GT(through_surfaces[0], 0.0) << "the room's walls light each other";
  EXPECT_GT(through_surfaces[1], 0.0) << "and through two surfaces too";
  j.path.max_depth = 0;
  const Image direct = checked_render_frame(j, 16, 2);
  const auto direct_parts = render_frame_components(j, 2);
  for (size_t i = 0; i < direct.rgba.size(); i += 4)
    for (int c = 0; c < 3; ++c) {
      EXPECT_NEAR(direct_parts[0].rgba[i + c], direct.rgba[i + c], 1e-5f * (1 + direct.rgba[i + c]));
      EXPECT_EQ(direct_parts[1].rgba[i + c] + direct_parts[2].rgba[i + c], 0.0f);
    }
}

// With the same seed both samplers trace the same path vertices (every vertex draws the same
// dimensions); the grid changes the light of the camera hit and of the first bounce only. Past them the
// classic sampler answers, so that part of the image is the classic render's bit for bit, with the
// brute force and with the light cache.
TEST(AdaptiveSampler, VerticesPastTheFirstBounceSampleClassic) {
  Room room("grid_vertices");
  const int W = 24, H = 18, depth = 4;
  for (GiMode gi : {GiMode::brute, GiMode::lightcache}) {
    LearnSettings ls;
    ls.paths = 20000;
    ls.max_depth = depth;
    ls.grid = {20, 10};
    ls.gi = gi;
    auto light = AdaptiveLight::learn(*room.scene, room.scene->cameras[0], W, H, *room.env, *room.classic,
                                      std::string(64, '0'), ls, 2);
    RenderJob j = frame_job(*room.scene, room.scene->cameras[0], *room.env, *room.classic, W, H, 8, depth, 4);
    j.path.cache = light.cache.get();
    j.adaptive = light.sampler.get();
    const auto classic = render_frame_components(j, 2);
    j.sampler = SamplerKind::adaptive;
    const auto adaptive = render_frame_components(j, 2);
    const char* name = gi == GiMode::brute ? "brute" : "lightcache";
    EXPECT_FALSE(same_bits(classic[0], adaptive[0])) << name << ": the camera hit samples the grid";
    EXPECT_FALSE(same_bits(classic[1], adaptive[1])) << name << ": so does the first bounce";
    EXPECT_TRUE(same_bits(classic[2], adaptive[2])) << name << ": deeper vertices sample classic";
  }
}
