// Whole-pipeline properties: white furnace, determinism across threads and buckets, orientation of the
// environment as docs/method/algorithm.md §1 predicts, robustness to bad texels.
#include <gtest/gtest.h>

#include <cstring>

#include "common/scene/demo_scene.h"
#include "common/util/log.h"
#include "tests/unit/fixtures.h"
#include "tests/unit/stats.h"

using namespace envgrid;
using namespace envgrid::test;

namespace {

std::unique_ptr<Scene> furnace_sphere_scene(const std::string& dir, float albedo) {
  GltfWriter w;
  int m =
      w.add_material({.name = "white", .base_color = Vec3(albedo), .metallic = 0, .roughness = 1, .specular = 0.0f});
  int mesh = w.add_mesh(make_sphere({0, 0, 0}, 1.0f, 48, 96), m, "sphere");
  w.add_node({.name = "sphere", .mesh = mesh});
  int cam = w.add_camera(0.7f);
  w.add_camera_node(cam, {0, 0, 4}, {0, 0, 0});
  std::string path = temp_dir(dir) / "furnace.gltf";
  w.write(path);
  return load_gltf_scene(path);
}

}  // namespace

TEST(Render, WhiteFurnaceDiffuseSphereRendersOneAtEveryDepth) {
  auto scene = furnace_sphere_scene("furnace", 1.0f);
  auto env = constant_map(Vec3(1));
  for (int depth : {0, 1, 2, 8}) {
    Image img = render(*scene, scene->cameras[0], env, 32, 32, 16, depth);
    std::vector<double> values;
    for (size_t i = 0; i < img.rgba.size(); i += 4) values.push_back(img.rgba[i + 1]);
    auto m = mean_of(values);
    // Every path's expectation is exactly 1 (a convex albedo-1 Lambert sphere in a unit furnace).
    EXPECT_NEAR(m.mean, 1.0, 4 * m.standard_error + 1e-6) << "depth " << depth << " se " << m.standard_error;
    EXPECT_LT(m.standard_error, 0.01);
  }
}

TEST(Render, FurnaceDetectsAnEnergyError) {
  // The same measurement with albedo 0.8 must not pass as 1: the test above can fail.
  auto scene = furnace_sphere_scene("furnace08", 0.8f);
  auto env = constant_map(Vec3(1));
  Image img = render(*scene, scene->cameras[0], env, 32, 32, 16, 1);
  std::vector<double> sphere;
  for (int y = 12; y < 20; ++y)
    for (int x = 12; x < 20; ++x) sphere.push_back(img.pixel(x, y)[0]);
  auto m = mean_of(sphere);
  EXPECT_NEAR(m.mean, 0.8, 4 * m.standard_error + 1e-6);
  EXPECT_GT(std::abs(m.mean - 1.0), 10 * m.standard_error);
}

TEST(Render, BitIdenticalForThreadCountsAndBucketSizes) {
  auto dir = temp_dir("determinism");
  std::string gltf = write_demo_scene(dir.string());
  auto scene = load_gltf_scene(gltf);
  auto env = EnvironmentMap::load((dir / "sky.exr").string());
  Image a = render(*scene, scene->cameras[0], env, 40, 30, 4, 3, 7, 16, 1);
  Image b = render(*scene, scene->cameras[0], env, 40, 30, 4, 3, 7, 16, 2);
  Image c = render(*scene, scene->cameras[0], env, 40, 30, 4, 3, 7, 7, 2);
  ASSERT_EQ(a.rgba.size(), b.rgba.size());
  EXPECT_EQ(0, std::memcmp(a.rgba.data(), b.rgba.data(), a.rgba.size() * sizeof(float))) << "1 vs 2 threads";
  EXPECT_EQ(0, std::memcmp(a.rgba.data(), c.rgba.data(), a.rgba.size() * sizeof(float))) << "bucket 16 vs 7";
  Image d = render(*scene, scene->cameras[0], env, 40, 30, 4, 3, 8, 16, 2);
  EXPECT_NE(0, std::memcmp(a.rgba.data(), d.rgba.data(), a.rgba.size() * sizeof(float))) << "seed must matter";
}

TEST(Render, BucketsAssembleToTheFrame) {
  auto dir = temp_dir("buckets");
  std::string gltf = write_demo_scene(dir.string());
  auto scene = load_gltf_scene(gltf);
  auto env = EnvironmentMap::load((dir / "sky.exr").string());
  ClassicEnvSampler classic(env);
  RenderJob job;
  job.scene = scene.get();
  job.camera = scene->cameras[0];
  job.env = &env;
  job.classic = &classic;
  job.width = 24;
  job.height = 18;
  job.spp = 2;
  Image frame = checked_render_frame(job, 8, 2);
  // A worker rendering one odd rectangle gets exactly the frame's pixels there.
  PixelRect r{5, 3, 17, 11};
  auto px = render_bucket(job, r);
  for (int y = r.y0; y < r.y1; ++y)
    ASSERT_EQ(0,
              std::memcmp(&px[size_t(y - r.y0) * r.width() * 4], frame.pixel(r.x0, y), r.width() * 4 * sizeof(float)));
}

