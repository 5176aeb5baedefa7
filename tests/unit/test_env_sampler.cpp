// The integer SAT and the classic environment sampler against their pdf (docs/method/algorithm.md §2).
#include <gtest/gtest.h>

#include <cmath>
#include <functional>

#include "common/env/classic_env_sampler.h"
#include "common/sampling/rng.h"
#include "common/util/log.h"
#include "tests/unit/stats.h"

using namespace envgrid;
using envgrid::test::chi_square;

namespace {

EnvironmentMap make_map(int w, int h, const std::function<Vec3(int, int)>& f, float rotation = 0) {
  std::vector<Vec3> t(size_t(w) * h);
  for (int j = 0; j < h; ++j)
    for (int i = 0; i < w; ++i) t[size_t(j) * w + i] = f(i, j);
  return EnvironmentMap(w, h, std::move(t), rotation);
}

// Draws n directions and bins them by (texel, 2x2 sub-cell in (s, cos theta)); the sampler is uniform in
// solid angle inside a texel, so each sub-cell expects a quarter of the texel's probability.
void expect_sampler_matches_pdf(const EnvironmentMap& map, int n, const char* label) {
  ClassicEnvSampler sampler(map);
  const int W = map.width(), H = map.height();
  const uint32_t total = map.sat().total();
  ASSERT_GT(total, 0u) << label;
  std::vector<double> observed(size_t(W) * H * 4, 0), expected(size_t(W) * H * 4, 0);
  for (int j = 0; j < H; ++j)
    for (int i = 0; i < W; ++i)
      for (int k = 0; k < 4; ++k)
        expected[(size_t(j) * W + i) * 4 + k] = double(n) * map.sat().texel(i, j) / total / 4.0;
  PixelRng rng(42, 0, 0, 0);
  size_t pdf_mismatch = 0;
  for (int s = 0; s < n; ++s) {
    EnvSample es;
    uint64_t bits = rng.next_u64();
    float u1 = rng.next_float(), u2 = rng.next_float();
    ASSERT_TRUE(sampler.sample_direction(bits, u1, u2, es));
    ASSERT_TRUE(es.pdf > 0 && std::isfinite(es.pdf)) << label;
    ASSERT_NEAR(length(es.direction), 1.0f, 1e-5f);
    float pdf_back = sampler.pdf_direction(es.direction);
    if (std::abs(pdf_back - es.pdf) > 1e-5f * es.pdf) ++pdf_mismatch;
    // Bin in the map's frame with the formulas of docs/method/algorithm.md §1, written out here independently.
    Vec3 d = map.to_map(es.direction);
    double sc = 0.5 + std::atan2(double(d.z), double(d.x)) / (2 * M_PI);
    if (sc >= 1) sc -= 1;
    double t = std::acos(std::clamp(double(d.y), -1.0, 1.0)) / M_PI;
    int i = std::min(W - 1, int(sc * W)), j = std::min(H - 1, int(t * H));
    double fs = sc * W - i;
    double c0 = std::cos(M_PI * j / H), c1 = std::cos(M_PI * (j + 1) / H);
    double fc = (double(d.y) - c0) / (c1 - c0);
    int k = (fs >= 0.5 ? 1 : 0) + (fc >= 0.5 ? 2 : 0);
    observed[(size_t(j) * W + i) * 4 + k] += 1;
  }
  // Rounding can move a direction across a texel edge: allow a handful of such cases.
  EXPECT_LT(pdf_mismatch, size_t(n / 10000 + 2)) << label;
  auto r = chi_square(observed, expected);
  EXPECT_EQ(r.outside_mass, 0) << label << ": samples landed where the pdf is zero";
  EXPECT_GT(r.p_value, 1e-3) << label << " " << r.summary();
}

// Sum of pdf x dOmega over k x k sub-cells of every texel, in (s, cos theta) so that the cells are equal in
// solid angle and aligned with the texels of the (piecewise-constant) pdf: the rule is then exact.
double integrate_pdf_over_sphere(const ClassicEnvSampler& sampler, int W, int H, double rotation_deg, int k) {
  const double R = rotation_deg * M_PI / 180;
  double sum = 0;
  for (int j = 0; j < H * k; ++j) {
    double row = double(j / k), sub = double(j % k);
    double z0 = std::cos(M_PI * row / H), z1 = std::cos(M_PI * (row + 1) / H);
    double za = z0 + (z1 - z0) * sub / k, zb = z0 + (z1 - z0) * (sub + 1) / k;
    double z = 0.5 * (za + zb), dz = za - zb;
    double r = std::sqrt(std::max(0.0, 1 - z * z));
    for (int i = 0; i < W * k; ++i) {
      double s = (i + 0.5) / (W * k), alpha = 2 * M_PI * (s - 0.5);
      double mx = r * std::cos(alpha), mz = r * std::sin(alpha);
      // Map frame -> world: rotate by +R about +Y.
      Vec3 world(float(std::cos(R) * mx + std::sin(R) * mz), float(z), float(-std::sin(R) * mx + std::cos(R) * mz));
      sum += sampler.pdf_direction(world) * (2 * M_PI / (W * k)) * dz;
    }
  }
  return sum;
}

}  // namespace

