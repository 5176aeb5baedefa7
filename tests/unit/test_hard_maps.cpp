// Hard environment maps (ALGORITHM.md §2, §8): why the SAT is integer, huge dynamic range, degenerate sizes.
#include <gtest/gtest.h>

#include <cmath>

#include "common/env/classic_env_sampler.h"
#include "common/lightgrid/env_tiles.h"
#include "common/sampling/rng.h"

using namespace envgrid;

namespace {
// A sky of 1 with a small disk `ratio` times brighter.
EnvironmentMap sun_map(int w, int h, float ratio, int sun_x, int sun_y, int radius) {
  std::vector<Vec3> t(size_t(w) * h, Vec3(1));
  for (int y = std::max(0, sun_y - radius); y <= std::min(h - 1, sun_y + radius); ++y)
    for (int x = sun_x - radius; x <= sun_x + radius; ++x) {
      int xx = ((x % w) + w) % w;
      if ((x - sun_x) * (x - sun_x) + (y - sun_y) * (y - sun_y) <= radius * radius) t[size_t(y) * w + xx] = Vec3(ratio);
    }
  return EnvironmentMap(w, h, std::move(t));
}
}  // namespace

TEST(HardMaps, IntegerSatIsExactWhereAFloatSatIsNot) {
  const int W = 4096, H = 2048;
  EnvironmentMap map = sun_map(W, H, 1e6f, 1000, 500, 3);
  // What a float32 SAT of the same weights gives for single texels (the reason the SAT is integer).
  std::vector<float> fsat(size_t(W + 1) * (H + 1), 0.0f);
  for (int y = 0; y < H; ++y) {
    float row = 0;
    for (int x = 0; x < W; ++x) {
      row += float(luminance(map.texel(x, y)) * map.texel_solid_angle(y));
      fsat[size_t(y + 1) * (W + 1) + x + 1] = fsat[size_t(y) * (W + 1) + x + 1] + row;
    }
  }
  auto fat = [&](int x, int y) { return fsat[size_t(y) * (W + 1) + x]; };
  size_t float_wrong = 0, int_wrong = 0, checked = 0;
  PixelRng rng(1, 2, 3, 4);
  for (int k = 0; k < 20000; ++k) {
    int x = int(rng.next_float() * W), y = H / 2 + int(rng.next_float() * (H / 2));  // lower half, far from the sun
    float single = fat(x + 1, y + 1) - fat(x, y + 1) - fat(x + 1, y) + fat(x, y);
    ++checked;
    if (!(single > 0)) ++float_wrong;
    if (map.sat().texel(x, y) == 0) ++int_wrong;
  }
  EXPECT_EQ(int_wrong, 0u) << "every texel with radiance must stay reachable";
  // The demonstration: most single-texel sums of the float SAT are 0 or negative here.
  EXPECT_GT(float_wrong, checked / 4) << float_wrong << " of " << checked;
  // Integer rectangle sums are exact: the whole map equals the sum of its rows.
  uint64_t rows = 0;
  for (int y = 0; y < H; ++y) rows += map.sat().rect_sum({0, y, W, y + 1});
  EXPECT_EQ(rows, map.sat().total());
}

TEST(HardMaps, HugeDynamicRangeSamplesCleanly) {
  for (float ratio : {1e5f, 1e7f}) {
    EnvironmentMap map = sun_map(4096, 2048, ratio, 2048, 600, 2);
    ClassicEnvSampler s(map);
    PixelRng rng(7, 0, 0, 0);
    size_t in_sun = 0;
    for (int k = 0; k < 200000; ++k) {
      EnvSample es;
      ASSERT_TRUE(s.sample_direction(rng.next_u64(), rng.next_float(), rng.next_float(), es));
      ASSERT_TRUE(std::isfinite(es.pdf) && es.pdf > 0);
      ASSERT_TRUE(is_finite(es.direction));
      if (es.radiance.x > 2) ++in_sun;
    }
    // The share of samples in the sun is its share of the integer weights (binomial, 5 sigma).
    double p_sun = 0;
    for (int y = 0; y < map.height(); ++y)
      for (int x = 0; x < map.width(); ++x)
        if (map.texel(x, y).x > 2) p_sun += double(map.sat().texel(x, y)) / map.sat().total();
    const double n = 200000, sigma = std::sqrt(n * p_sun * (1 - p_sun));
    EXPECT_NEAR(double(in_sun), n * p_sun, 5 * sigma) << "ratio " << ratio;
    EXPECT_LT(in_sun, 200000u) << "the sky must stay reachable";
    // sum of q / Q over texels is 1 exactly in integers, so sum(pdf x dOmega) is 1 to rounding.
    double sum = 0;
    for (int y = 0; y < map.height(); y += 1)
      for (int x = 0; x < map.width(); x += 1) sum += double(s.texel_pdf(x, y)) * map.texel_solid_angle(y);
    EXPECT_NEAR(sum, 1.0, 1e-6) << "ratio " << ratio;
  }
}

TEST(HardMaps, DegenerateSizesAndEnergies) {
  struct Case { int w, h; float value; };
  for (Case c : {Case{1, 1, 1.0f}, Case{64, 1, 2.0f}, Case{1, 32, 3.0f}, Case{33, 17, 1e-30f}}) {
    EnvironmentMap map(c.w, c.h, std::vector<Vec3>(size_t(c.w) * c.h, Vec3(c.value)));
    ClassicEnvSampler s(map);
    EnvTiles tiles(map, 32, 16);  // more tiles than texels: empty tiles have weight 0
    uint64_t tile_sum = 0;
    for (int t = 0; t < tiles.count(); ++t) tile_sum += tiles.sum(t);
    EXPECT_EQ(tile_sum, tiles.total());
    PixelRng rng(3, 0, 0, 0);
    for (int k = 0; k < 2000; ++k) {
      EnvSample es;
      ASSERT_TRUE(s.sample_direction(rng.next_u64(), rng.next_float(), rng.next_float(), es)) << c.w << "x" << c.h;
      ASSERT_TRUE(std::isfinite(es.pdf) && es.pdf > 0) << c.w << "x" << c.h;
      ASSERT_NEAR(s.pdf_direction(es.direction), es.pdf, 1e-3f * es.pdf);
    }
  }
}
