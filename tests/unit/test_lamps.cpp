// KHR_lights_punctual lamps: units, the spot cone, the loader's checks, and the integrator's lamp samples
// against analytic irradiance (a point light over a Lambert plane: I cos(theta) / r^2; a directional
// light: E cos(theta)).
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>

#include "common/farm/frame.h"
#include "common/render/path_tracer.h"
#include "tests/unit/fixtures.h"

namespace envgrid {
namespace {

using json = nlohmann::json;

TEST(Lamps, UnitsAreBlendersImportInStandardMode) {
  // 683 cd: a 4 pi W Blender point lamp, which Cycles renders with 1 W/sr.
  EXPECT_NEAR(make_point_lamp({}, {1, 1, 1}, 683).intensity.x, 1.0f, 1e-6f);
  EXPECT_NEAR(make_point_lamp({}, {0.5f, 1, 1}, 1366).intensity.x, 1.0f, 1e-6f);
  // 683 lux: a 1 W/m^2 sun.
  EXPECT_NEAR(make_directional_lamp({0, -1, 0}, {1, 1, 1}, 683).intensity.y, 1.0f, 1e-6f);
}

TEST(Lamps, SpotConeIsBlendersSmoothstepBand) {
  // Outer 0.5 rad, inner 0.25: blend 1 - 0.25 / 0.5 = 0.5, band (1 - cos 0.5) x 0.5 in the cosine.
  const Lamp spot = make_spot_lamp({0, 0, 0}, {0, 0, -1}, {1, 1, 1}, 683, 0.25f, 0.5f);
  const float cos_outer = std::cos(0.5f), band = (1 - cos_outer) * 0.5f;
  auto at_cos = [&](float c) {
    const float s = std::sqrt(std::max(0.0f, 1 - c * c));
    return spot_attenuation(spot, Vec3(s, 0, -c));
  };
  EXPECT_EQ(at_cos(cos_outer - 1e-4f), 0.0f);                      // outside the cone
  EXPECT_NEAR(at_cos(cos_outer + 0.5f * band), 0.5f, 1e-3f);       // smoothstep(0.5) = 0.5
  EXPECT_NEAR(at_cos(cos_outer + 0.25f * band), 0.15625f, 2e-3f);  // 3 (1/4)^2 - 2 (1/4)^3
  EXPECT_EQ(at_cos(cos_outer + band + 1e-3f), 1.0f);               // past the band: full
  EXPECT_EQ(at_cos(1.0f), 1.0f);
  // inner = outer - epsilon: a (nearly) hard edge.
  const Lamp hard = make_spot_lamp({0, 0, 0}, {0, 0, -1}, {1, 1, 1}, 683, 0.5f - 1e-7f, 0.5f);
  EXPECT_EQ(spot_attenuation(hard, normalize(Vec3(std::tan(0.49f), 0, -1))), 1.0f);
  EXPECT_EQ(spot_attenuation(hard, normalize(Vec3(std::tan(0.51f), 0, -1))), 0.0f);
}

// A Lambert plane y = 0 (albedo 0.5, specular 0), lamps added to its JSON, an optional occluder.
using test::add_lamps;

std::string write_plane(const std::string& dir, const json& lights, const std::vector<json>& lamp_nodes,
                        bool occluder = false) {
  GltfWriter w;
  MaterialDesc m{"lambert", {0.5f, 0.5f, 0.5f}};
  m.specular = 0.0f;
  NodeDesc plane;
  plane.mesh = w.add_mesh(make_quad({-50, 0, 50}, {100, 0, 0}, {0, 0, -100}), w.add_material(m), "plane");
  w.add_node(plane);
  if (occluder) {
    NodeDesc box;
    box.mesh = w.add_mesh(make_box({0.15f, 0.9f, -0.1f}, {0.35f, 1.0f, 0.1f}), 0, "occluder");
    w.add_node(box);
  }
  const std::string path = dir + "/plane.gltf";
  w.write(path);
  add_lamps(path, lights, lamp_nodes);
  return path;
}
// Radiance leaving the plane at (x, 0, z) towards a camera straight above, direct light only, averaged
// over `samples` paths (a black map: the lamps are the only light).
double radiance_at(const Scene& scene, float x, float z, int samples = 1) {
  const EnvironmentMap black = test::constant_map(Vec3(0));
  ClassicEnvSampler classic(black);
  PathSettings settings;
  settings.max_depth = 0;
  RayCounters counters;
  double sum = 0;
  for (int s = 0; s < samples; ++s) {
    PixelRng rng(7, 0, 0, uint32_t(s));
    sum += trace_path(scene, black, classic, settings, Vec3(x, 5, z), Vec3(0, -1, 0), rng, counters).x;
  }
  return sum / samples;
}

const json kPointNode = {{"translation", {0.3, 2.0, -0.4}}, {"extensions", {{"KHR_lights_punctual", {{"light", 0}}}}}};

TEST(Lamps, PointLightOverALambertPlaneGivesIcosThetaOverR2) {
  const auto dir = test::temp_dir("lamp_point").string();
  auto scene = load_gltf_scene(write_plane(dir, {{{"type", "point"}, {"intensity", 250.0}}}, {kPointNode}));
  ASSERT_EQ(scene->lamps.lamps().size(), 1u);
  const double intensity = 250.0 / 683.0, albedo = 0.5;
  for (auto [x, z] : {std::pair{0.3f, -0.4f}, {0.0f, 0.0f}, {2.0f, 1.0f}, {-3.0f, 4.0f}}) {
    const double dx = 0.3 - x, dz = -0.4 - z, r2 = dx * dx + 4.0 + dz * dz, cos_theta = 2.0 / std::sqrt(r2);
    const double expected = albedo / kPi * intensity * cos_theta / r2;
    EXPECT_NEAR(radiance_at(*scene, x, z), expected, 2e-4 * expected) << x << ", " << z;
  }
}

TEST(Lamps, DirectionalLightGivesEcosTheta) {
  const auto dir = test::temp_dir("lamp_sun").string();
  // The node's -Z rotated 30 degrees about X from straight down: rotation (sin(-60 deg / 2)...) turns
  // -Z (0, 0, -1) to (0, -sin 60, -cos 60) ... built here as the quaternion of a -60 degree turn about X,
  // which takes -Z to (0, -0.866, -0.5): 60 degrees from the horizon, 30 from the plane's normal.
  const double a = -kPi / 3;
  const json node = {{"rotation", {std::sin(a / 2), 0.0, 0.0, std::cos(a / 2)}},
                     {"extensions", {{"KHR_lights_punctual", {{"light", 0}}}}}};
  auto scene = load_gltf_scene(write_plane(dir, {{{"type", "directional"}, {"intensity", 1000.0}}}, {node}));
  const Lamp& sun = scene->lamps.lamps()[0];
  EXPECT_NEAR(sun.direction.y, -std::sqrt(3.0f) / 2, 1e-5f);
  const double expected = 0.5 / kPi * (1000.0 / 683.0) * std::cos(kPi / 6);
  EXPECT_NEAR(radiance_at(*scene, 1.0f, 2.0f), expected, 2e-4 * expected);
  EXPECT_NEAR(radiance_at(*scene, -7.0f, 3.0f), expected, 2e-4 * expected);
}

TEST(Lamps, SpotConeOnThePlaneAndShadows) {
  const auto dir = test::temp_dir("lamp_spot").string();
  // Straight down from (0, 2, 0): the node's -Z turned to -Y (a -90 degree turn about X... +90: -Z -> -Y).
  const double a = kPi / 2;
  const json node = {{"translation", {0.0, 2.0, 0.0}},
                     {"rotation", {-std::sin(a / 2), 0.0, 0.0, std::cos(a / 2)}},
                     {"extensions", {{"KHR_lights_punctual", {{"light", 0}}}}}};
  const json spot = {
      {{"type", "spot"}, {"intensity", 500.0}, {"spot", {{"innerConeAngle", 0.2}, {"outerConeAngle", 0.4}}}}};
  auto scene = load_gltf_scene(write_plane(dir, spot, {node}));
  ASSERT_NEAR(scene->lamps.lamps()[0].direction.y, -1.0f, 1e-6f);
  const Lamp& lamp = scene->lamps.lamps()[0];
  for (float x : {0.0f, 0.5f, 2 * std::tan(0.35f), 2 * std::tan(0.39f), 2 * std::tan(0.45f)}) {
    const double r2 = x * x + 4.0, cos_theta = 2.0 / std::sqrt(r2);
    const double atten = spot_attenuation(lamp, normalize(Vec3(x, -2, 0)));
    const double expected = 0.5 / kPi * (500.0 / 683.0) * atten * cos_theta / r2;
    EXPECT_NEAR(radiance_at(*scene, x, 0.0f), expected, 2e-4 * expected + 1e-9) << x;
  }
  EXPECT_EQ(radiance_at(*scene, 2 * std::tan(0.45f), 0.0f), 0.0);  // outside the outer cone
  // An occluder between the lamp and (0.5, 0, 0), off the camera's vertical ray: that point's shadow is
  // black (hard, a point lamp); its mirror image (-0.5, 0, 0) is lit as before.
  auto shadowed = load_gltf_scene(write_plane(dir, spot, {node}, true));
  EXPECT_EQ(radiance_at(*shadowed, 0.5f, 0.0f), 0.0);
  EXPECT_EQ(radiance_at(*shadowed, -0.5f, 0.0f), radiance_at(*scene, -0.5f, 0.0f));
}

TEST(Lamps, SeveralLampsArePickedByPowerWithoutBias) {
  const auto dir = test::temp_dir("lamp_two").string();
  const json lights = {{{"type", "point"}, {"intensity", 300.0}},
                       {{"type", "point"}, {"intensity", 50.0}, {"color", {1.0, 0.5, 0.25}}}};
  const std::vector<json> nodes = {
      kPointNode, {{"translation", {-1.0, 1.0, 0.5}}, {"extensions", {{"KHR_lights_punctual", {{"light", 1}}}}}}};
  auto scene = load_gltf_scene(write_plane(dir, lights, nodes));
  const auto& lamps = scene->lamps;
  ASSERT_EQ(lamps.lamps().size(), 2u);
  EXPECT_NEAR(lamps.pick_probability(0) + lamps.pick_probability(1), 1.0f, 1e-6f);
  EXPECT_GT(lamps.pick_probability(0), lamps.pick_probability(1));
  // Each lamp's term alone, then the one-lamp estimator's mean over many paths against their sum,
  // within 5 standard deviations of that two-valued estimator.
  const float x = 0.2f, z = 0.1f;
  double term[2];
  for (int i = 0; i < 2; ++i) {
    const Lamp& l = lamps.lamps()[i];
    const Vec3 d = l.position - Vec3(x, 0, z);
    const double r2 = dot(d, d), cos_theta = d.y / std::sqrt(r2);
    term[i] = 0.5 / kPi * l.intensity.x * cos_theta / r2;
  }
  const double p0 = lamps.pick_probability(0), mean = term[0] + term[1];
  const double variance = p0 * std::pow(term[0] / p0, 2) + (1 - p0) * std::pow(term[1] / (1 - p0), 2) - mean * mean;
  const int n = 20000;
  EXPECT_NEAR(radiance_at(*scene, x, z, n), mean, 5 * std::sqrt(variance / n));
}

TEST(Lamps, BadLightsAreRefusedByPath) {
  const auto dir = test::temp_dir("lamp_bad").string();
  auto error_of = [&](const json& lights, const json& node) {
    try {
      load_gltf_scene(write_plane(dir, lights, {node}));
    } catch (const std::exception& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  std::string e = error_of({{{"type", "point"}, {"intensity", -1.0}}}, kPointNode);
  EXPECT_NE(e.find("lights[0].intensity = -1.000000 must be finite and non-negative"), std::string::npos) << e;
  e = error_of({{{"type", "area"}}}, kPointNode);
  EXPECT_NE(e.find("lights[0].type = 'area' is not point, spot or directional"), std::string::npos) << e;
  e = error_of({{{"type", "spot"}, {"spot", {{"innerConeAngle", 0.5}, {"outerConeAngle", 0.4}}}}}, kPointNode);
  EXPECT_NE(e.find("spot.innerConeAngle = 0.500000 is not in [0, outerConeAngle)"), std::string::npos) << e;
  json far = kPointNode;
  far["extensions"]["KHR_lights_punctual"]["light"] = 3;
  e = error_of({{{"type", "point"}}}, far);
  EXPECT_NE(e.find("extensions.KHR_lights_punctual.light = 3.000000 is not one of the file's 1 lights"),
            std::string::npos)
      << e;
  e = error_of({{{"type", "point"}, {"color", {1.0, 1.0}}}}, kPointNode);
  EXPECT_NE(e.find("lights[0].color must have 3 components"), std::string::npos) << e;
}

TEST(Lamps, AFrameWithLampsRenders) {
  const auto dir = test::temp_dir("lamp_frame").string();
  const std::string scene = write_plane(dir, {{{"type", "point"}, {"intensity", 400.0}}}, {kPointNode});
  write_env_exr(dir + "/black.exr", 8, 4, std::vector<Vec3>(32, Vec3(0)));
  FrameParams p;
  p.width = 24;
  p.height = 16;
  p.spp = 2;
  p.sampler = "classic";
  p.look_from = Vec3(0, 3, 3);
  p.look_at = Vec3(0, 0, 0);
  LoadedFrame f = LoadedFrame::load(scene, dir + "/black.exr", p);
  const Image img = test::checked_render_frame(f.job(), 8, 2);
  double sum = 0;
  for (float v : img.rgba) sum += v;
  EXPECT_GT(sum, 0.0);  // lit by the lamp alone
}

// A closed room lit only by lamps (a point lamp and a spot, a black map): everything past the first hit
// is lamp light bounced off the walls, which the light cache answers from bounce 1 on. Its image mean
// must stay within four standard errors of brute force plus 3 % for the cache's blur (the bound of
// LightCache.NoLeakThroughAWallThinnerThanACell); a cache that left the lamps out of its records would
// miss the whole indirect part (about half of this image) and fail.
TEST(Lamps, TheLightCacheCarriesLampLight) {
  const auto dir = test::temp_dir("lamp_cache").string();
  GltfWriter w;
  MaterialDesc m{"walls", {0.7f, 0.65f, 0.6f}};
  m.specular = 0.0f;
  m.roughness = 1;
  w.add_node(
      {.name = "room", .mesh = w.add_mesh(make_box({-2, 0, -2.5f}, {2, 3, 2.5f}, true), w.add_material(m), "room")});
  MaterialDesc b{"block", {0.2f, 0.4f, 0.7f}};
  b.specular = 0.0f;
  b.roughness = 1;
  w.add_node({.name = "block",
              .mesh = w.add_mesh(make_box({-0.6f, 0, -1.2f}, {0.4f, 1.1f, -0.2f}), w.add_material(b), "block")});
  w.add_camera_node(w.add_camera(1.1f), {1.5f, 2.2f, 2.2f}, {-0.3f, 0.5f, -0.8f});
  const std::string scene = dir + "/room.gltf";
  w.write(scene);
  add_lamps(scene,
            {{{"type", "point"}, {"intensity", 150.0}},
             {{"type", "spot"}, {"intensity", 400.0}, {"spot", {{"innerConeAngle", 0.3}, {"outerConeAngle", 0.6}}}}},
            {{{"translation", {0.5, 2.6, 0.8}}, {"extensions", {{"KHR_lights_punctual", {{"light", 0}}}}}},
             {{"translation", {-1.0, 2.8, -0.7}},
              {"rotation", {-0.70710678, 0.0, 0.0, 0.70710678}},  // -Z turned to -Y: straight down
              {"extensions", {{"KHR_lights_punctual", {{"light", 1}}}}}}});
  write_env_exr(dir + "/black.exr", 8, 4, std::vector<Vec3>(32, Vec3(0)));
  FrameParams p;
  p.width = 32;
  p.height = 24;
  p.spp = 64;
  p.max_depth = 4;
  p.sampler = "classic";
  p.learn_paths = 60000;
  double mean[2], standard_error[2];
  uint64_t hits = 0, samples = 0;
  for (int k = 0; k < 2; ++k) {
    p.gi = k == 0 ? "brute" : "lightcache";
    LoadedFrame f = LoadedFrame::load(scene, dir + "/black.exr", p);
    if (f.needs_prepass()) f.learn(2);
    Image img[2];
    for (int s = 0; s < 2; ++s) {
      RenderJob job = f.job();
      job.seed = 7 + s;
      FrameStats st;
      img[s] = render_frame(job, 8, 2, &st);
      test::check_no_nan(img[s]);
      if (k == 1) hits += st.cache_hits, samples += st.samples;
    }
    // The image mean of the two seeds, its standard error from their per-pixel difference.
    double sum = 0, diff2 = 0;
    const size_t n = size_t(p.width) * p.height;
    for (size_t i = 0; i < n; ++i)
      for (int c = 0; c < 3; ++c) {
        const double u = img[0].rgba[4 * i + c], v = img[1].rgba[4 * i + c];
        sum += (u + v) / 2;
        diff2 += (u - v) * (u - v) / 4;
      }
    mean[k] = sum / (3.0 * n);
    standard_error[k] = std::sqrt(diff2) / (3.0 * n);
  }
  EXPECT_GT(hits, samples / 2) << "the cache must answer most paths";
  const double bound =
      4 * std::sqrt(standard_error[0] * standard_error[0] + standard_error[1] * standard_error[1]) + 0.03 * mean[0];
  EXPECT_NEAR(mean[1], mean[0], bound) << "brute force " << mean[0] << ", light cache " << mean[1];
}

}  // namespace
}  // namespace envgrid
