// Every image carries its error: the error channel's mean (the EXR's estimatedRelMSE) against the true
// relMSE of the image, measured against a converged reference with its own noise subtracted, exposed to
// a mean luminance of 0.18 as the estimate assumes. Two scenes: the demo room (a sun through a window,
// rare bright paths) and an open sphere under the same sky.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "common/farm/tile_result.h"
#include "common/image/image_error.h"
#include "common/sampling/rng.h"
#include "common/scene/demo_scene.h"
#include "server/estimate_series.h"
#include "tests/unit/fixtures.h"

using namespace envgrid;
using namespace envgrid::test;

namespace {

// The estimate's mean over seeds, over the true relMSE's mean over the same renders.
double estimate_over_truth(const Scene& scene, const EnvironmentMap& env, int spp, bool adaptive) {
  ClassicEnvSampler classic(env);
  const int w = 32, h = 24, depth = 3;
  RenderJob job = frame_job(scene, scene.cameras[0], env, classic, w, h, 1024, depth, 1001);
  const Image half_a = checked_render_frame(job, 16, 2);
  job.seed = 1002;
  const Image half_b = checked_render_frame(job, 16, 2);
  Image reference(w, h);
  for (size_t i = 0; i < reference.rgba.size(); ++i) reference.rgba[i] = 0.5f * (half_a.rgba[i] + half_b.rgba[i]);
  const ErrorReference ref{&reference, &half_a, &half_b};
  const double exposure = 0.18 / mean_luminance(reference);
  job.spp = spp;
  if (adaptive) {
    job.spp = 4 * spp;
    job.noise_threshold = 0.15f;
    job.min_spp = spp / 4;
  }
  double estimated = 0, truth = 0;
  for (uint64_t seed = 1; seed <= 6; ++seed) {
    job.seed = seed;
    const Image img = checked_render_frame(job, 16, 2);
    estimated += estimated_rel_mse(img);
    for (double e : pixel_rel_mse(img, ref, exposure)) truth += e / double(w * h);
  }
  EXPECT_GT(truth, 0);
  return estimated / truth;
}

// The demo room and its sky, written under a test folder.
struct DemoRoom {
  std::filesystem::path dir;
  std::unique_ptr<Scene> scene;
  EnvironmentMap sky;
  explicit DemoRoom(const std::string& name)
      : dir(temp_dir(name)),
        scene(load_gltf_scene(write_demo_scene(dir.string()))),
        sky(EnvironmentMap::load((dir / "sky.exr").string())) {}
};

}  // namespace

// Within the 25 % band of the issue: an estimate off by a factor of 2 (a halved variance, a variance
// of the samples instead of their mean divided by n = 2 ... ) lands far outside it.
TEST(ErrorEstimate, WithinAQuarterOfTheTrueRelMseInARoomAndOnASphere) {
  const DemoRoom room("error_estimate");
  const double room_ratio = estimate_over_truth(*room.scene, room.sky, 32, false);
  EXPECT_GT(room_ratio, 0.75);
  EXPECT_LT(room_ratio, 1.25);

  GltfWriter gw;
  const int m = gw.add_material({.name = "white", .base_color = Vec3(0.8f), .metallic = 0, .roughness = 1});
  gw.add_node({.name = "sphere", .mesh = gw.add_mesh(make_sphere({0, 0, 0}, 1.0f, 24, 48), m, "sphere")});
  gw.add_camera_node(gw.add_camera(0.7f), {0, 0, 4}, {0, 0, 0});
  const std::string path = (room.dir / "sphere.gltf").string();
  gw.write(path);
  const auto sphere = load_gltf_scene(path);
  const double sphere_ratio = estimate_over_truth(*sphere, room.sky, 32, false);
  EXPECT_GT(sphere_ratio, 0.75);
  EXPECT_LT(sphere_ratio, 1.25);
  RecordProperty("room", std::to_string(room_ratio));
  RecordProperty("sphere", std::to_string(sphere_ratio));
}

// With per-pixel adaptive sampling the counts differ between pixels: each pixel's variance is over its
// own count, so the estimate holds there too.
TEST(ErrorEstimate, WithinAQuarterWithANoiseThreshold) {
  const DemoRoom room("error_estimate_adaptive");
  const double ratio = estimate_over_truth(*room.scene, room.sky, 32, true);
  EXPECT_GT(ratio, 0.75);
  EXPECT_LT(ratio, 1.25);
}

