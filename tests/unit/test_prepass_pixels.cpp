// The prepass counted in the image (issue 22 item 5, common/render/prepass_pixels.h): each learning
// path's estimate of its pixel is unbiased against the render (both GI modes, direct light only, a
// lamp), the counted image is the weighted mean computed by hand, the furnace stays white, the weight
// follows the two estimators' variances, and keeping the estimates changes no learned bit and gives the
// same bits for any thread count or split.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <numeric>

#include "common/lightgrid/adaptive_light.h"
#include "common/lightgrid/learning_path.h"
#include "common/render/prepass_pixels.h"
#include "common/scene/demo_scene.h"
#include "common/util/sha256.h"
#include "tests/unit/fixtures.h"
#include "tests/unit/stats.h"

using namespace envgrid;
using namespace envgrid::test;

namespace {

// The demo room (sun through a window) with a point lamp under the ceiling.
struct LampRoom : RoomFixture {
  explicit LampRoom(const std::string& name)
      : RoomFixture(name, [](const std::string& path) {
          add_lamps(path, {{{"type", "point"}, {"intensity", 400.0}, {"color", {1.0, 0.8, 0.6}}}},
                    {{{"translation", {0.5, 2.0, -1.0}}, {"extensions", {{"KHR_lights_punctual", {{"light", 0}}}}}}});
        }) {}
  LearnSettings settings(uint64_t paths, int depth, GiMode gi) const {
    LearnSettings ls = RoomFixture::settings(paths, depth);
    ls.gi = gi;
    ls.seed = 3;
    return ls;
  }
  LearnPartial learn(const LearnSettings& ls, int w, int h, int threads = 2) const {
    const EnvTiles tiles(*env, ls.tiles_u, ls.tiles_v);
    return learn_partial(*scene, scene->cameras[0], w, h, *env, *classic, tiles, ls, 0, ls.paths, threads);
  }
};

double lum(const float* p) { return luminance(Vec3(p[0], p[1], p[2])); }

// Region means (4 x 3 regions and the whole frame, last) and their variances.
struct Regions {
  std::vector<double> mean, var;
};
constexpr int kCols = 4, kRows = 3;
int region_of(int x, int y, int w, int h) { return (y * kRows / h) * kCols + x * kCols / w; }

}  // namespace

// Every pixel gets k learning paths; their per-pixel mean, region by region, agrees with the mean of
// two brute-force classic renders within 4.5 standard errors, and the same bound sees a 10 % error.
TEST(PrepassPixels, PathEstimatesAreUnbiasedAgainstTheRender) {
  LampRoom room("prepass_unbiased");
  const int W = 40, H = 30, k = 48, spp = 128;
  struct Case {
    int depth;
    GiMode gi;
  };
  for (const Case c : {Case{2, GiMode::brute}, Case{2, GiMode::lightcache}, Case{0, GiMode::brute}}) {
    SCOPED_TRACE("max depth " + std::to_string(c.depth) + ", gi " + gi_name(c.gi));
    const LearnPartial part = room.learn(room.settings(uint64_t(W * H * k), c.depth, c.gi), W, H);
    ASSERT_EQ(part.path_radiance.size(), size_t(W * H * k) * 3);
    // Per pixel: the prepass samples' mean and the variance of that mean.
    const uint64_t pixels = uint64_t(W * H), stride = learning_pixel_stride(pixels);
    std::vector<double> sum(pixels, 0), squares(pixels, 0);
    std::vector<int> count(pixels, 0);
    for (uint64_t p = 0; p < uint64_t(W * H * k); ++p) {
      const size_t i = size_t(learning_path_pixel(p, pixels, stride));
      const double x = lum(&part.path_radiance[size_t(p) * 3]);
      ASSERT_TRUE(std::isfinite(x));
      sum[i] += x;
      squares[i] += x * x;
      ++count[i];
    }
    Regions pre{std::vector<double>(kCols * kRows + 1, 0), std::vector<double>(kCols * kRows + 1, 0)};
    Regions ren = pre;
    std::vector<double> in_region(kCols * kRows + 1, 0);
    Image a = checked_render_frame(room.job(W, H, spp, c.depth, 100), 16, 2);
    Image b = checked_render_frame(room.job(W, H, spp, c.depth, 101), 16, 2);
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        const size_t i = size_t(y * W + x);
        ASSERT_EQ(count[i], k);
        const double m = sum[i] / k, v = (squares[i] / k - m * m) / (k - 1);
        const double ra = lum(a.pixel(x, y)), rb = lum(b.pixel(x, y));
        for (int r : {region_of(x, y, W, H), kCols * kRows}) {
          pre.mean[size_t(r)] += m;
          pre.var[size_t(r)] += v;
          ren.mean[size_t(r)] += 0.5 * (ra + rb);
          ren.var[size_t(r)] += (ra - rb) * (ra - rb) / 4;
          in_region[size_t(r)] += 1;
        }
      }
    double z_scaled = 0;
    for (size_t r = 0; r < in_region.size(); ++r) {
      const double n = in_region[r], se = std::sqrt((pre.var[r] + ren.var[r]) / (n * n));
      const double z = (pre.mean[r] - ren.mean[r]) / n / se;
      EXPECT_LT(std::abs(z), 4.5) << "region " << r << ": prepass " << pre.mean[r] / n << ", render "
                                  << ren.mean[r] / n;
      if (r + 1 == in_region.size()) z_scaled = (1.1 * pre.mean[r] - ren.mean[r]) / n / se;
    }
    EXPECT_GT(std::abs(z_scaled), 4.5) << "the bound cannot see a 10 % error";
  }
}