TEST(SummedAreaTable, RectangleSumsAreExactIntegers) {
  const int W = 37, H = 19;
  std::vector<double> w(W * H);
  for (int k = 0; k < W * H; ++k) w[k] = (k * 7919 % 101) * ((k % 13 == 0) ? 1e6 : 1.0);
  SummedAreaTable sat;
  sat.build(w, W, H);
  // Sum of per-texel values equals every rectangle's sum, computed the slow way.
  for (int y0 = 0; y0 < H; y0 += 3)
    for (int x0 = 0; x0 < W; x0 += 5)
      for (int y1 = y0 + 1; y1 <= H; y1 += 4)
        for (int x1 = x0 + 1; x1 <= W; x1 += 6) {
          uint64_t slow = 0;
          for (int y = y0; y < y1; ++y)
            for (int x = x0; x < x1; ++x) slow += sat.texel(x, y);
          ASSERT_EQ(uint64_t(sat.rect_sum({x0, y0, x1, y1})), slow);
        }
  uint64_t all = 0;
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      all += sat.texel(x, y);
      if (w[y * W + x] > 0) ASSERT_GE(sat.texel(x, y), 1u) << "a texel with weight must stay reachable";
      else ASSERT_EQ(sat.texel(x, y), 0u);
    }
  EXPECT_LT(all, uint64_t(1) << 32);
  EXPECT_EQ(all, sat.total());
}

TEST(SummedAreaTable, RectangleSamplingIsProportionalToTexelWeights) {
  const int W = 16, H = 8;
  std::vector<double> w(W * H);
  for (int k = 0; k < W * H; ++k) w[k] = (k % 5) * (k % 3);  // many zeros
  SummedAreaTable sat;
  sat.build(w, W, H);
  TexelRect r{3, 2, 11, 7};
  const int n = 400000;
  std::vector<double> obs(W * H, 0), exp(W * H, 0);
  for (int y = r.y0; y < r.y1; ++y)
    for (int x = r.x0; x < r.x1; ++x) exp[y * W + x] = double(n) * sat.texel(x, y) / sat.rect_sum(r);
  PixelRng rng(3, 0, 0, 0);
  for (int s = 0; s < n; ++s) {
    int x, y;
    ASSERT_TRUE(sat.sample(r, rng.next_u64(), x, y));
    ASSERT_TRUE(x >= r.x0 && x < r.x1 && y >= r.y0 && y < r.y1) << "sample outside its rectangle";
    obs[y * W + x] += 1;
  }
  auto res = chi_square(obs, exp);
  EXPECT_EQ(res.outside_mass, 0);
  EXPECT_GT(res.p_value, 1e-3) << res.summary();
  int x, y;
  EXPECT_FALSE(sat.sample({0, 0, 1, 1}, 123, x, y)) << "texel 0 has weight 0: nothing to sample";
}

TEST(ClassicEnvSampler, ChiSquareConstantMap) {
  expect_sampler_matches_pdf(make_map(16, 8, [](int, int) { return Vec3(1); }), 400000, "constant");
}

TEST(ClassicEnvSampler, ChiSquareOneHotMap) {
  auto map = make_map(16, 8, [](int i, int j) { return i == 5 && j == 2 ? Vec3(3, 2, 1) : Vec3(0); });
  expect_sampler_matches_pdf(map, 100000, "one-hot");
}