// Six 90-degree cameras along +-X, +-Y, +-Z see markers painted where docs/method/algorithm.md §1 puts them.
TEST(Render, EnvironmentOrientationMatchesTheConvention) {
  const int W = 256, H = 128;
  struct Marker {
    Vec3 dir;
    Vec3 colour;
  };
  // Markers on the axes and one off-axis marker per camera, to catch mirror images.
  std::vector<Marker> markers = {
      {{1, 0, 0}, {1, 0, 0}},
      {{-1, 0, 0}, {0, 1, 0}},
      {{0, 1, 0}, {0, 0, 1}},
      {{0, -1, 0}, {1, 1, 0}},
      {{0, 0, 1}, {1, 0, 1}},
      {{0, 0, -1}, {0, 1, 1}},
      {normalize(Vec3(0.5f, 0, -1)), {0.5f, 0.25f, 0}},  // right of the -Z camera
  };
  auto texel_for = [&](Vec3 d, double rotation_deg) {
    // The map's content is turned by +R: the texel seen in d is the formula's for R_y(-R) d.
    double r = -rotation_deg * M_PI / 180;
    double x = std::cos(r) * d.x + std::sin(r) * d.z, z = -std::sin(r) * d.x + std::cos(r) * d.z;
    double s = 0.5 + std::atan2(z, x) / (2 * M_PI);
    s -= std::floor(s);
    double t = std::acos(std::clamp(double(d.y), -1.0, 1.0)) / M_PI;
    return std::make_pair(std::min(W - 1, int(s * W)), std::min(H - 1, int(t * H)));
  };
  for (double rotation : {0.0, 90.0}) {
    std::vector<Vec3> texels(W * H, Vec3(0.01f));
    // Paint each marker's texel and its neighbours in the map's own frame (R = 0 mapping of its direction).
    for (const auto& m : markers) {
      auto [i, j] = texel_for(m.dir, 0);
      // A pole marker is the whole cap around it: near the pole every azimuth is a neighbour.
      const int reach = std::abs(m.dir.y) > 0.99f ? W / 2 : 2;
      for (int dj = -2; dj <= 2; ++dj)
        for (int di = -reach; di <= reach; ++di) {
          int jj = std::clamp(j + dj, 0, H - 1), ii = ((i + di) % W + W) % W;
          texels[jj * W + ii] = m.colour;
        }
    }
    EnvironmentMap env(W, H, texels, float(rotation));
    GltfWriter w;  // camera only: no geometry is a valid scene
    int cam = w.add_camera(float(M_PI / 2));
    struct View {
      Vec3 forward, up;
    };
    std::vector<View> views = {{{1, 0, 0}, {0, 1, 0}},  {{-1, 0, 0}, {0, 1, 0}}, {{0, 1, 0}, {0, 0, -1}},
                               {{0, -1, 0}, {0, 0, 1}}, {{0, 0, 1}, {0, 1, 0}},  {{0, 0, -1}, {0, 1, 0}}};
    for (size_t v = 0; v < views.size(); ++v)
      w.add_camera_node(cam, {0, 0, 0}, views[v].forward, "view" + std::to_string(v));
    std::string path = temp_dir("orientation") / "cams.gltf";
    w.write(path);
    auto scene = load_gltf_scene(path);
    ASSERT_EQ(scene->cameras.size(), views.size());
    const int N = 33;
    for (size_t v = 0; v < views.size(); ++v) {
      const Camera& c = scene->cameras[v];
      Image img = render(*scene, c, env, N, N, 1, 0);
      for (const auto& m : markers) {
        // Where the marker is in the world after rotation: R_y(+R) applied to its map direction.
        double r = rotation * M_PI / 180;
        Vec3 d(float(std::cos(r) * m.dir.x + std::sin(r) * m.dir.z), m.dir.y,
               float(-std::sin(r) * m.dir.x + std::cos(r) * m.dir.z));
        float depth = dot(d, c.forward);
        if (depth < 0.3f) continue;
        // Pinhole projection with a 90-degree field of view: tan(45) = 1.
        float px = 0.5f * N * (1 + dot(d, c.right) / depth), py = 0.5f * N * (1 - dot(d, c.up) / depth);
        if (px < 2 || py < 2 || px > N - 2 || py > N - 2) continue;
        const float* got = img.pixel(int(px), int(py));
        EXPECT_NEAR(got[0], m.colour.x, 0.02)
            << "rotation " << rotation << " view " << v << " marker " << m.dir.x << "," << m.dir.y << "," << m.dir.z;
        EXPECT_NEAR(got[1], m.colour.y, 0.02);
        EXPECT_NEAR(got[2], m.colour.z, 0.02);
      }
    }
  }
}

TEST(Render, MapWithNanInfAndNegativeTexelsRendersWithAWarningAndNoNan) {
  auto dir = temp_dir("nanmap");
  std::vector<Vec3> t(64 * 32, Vec3(1));
  t[5] = Vec3(NAN, 0, 0);
  t[100] = Vec3(INFINITY, 1, 1);
  t[200] = Vec3(-5, 1, 1);
  t[300] = Vec3(1, -INFINITY, 1);
  write_env_exr((dir / "bad.exr").string(), 64, 32, t);
  clear_recent_warnings();
  auto env = EnvironmentMap::load((dir / "bad.exr").string());
  EXPECT_EQ(env.sanitized_texels(), 4u);
  auto warnings = recent_warnings();
  ASSERT_EQ(warnings.size(), 1u);
  EXPECT_NE(warnings[0].find("texels=4"), std::string::npos) << warnings[0];
  EXPECT_NE(warnings[0].find("bad.exr"), std::string::npos) << warnings[0];
  auto scene = furnace_sphere_scene("nanmap_scene", 0.7f);
  Image img = render(*scene, scene->cameras[0], env, 16, 16, 8, 2);  // render() checks for NaN/Inf
  SUCCEED();
}