// A white sphere in a white world: every pixel is 1. The prepass alone and the counted image keep it.
TEST(PrepassPixels, FurnaceStaysWhiteWithThePrepassCounted) {
  auto dir = temp_dir("prepass_furnace");
  auto scene = furnace_sphere(dir);
  const EnvironmentMap env = constant_map(Vec3(1), 32, 16);
  ClassicEnvSampler classic(env);
  LearnSettings ls;
  ls.paths = 32 * 32 * 8;
  ls.stop_change = 0;  // every path, so that every pixel has 8
  ls.max_depth = 2;
  ls.grid = {10, 5};
  ls.tiles_u = 8;
  ls.tiles_v = 4;
  auto light = AdaptiveLight::learn(*scene, scene->cameras[0], 32, 32, env, classic, std::string(64, '0'), ls, 2);
  std::vector<double> path_values;
  for (size_t i = 0; i < light.prepass_radiance.size(); i += 3) path_values.push_back(light.prepass_radiance[i]);
  const auto prepass = mean_of(path_values);
  EXPECT_NEAR(prepass.mean, 1.0, 4 * prepass.standard_error + 1e-6);
  RenderJob job = frame_job(*scene, scene->cameras[0], env, classic, 32, 32, 8, 2, 5);
  job.sampler = SamplerKind::adaptive;
  job.adaptive = light.sampler.get();
  Image img = checked_render_frame(job, 16, 2);
  const PrepassCount counted = count_prepass(img, light.prepass_radiance);
  EXPECT_EQ(counted.paths, ls.paths);
  std::vector<double> v;
  for (size_t i = 0; i < img.rgba.size(); i += 4) v.push_back(img.rgba[i]);
  const auto image = mean_of(v);
  EXPECT_NEAR(image.mean, 1.0, 4 * image.standard_error + 1e-6);
  for (float n : img.noise.samples) EXPECT_EQ(n, 16.0f);  // 8 render + 8 prepass samples a pixel
}

// On a tiny frame whose pixels get 2 or 3 paths: each pixel is (n_r R + rho sum x) / (n_r + rho n_p)
// with the pixel of path p found by hand ((p mod P) x stride mod P, the stride the first number from
// 0.618 P coprime to P), and its variance var n_r / (n_r + rho n_p).
TEST(PrepassPixels, CountedImageIsTheWeightedMeanComputedByHand) {
  LampRoom room("prepass_by_hand");
  const int W = 8, H = 6, P = W * H, paths = 100, spp = 8;
  const LearnPartial part = room.learn(room.settings(paths, 1, GiMode::brute), W, H);
  const Image rendered = checked_render_frame(room.job(W, H, spp, 1, 9), 4, 2);
  Image counted = rendered;
  const PrepassCount c = count_prepass(counted, part.path_radiance);
  ASSERT_EQ(c.paths, uint64_t(paths));
  ASSERT_GT(c.weight, 0.0);
  int stride = int(P * 0.6180339887498949);
  while (std::gcd(stride, P) != 1) ++stride;
  std::vector<double> sum(size_t(P) * 3, 0);
  std::vector<int> n(size_t(P), 0);
  for (int p = 0; p < paths; ++p) {
    const int i = (p % P) * stride % P;
    for (int ch = 0; ch < 3; ++ch) sum[size_t(i) * 3 + size_t(ch)] += part.path_radiance[size_t(p) * 3 + size_t(ch)];
    ++n[size_t(i)];
  }
  for (int i = 0; i < P; ++i) {
    ASSERT_TRUE(n[size_t(i)] == 2 || n[size_t(i)] == 3);
    const double n_r = rendered.noise.samples[size_t(i)], total = n_r + c.weight * n[size_t(i)];
    EXPECT_EQ(counted.noise.samples[size_t(i)], float(n_r + n[size_t(i)]));
    for (int ch = 0; ch < 3; ++ch) {
      const double expected =
          (n_r * rendered.rgba[size_t(i) * 4 + size_t(ch)] + c.weight * sum[size_t(i) * 3 + size_t(ch)]) / total;
      EXPECT_NEAR(counted.rgba[size_t(i) * 4 + size_t(ch)], expected, 1e-5 * std::max(1.0, expected)) << "pixel " << i;
      EXPECT_NEAR(counted.noise.variance[size_t(i) * 3 + size_t(ch)],
                  rendered.noise.variance[size_t(i) * 3 + size_t(ch)] * n_r / total,
                  1e-6 * rendered.noise.variance[size_t(i) * 3 + size_t(ch)] + 1e-12);
    }
  }
  EXPECT_FALSE(counted.noise.error.empty());
}