TEST(ClassicEnvSampler, ChiSquareSunLikeMap) {
  auto map = make_map(32, 16, [](int i, int j) {
    Vec3 sky(0.3f + 0.02f * j, 0.4f, 0.5f + 0.01f * i);
    return (i == 20 && j == 4) ? Vec3(1e5f) : sky;
  });
  expect_sampler_matches_pdf(map, 600000, "sun");
}

TEST(ClassicEnvSampler, ChiSquareHalfZeroMap) {
  auto map = make_map(24, 12, [](int i, int j) { return j < 6 ? Vec3(1.0f + i % 3) : Vec3(0); });
  expect_sampler_matches_pdf(map, 400000, "half-zero");
}

TEST(ClassicEnvSampler, ChiSquareNonSquareRotatedMap) {
  auto map = make_map(
      15, 11, [](int i, int j) { return Vec3(0.1f + float((i * 7 + j * 3) % 5), 1, 0.5f); }, 37.0f);
  expect_sampler_matches_pdf(map, 400000, "non-square, rotated 37 deg");
}

TEST(ClassicEnvSampler, PdfIntegratesToOneOverTheSphere) {
  for (float rot : {0.0f, 90.0f, 13.0f}) {
    auto sun = make_map(
        64, 32, [](int i, int j) { return (i == 40 && j == 9) ? Vec3(1e4f) : Vec3(0.2f + 0.01f * j); }, rot);
    ClassicEnvSampler s(sun);
    double integral = integrate_pdf_over_sphere(s, 64, 32, rot, 5);
    EXPECT_NEAR(integral, 1.0, 1e-4) << "rotation " << rot;
  }
}

TEST(ClassicEnvSampler, AllBlackMapHasNoSamplesAndZeroPdf) {
  auto map = make_map(8, 4, [](int, int) { return Vec3(0); });
  ClassicEnvSampler s(map);
  EnvSample es;
  EXPECT_FALSE(s.sample_direction(12345, 0.5f, 0.5f, es));
  EXPECT_EQ(s.pdf_direction(Vec3(0, 1, 0)), 0.0f);
}

TEST(EnvironmentMap, NonFiniteAndNegativeTexelsAreZeroedAndCounted) {
  clear_recent_warnings();
  auto map = make_map(8, 4, [](int i, int j) {
    if (i == 1 && j == 1) return Vec3(NAN, 1, 1);
    if (i == 2 && j == 1) return Vec3(INFINITY, 1, 1);
    if (i == 3 && j == 2) return Vec3(-1, 1, 1);
    return Vec3(1);
  });
  EXPECT_EQ(map.sanitized_texels(), 3u);
  EXPECT_EQ(map.texel(1, 1).x, 0.0f);
  EXPECT_EQ(map.texel(2, 1).x, 0.0f);
  EXPECT_EQ(map.texel(3, 2).x, 0.0f);
  EXPECT_EQ(map.texel(3, 2).y, 1.0f);
}

TEST(EnvironmentMap, DirectionsMapToTheTexelsOfTheConvention) {
  // docs/method/algorithm.md §1: +X at the image centre, -Z at s = 0.25, +Z at s = 0.75, +Y row 0.
  auto map = make_map(8, 4, [](int, int) { return Vec3(1); });
  int x, y;
  map.texel_of({1, 0.01f, 0}, x, y);
  EXPECT_EQ(x, 4);
  EXPECT_EQ(y, 1);
  map.texel_of({0, 0.01f, -1}, x, y);
  EXPECT_EQ(x, 2);
  map.texel_of({0, 0.01f, 1}, x, y);
  EXPECT_EQ(x, 6);
  map.texel_of({-1, -0.01f, 0.001f}, x, y);
  EXPECT_EQ(x, 7);
  EXPECT_EQ(y, 2);
  map.texel_of({0, 1, 0}, x, y);
  EXPECT_EQ(y, 0);
  map.texel_of({0, -1, 0}, x, y);
  EXPECT_EQ(y, 3);
  // Rotation by +90 degrees about +Y moves the content at +X to -Z.
  auto rotated = make_map(
      8, 4, [](int, int) { return Vec3(1); }, 90.0f);
  rotated.texel_of({0, 0.01f, -1}, x, y);
  EXPECT_EQ(x, 4);
}
