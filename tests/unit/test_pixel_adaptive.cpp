// Per-pixel adaptive sampling (RenderJob::noise_threshold): a pixel takes the samples its neighbours'
// pilots ask and no others, the pilot's estimate has the normalisation of the bench's relMSE, the image
// mean is that of uniform sampling, the pixels and their sample counts are the same for any threads or
// tiling, and bad settings are refused.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <limits>
#include <random>

#include "common/farm/frame_params.h"
#include "common/scene/demo_scene.h"
#include "tests/unit/fixtures.h"
#include "tests/unit/stats.h"

using namespace envgrid;
using namespace envgrid::test;
using json = nlohmann::json;

namespace {

std::unique_ptr<Scene> sphere_scene(const std::string& dir) {
  GltfWriter w;
  int m = w.add_material({.name = "white", .base_color = Vec3(0.8f), .metallic = 0, .roughness = 1, .specular = 0.0f});
  w.add_node({.name = "sphere", .mesh = w.add_mesh(make_sphere({0, 0, 0}, 1.0f, 24, 48), m, "sphere")});
  w.add_camera_node(w.add_camera(0.7f), {0, 0, 4}, {0, 0, 0});
  const std::string path = temp_dir(dir) / "sphere.gltf";
  w.write(path);
  return load_gltf_scene(path);
}

float samples_at(const Image& img, int x, int y) { return img.noise.samples[size_t(y) * img.width + x]; }

double image_mean(const Image& img) {
  double sum = 0;
  for (size_t i = 0; i < img.rgba.size(); i += 4) sum += img.rgba[i] + img.rgba[i + 1] + img.rgba[i + 2];
  return sum / double(img.rgba.size() / 4 * 3);
}

}  // namespace

TEST(PixelAdaptiveSampling, AFlatPixelTakesItsPilotANoisyOneMore) {
  auto scene = sphere_scene("adaptive_flat");
  auto env = constant_map(Vec3(1));
  ClassicEnvSampler classic(env);
  RenderJob job = frame_job(*scene, scene->cameras[0], env, classic, 32, 32, 256, 2, 1);
  job.noise_threshold = 0.01f;
  job.min_spp = 16;
  Image img = checked_render_frame(job, 16, 2);
  // A corner and its neighbours see the constant map: their pilots' variance is 0, so the corner
  // takes its pilot and no more.
  EXPECT_EQ(samples_at(img, 0, 0), 16.0f);
  // The sphere's centre is noisy (a diffuse bounce into the map): it takes more, up to spp.
  EXPECT_GT(samples_at(img, 16, 16), 16.0f);
  EXPECT_LE(samples_at(img, 16, 16), 256.0f);
  job.noise_threshold = 1e-6f;
  img = checked_render_frame(job, 16, 2);
  EXPECT_EQ(samples_at(img, 16, 16), 256.0f);
  EXPECT_EQ(samples_at(img, 0, 0), 16.0f);  // a variance of 0 needs no samples at any threshold
  // Off: every pixel takes spp.
  job.noise_threshold = 0;
  img = checked_render_frame(job, 16, 2);
  for (float n : img.noise.samples) ASSERT_EQ(n, 256.0f);
  // min_spp 0 picks spp / 8 (here 32), never below kAdaptiveCheckEvery, never above spp.
  job.noise_threshold = 0.01f;
  job.min_spp = 0;
  EXPECT_EQ(first_check_spp(job), 32);
  EXPECT_EQ(samples_at(checked_render_frame(job, 16, 2), 0, 0), 32.0f);
  job.spp = 20;
  EXPECT_EQ(first_check_spp(job), kAdaptiveCheckEvery);
  job.min_spp = 64;
  EXPECT_EQ(first_check_spp(job), 20);
}

TEST(PixelAdaptiveSampling, APixelsVarianceAndTheSampleCountItAsks) {
  // Samples of known spread: E[variance_of_mean] must be the per-sample variance over the count. A
  // halved or doubled variance (a wrong normalisation) is off by a factor of 2 and fails the 5 % band.
  std::mt19937_64 gen(7);
  std::normal_distribution<double> sample(1.0, 0.5);
  const int n = 16, trials = 20000;
  double total = 0;
  for (int t = 0; t < trials; ++t) {
    PixelMoments m;
    for (int s = 0; s < n; ++s) m.add(Vec3(float(sample(gen)), float(sample(gen)), float(sample(gen))));
    total += m.variance_of_mean(0) + m.variance_of_mean(1) + m.variance_of_mean(2);
  }
  EXPECT_NEAR(total / (3.0 * trials) / (0.25 / n), 1.0, 0.05);
  PixelMoments three;
  for (int s = 0; s < 3; ++s) three.add(Vec3(float(s)));
  EXPECT_NEAR(three.variance_of_mean(0), 1.0 / 3.0, 1e-9);  // samples 0, 1, 2: variance 1, over 3
  PixelMoments one;
  one.add(Vec3(1));
  EXPECT_TRUE(std::isinf(one.variance_of_mean(0)));  // one sample: no estimate
  // Counts grow as the square root of the relative variance: 0.25 at a threshold of 0.05 asks
  // 0.5 / 0.0025 = 200, four times the variance twice the samples.
  EXPECT_EQ(samples_for_threshold(0.25, 0.05, 8, 512), 200);
  EXPECT_EQ(samples_for_threshold(1.0, 0.05, 8, 512), 400);
  EXPECT_EQ(samples_for_threshold(0.0, 0.05, 8, 512), 8);
  EXPECT_EQ(samples_for_threshold(1e9, 0.05, 8, 512), 512);
  EXPECT_EQ(samples_for_threshold(std::numeric_limits<double>::infinity(), 0.05, 8, 512), 512);
}