// The EXR carries the channels and the header, and reads back bit for bit.
TEST(ErrorEstimate, TheExrCarriesSampleCountsAndErrors) {
  const DemoRoom room("error_exr");
  const auto& dir = room.dir;
  ClassicEnvSampler classic(room.sky);
  RenderJob job = frame_job(*room.scene, room.scene->cameras[0], room.sky, classic, 24, 16, 64, 3, 3);
  job.noise_threshold = 0.2f;
  job.min_spp = 8;
  const Image img = checked_render_frame(job, 16, 2);
  ASSERT_EQ(img.noise.samples.size(), 24u * 16u);
  ASSERT_EQ(img.noise.error.size(), 24u * 16u);
  for (const bool half : {false, true}) {
    const std::string path = (dir / (half ? "half.exr" : "float.exr")).string();
    write_exr(path, img, {estimated_rel_mse_entry(img)}, half);
    ImageMetadata meta;
    const Image back = read_image(path, &meta);
    EXPECT_EQ(back.noise.samples, img.noise.samples) << path;  // float even in a half EXR
    EXPECT_EQ(back.noise.error, img.noise.error) << path;
    if (!half) {
      EXPECT_EQ(0, std::memcmp(back.rgba.data(), img.rgba.data(), img.rgba.size() * sizeof(float)));
    }
    bool found = false;
    for (const auto& [key, value] : meta)
      if (key == "envgrid:estimatedRelMSE") {
        found = true;
        EXPECT_NEAR(std::stod(value), estimated_rel_mse(img), 1e-3 * estimated_rel_mse(img));
      }
    EXPECT_TRUE(found);
  }
  // The sample counts as a grey PNG: the most-sampled pixel white, the least darker; an image without
  // counts is refused naming the file.
  const std::string png = (dir / "samples.png").string();
  write_samples_png(png, img);
  const Image grey = read_image(png);
  ASSERT_EQ(grey.width, 24);
  const size_t most = size_t(std::max_element(img.noise.samples.begin(), img.noise.samples.end()) -
                             img.noise.samples.begin()),
               least = size_t(std::min_element(img.noise.samples.begin(), img.noise.samples.end()) -
                              img.noise.samples.begin());
  EXPECT_FLOAT_EQ(grey.rgba[most * 4], 1.0f);
  EXPECT_LT(grey.rgba[least * 4], 1.0f);
  try {
    write_samples_png(png, Image(4, 4));
    ADD_FAILURE() << "wrote the counts of an image without them";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("samples.png"), std::string::npos) << e.what();
  }
}

// The farm's estimate series scores each tile at every floor rung (server/estimate_series.h): its sums
// are error_channel's on the tile at that rung's floor, bit for bit, for a tile with uneven values and
// variances (one pixel of a single sample: infinite variance, as the format allows).
TEST(ErrorEstimate, TileErrorsAreTheErrorChannelAtEveryRung) {
  TileResult t;
  t.rect = {3, 5, 9, 9};
  t.frame_width = t.frame_height = 16;
  t.spp = 8;
  const size_t pixels = t.rect.pixel_count();
  PixelRng rng(3, 0, 0, 0);
  for (size_t i = 0; i < pixels; ++i) {
    for (int c = 0; c < 3; ++c) t.rgba.push_back(0.01f + 4 * rng.next_float());
    t.rgba.push_back(1);
    t.noise.samples.push_back(i == 7 ? 1.0f : 8.0f);
    for (int c = 0; c < 3; ++c)
      t.noise.variance.push_back(i == 7 ? std::numeric_limits<float>::infinity() : 0.1f * rng.next_float());
  }
  const auto errors = tile_errors(serialize_tile(t));
  ASSERT_TRUE(errors.has_value());
  ASSERT_EQ(errors->error_sums.size(), size_t(kTileErrorRungMax - kTileErrorRungMin + 1));
  Image tile(t.rect.width(), t.rect.height());
  tile.rgba = t.rgba;
  tile.noise = t.noise;
  for (int k = kTileErrorRungMin; k <= kTileErrorRungMax; ++k) {
    error_channel(tile, relative_variance_floor(std::ldexp(1.0, k)));
    double sum = 0;
    for (float e : tile.noise.error) sum += double(e);
    EXPECT_EQ(errors->error_sums[size_t(k - kTileErrorRungMin)], sum) << "rung " << k;
  }
}