// The weight is the ratio of a render sample's relative variance to a prepass sample's: on a flat
// image of value 1 with 4 samples of variance 0.01 per pixel (0.04 a sample) and prepass samples
// 1 +- 0.3 (spread 0.09, less the render's 0.01), rho = 0.04 / 0.08 = 0.5; prepass samples no noisier
// than the render's own variance give the largest weight.
TEST(PrepassPixels, WeightIsTheRatioOfTheEstimatorsVariances) {
  const int W = 6, H = 4;
  auto flat = [&] {
    Image img(W, H);
    img.add_noise_channels();
    for (size_t i = 0; i < size_t(W * H); ++i) {
      for (int c = 0; c < 3; ++c) {
        img.rgba[i * 4 + size_t(c)] = 1.0f;
        img.noise.variance[i * 3 + size_t(c)] = 0.01f;
      }
      img.rgba[i * 4 + 3] = 1.0f;
      img.noise.samples[i] = 4;
    }
    return img;
  };
  std::vector<float> spread, exact;
  for (int p = 0; p < 4 * W * H; ++p) {
    const float x = (p / (W * H)) % 2 ? 1.3f : 0.7f;  // a pixel's paths are p, p + P, ...
    for (int c = 0; c < 3; ++c) {
      spread.push_back(x);
      exact.push_back(1.0f);
    }
  }
  Image a = flat();
  const PrepassCount noisy = count_prepass(a, spread);
  EXPECT_NEAR(noisy.weight, 0.5, 1e-4);
  EXPECT_NEAR(a.rgba[0], 1.0f, 1e-5f);  // each pixel got two of each
  Image b = flat();
  EXPECT_EQ(count_prepass(b, exact).weight, kMaxPrepassWeight);
  Image no_noise(W, H);
  EXPECT_THROW(count_prepass(no_noise, spread), std::invalid_argument);
  Image c = flat();
  std::vector<float> ragged(spread.begin(), spread.begin() + 4);
  EXPECT_THROW(count_prepass(c, ragged), std::invalid_argument);
}

// Keeping the estimates changes no learned bit; they are the same bits for 1 and 2 threads and for
// the paths learned as two parts and added.
TEST(PrepassPixels, EstimatesAreTheSameBitsForAnyThreadsOrSplit) {
  LampRoom room("prepass_bits");
  const int W = 24, H = 16;
  LearnSettings ls = room.settings(6000, 3, GiMode::lightcache);
  const LearnPartial one = room.learn(ls, W, H, 1), two = room.learn(ls, W, H, 2);
  ASSERT_EQ(one.path_radiance.size(), size_t(ls.paths) * 3);
  EXPECT_EQ(0, std::memcmp(one.path_radiance.data(), two.path_radiance.data(), one.path_radiance.size() * 4));
  const EnvTiles tiles(*room.env, ls.tiles_u, ls.tiles_v);
  LearnPartial first =
      learn_partial(*room.scene, room.scene->cameras[0], W, H, *room.env, *room.classic, tiles, ls, 0, 2500, 2);
  const LearnPartial second =
      learn_partial(*room.scene, room.scene->cameras[0], W, H, *room.env, *room.classic, tiles, ls, 2500, ls.paths, 1);
  first.add(second);
  ASSERT_EQ(first.path_radiance.size(), one.path_radiance.size());
  EXPECT_EQ(0, std::memcmp(first.path_radiance.data(), one.path_radiance.data(), one.path_radiance.size() * 4));
  EXPECT_THROW(first.add(second), std::invalid_argument);  // a part that does not continue the radiance
  LearnSettings without = ls;
  without.keep_path_radiance = false;
  const Camera& cam = room.scene->cameras[0];
  const AdaptiveLight kept =
      AdaptiveLight::learn(*room.scene, cam, W, H, *room.env, *room.classic, room.env_digest, ls, 2);
  const AdaptiveLight not_kept =
      AdaptiveLight::learn(*room.scene, cam, W, H, *room.env, *room.classic, room.env_digest, without, 2);
  EXPECT_TRUE(not_kept.prepass_radiance.empty());
  EXPECT_EQ(kept.prepass_radiance.size(), size_t(ls.paths) * 3);
  EXPECT_EQ(kept.blob_digest, not_kept.blob_digest);
}