TEST(PixelAdaptiveSampling, TheImageMeanIsUniformSamplings) {
  auto dir = temp_dir("adaptive_mean");
  auto scene = load_gltf_scene(write_demo_scene(dir.string()));
  auto env = EnvironmentMap::load((dir / "sky.exr").string());
  ClassicEnvSampler classic(env);
  std::vector<double> adaptive, uniform;
  uint64_t adaptive_samples = 0;
  for (uint64_t seed = 1; seed <= 4; ++seed) {
    RenderJob job = frame_job(*scene, scene->cameras[0], env, classic, 32, 24, 128, 3, seed);
    uniform.push_back(image_mean(checked_render_frame(job, 16, 2)));
    job.noise_threshold = 0.1f;
    job.min_spp = 16;
    FrameStats stats;
    Image img = render_frame(job, 16, 2, &stats);
    check_no_nan(img);
    adaptive.push_back(image_mean(img));
    adaptive_samples += stats.samples;
  }
  const auto a = mean_of(adaptive), u = mean_of(uniform);
  const double bound = 4 * std::sqrt(a.standard_error * a.standard_error + u.standard_error * u.standard_error);
  EXPECT_NEAR(a.mean, u.mean, bound);
  // The test can tell a 5 % error from none, and the threshold did stop pixels early.
  EXPECT_GT(0.05 * u.mean, bound);
  EXPECT_LT(adaptive_samples, uint64_t(4) * 32 * 24 * 128 * 9 / 10);
  EXPECT_GT(adaptive_samples, uint64_t(4) * 32 * 24 * 24);
}

TEST(PixelAdaptiveSampling, BitIdenticalForThreadCountsAndBucketSizes) {
  auto dir = temp_dir("adaptive_determinism");
  auto scene = load_gltf_scene(write_demo_scene(dir.string()));
  auto env = EnvironmentMap::load((dir / "sky.exr").string());
  ClassicEnvSampler classic(env);
  RenderJob job = frame_job(*scene, scene->cameras[0], env, classic, 40, 30, 64, 3, 5);
  job.noise_threshold = 0.1f;
  job.min_spp = 8;
  const Image a = checked_render_frame(job, 16, 1), b = checked_render_frame(job, 16, 2);
  const Image c = checked_render_frame(job, 7, 2);
  ASSERT_EQ(a.rgba.size(), c.rgba.size());
  EXPECT_EQ(0, std::memcmp(a.rgba.data(), b.rgba.data(), a.rgba.size() * sizeof(float))) << "1 vs 2 threads";
  EXPECT_EQ(0, std::memcmp(a.rgba.data(), c.rgba.data(), a.rgba.size() * sizeof(float))) << "bucket 16 vs 7";
  for (const Image* other : {&b, &c}) {
    EXPECT_EQ(a.noise.samples, other->noise.samples);
    EXPECT_EQ(a.noise.error, other->noise.error);
  }
  // The counts did vary, or this would test uniform sampling.
  EXPECT_NE(*std::min_element(a.noise.samples.begin(), a.noise.samples.end()),
            *std::max_element(a.noise.samples.begin(), a.noise.samples.end()));
}

TEST(PixelAdaptiveSampling, BadSettingsAreRefusedByName) {
  const json base = minimal_job_json();
  auto error_of = [&](const json& extra) {
    json j = base;
    j.update(extra);
    try {
      job_request_from_json(j);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  for (double t : {0.0, -0.01, 2.0}) EXPECT_EQ(error_of({{"noise_threshold", t}}).rfind("noise_threshold", 0), 0u) << t;
  const std::string above = error_of({{"noise_threshold", 0.01}, {"spp", 16}, {"min_spp", 32}});
  EXPECT_EQ(above.rfind("min_spp", 0), 0u) << above;
  EXPECT_EQ(error_of({{"noise_threshold", 0.01}, {"spp", 32}, {"min_spp", 32}}), "");
  EXPECT_EQ(error_of({{"spp", 16}, {"min_spp", 32}}), "");  // no threshold: min_spp is not used
  EXPECT_EQ(job_request_from_json(base).frame.noise_threshold, std::nullopt);
}
