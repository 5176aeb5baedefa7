// Hard environment maps (docs/method/algorithm.md §2, §8): why the SAT is integer, huge dynamic range, degenerate
// sizes.
#include <gtest/gtest.h>

#include <cmath>

#include "common/env/classic_env_sampler.h"
#include "common/lightgrid/env_tiles.h"
#include "common/lightgrid/light_grid.h"
#include "common/sampling/quantize.h"
#include "common/sampling/rng.h"
#include "tests/unit/stats.h"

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

// Five cells over the map's tiles: classic fallback (learned nothing), one-hot on the sun's tile, one-hot on
// a sky tile, one huge and one tiny value (no defensive mix), every tile random.
LightGrid hard_cells(const EnvTiles& tiles, int sun_tile, int sky_tile) {
  const int T = tiles.count();
  std::vector<double> w(5 * size_t(T), 0.0), fallback(T);
  for (int t = 0; t < T; ++t) fallback[t] = tiles.sum(t);
  w[1 * size_t(T) + sun_tile] = 1.0;
  w[2 * size_t(T) + sky_tile] = 1.0;
  w[3 * size_t(T) + sun_tile] = 1e300;
  w[3 * size_t(T) + sky_tile] = 1e-300;
  PixelRng rng(17, 0, 0, 0);
  for (int t = 0; t < T; ++t) w[4 * size_t(T) + t] = rng.next_float();
  return LightGrid::from_weights({5, 1}, T, w, fallback, 0.0);
}

// A million directions from one sampler: each finite and of unit length, with a finite positive pdf that
// pdf_direction gives back exactly for the direction, inside the texel (so the tile) it was drawn from.
// `tile_of` receives the tile of every sample; chi-square over tiles against `expected_tile_share`.
template <class SampleFn, class PdfFn>
void sweep(const EnvironmentMap& map, const EnvTiles& tiles, int n, SampleFn sample, PdfFn pdf,
           const std::vector<double>& expected_tile_share, int only_tile, const std::string& label) {
  std::vector<double> obs(tiles.count(), 0), exp(tiles.count(), 0);
  for (int t = 0; t < tiles.count(); ++t) exp[t] = n * expected_tile_share[t];
  PixelRng rng(23, uint32_t(map.width()), uint32_t(only_tile + 1), 0);
  size_t bad = 0, pdf_differs = 0, outside = 0;
  for (int k = 0; k < n; ++k) {
    EnvSample es;
    uint64_t bits = rng.next_u64();
    float u1 = rng.next_float(), u2 = rng.next_float();
    if (!sample(bits, u1, u2, es)) {
      ++bad;
      continue;
    }
    const float len = length(es.direction);
    if (!is_finite(es.direction) || std::abs(len - 1) > 1e-5f || !(es.pdf > 0) || !std::isfinite(es.pdf) ||
        !is_finite(es.radiance())) {
      ++bad;
      continue;
    }
    if (pdf(es.direction) != es.pdf) ++pdf_differs;
    int x, y;
    map.texel_of(es.direction, x, y);
    const int t = tiles.tile_of_texel(x, y);
    if (only_tile >= 0 && t != only_tile) ++outside;
    obs[t] += 1;
  }
  EXPECT_EQ(bad, 0u) << label << ": failed, NaN, Inf or zero-pdf samples";
  EXPECT_EQ(pdf_differs, 0u) << label << ": pdf_direction differs from the sample's pdf";
  EXPECT_EQ(outside, 0u) << label << ": directions outside their tile";
  auto r = envgrid::test::chi_square(obs, exp);
  EXPECT_EQ(r.outside_mass, 0) << label;
  EXPECT_GT(r.p_value, 1e-4) << label << " " << r.summary();
}

// Every check of the issue on one hard map, for the classic sampler and every kind of adaptive cell.
void check_hard_map(const EnvironmentMap& map, const std::string& label, int n) {
  const int W = map.width(), H = map.height();
  const SummedAreaTable& sat = map.sat();
  // Reachability, sum(pdf dOmega) = 1, and what the round-up to one count costs (samples spent on texels
  // beyond their true share: the sampler's efficiency loss).
  double weight_sum = 0;
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) weight_sum += double(luminance(map.texel(x, y))) * map.texel_solid_angle(y);
  const double scale = quantization_scale(weight_sum, size_t(W) * H);
  ClassicEnvSampler classic(map);
  size_t unreachable = 0, bumped = 0;
  double pdf_sum = 0, excess = 0;
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      const double w = double(luminance(map.texel(x, y))) * map.texel_solid_angle(y);
      const uint32_t q = sat.texel(x, y);
      if (w > 0 && q == 0) ++unreachable;
      if (w > 0 && w * scale < 1) {
        ++bumped;
        excess += q - w * scale;
      }
      pdf_sum += double(classic.texel_pdf(x, y)) * map.texel_solid_angle(y);
    }
  EXPECT_EQ(unreachable, 0u) << label;
  EXPECT_NEAR(pdf_sum, 1.0, 1e-6) << label;
  const double waste = excess / double(sat.total());
  EXPECT_LT(waste, 1e-3) << label;
  std::printf("[hard map] %s: %zu texels rounded up to one count, %.3g of the samples spent beyond their share\n",
              label.c_str(), bumped, waste);

  EnvTiles tiles(map, 32, 16);
  int sun_tile = 0;
  for (int t = 0; t < tiles.count(); ++t)
    if (tiles.sum(t) > tiles.sum(sun_tile)) sun_tile = t;
  int sky_tile = (sun_tile + tiles.count() / 2 + 5) % tiles.count();
  while (tiles.sum(sky_tile) == 0 || sky_tile == sun_tile) sky_tile = (sky_tile + 1) % tiles.count();
  std::vector<double> classic_share(tiles.count());
  for (int t = 0; t < tiles.count(); ++t) classic_share[t] = double(tiles.sum(t)) / tiles.total();
  sweep(
      map, tiles, n,
      [&](uint64_t b, float u1, float u2, EnvSample& es) { return classic.sample_direction(b, u1, u2, es); },
      [&](Vec3 d) { return classic.pdf_direction(d); }, classic_share, -1, label + " classic");

  LightGrid grid = hard_cells(tiles, sun_tile, sky_tile);
  ClassicEnvSampler classic_of_map(map);
  AdaptiveEnvSampler adaptive(map, tiles, grid, CellMapper(), classic_of_map);
  const char* kinds[] = {"fallback cell", "one-hot sun cell", "one-hot sky cell", "huge+tiny cell", "full cell"};
  for (int cell = 0; cell < 5; ++cell) {
    std::vector<double> share(tiles.count());
    // A cell that learned nothing samples classic (it has no counts of its own).
    for (int t = 0; t < tiles.count(); ++t)
      share[t] =
          grid.samples_classic(cell) ? classic_share[t] : double(grid.tile_count(cell, t)) / grid.cell_total(cell);
    const int only = cell == 1 || cell == 3 ? sun_tile : cell == 2 ? sky_tile : -1;
    if (cell == 3) {
      ASSERT_EQ(grid.tile_count(cell, sky_tile), 0u) << "1e-300 next to 1e300 quantises to zero";
    }
    sweep(
        map, tiles, n / 4,
        [&](uint64_t b, float u1, float u2, EnvSample& es) { return adaptive.sample_in_cell(cell, b, u1, u2, es); },
        [&](Vec3 d) { return adaptive.pdf_in_cell(cell, d); }, share, only, label + " adaptive " + kinds[cell]);
  }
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
      if (es.radiance().x > 2) ++in_sun;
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
  struct Case {
    int w, h;
    float value;
  };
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

// The hard maps at 4k and 8k: suns 1e5 and 1e7 brighter than the sky, in the middle, on the pole
// and across the seam. (16k is HardMapsLarge below.)
TEST(HardMaps, SunMapsAtFourAndEightKOnThePoleAndTheSeam) {
  struct Case {
    int w, h;
    float ratio;
    int sx, sy;
    const char* where;
  };
  for (Case c : {Case{4096, 2048, 1e5f, 1500, 700, "middle"}, Case{4096, 2048, 1e7f, 77, 0, "pole"},
                 Case{4096, 2048, 1e7f, 0, 1024, "seam"}, Case{8192, 4096, 1e7f, 3000, 1200, "middle"},
                 Case{8192, 4096, 1e5f, 500, 4095, "south pole"}}) {
    EnvironmentMap map = sun_map(c.w, c.h, c.ratio, c.sx, c.sy, 2);
    check_hard_map(map,
                   std::to_string(c.w) + "x" + std::to_string(c.h) + " sun " +
                       std::to_string(int(std::log10(c.ratio))) + " decades " + c.where,
                   1000000);
  }
}

TEST(HardMapsLarge, SixteenKSunMap) {
  EnvironmentMap map = sun_map(16384, 8192, 1e7f, 9000, 3, 2);
  check_hard_map(map, "16384x8192 sun 7 decades near the pole", 1000000);
}

// A single bright texel, a map with an exactly zero half, and an all-black map, in every cell kind.
TEST(HardMaps, SingleTexelHalfBlackAndBlackMaps) {
  {
    std::vector<Vec3> t(512 * 256, Vec3(0));
    t[100 * 512 + 300] = Vec3(1e9f);
    EnvironmentMap map(512, 256, std::move(t));
    ClassicEnvSampler classic(map);
    EnvTiles tiles(map, 32, 16);
    const int tile = tiles.tile_of_texel(300, 100);
    LightGrid grid = hard_cells(tiles, tile, tile);
    ClassicEnvSampler classic_of_map(map);
    AdaptiveEnvSampler adaptive(map, tiles, grid, CellMapper(), classic_of_map);
    PixelRng rng(1, 0, 0, 0);
    for (int k = 0; k < 20000; ++k) {
      EnvSample es;
      uint64_t b = rng.next_u64();
      float u1 = rng.next_float(), u2 = rng.next_float();
      ASSERT_TRUE(classic.sample_direction(b, u1, u2, es));
      int x, y;
      map.texel_of(es.direction, x, y);
      ASSERT_TRUE(x == 300 && y == 100) << x << "," << y;
      for (int cell : {0, 1, 4}) {
        ASSERT_TRUE(adaptive.sample_in_cell(cell, b, u1, u2, es)) << cell;
        map.texel_of(es.direction, x, y);
        ASSERT_TRUE(x == 300 && y == 100) << "cell " << cell;
        ASSERT_EQ(es.pdf, classic.texel_pdf(300, 100)) << "one tile holds all the energy";
      }
    }
  }
  {
    std::vector<Vec3> t(256 * 128, Vec3(2));
    for (size_t k = 0; k < t.size() / 2; ++k) t[k] = Vec3(0);  // the upper hemisphere is black
    EnvironmentMap map(256, 128, std::move(t));
    check_hard_map(map, "256x128 upper half black", 400000);
    EnvTiles tiles(map, 32, 16);
    LightGrid grid = hard_cells(tiles, tiles.count() - 1, tiles.count() - 3);
    ClassicEnvSampler classic_of_map(map);
    AdaptiveEnvSampler adaptive(map, tiles, grid, CellMapper(), classic_of_map);
    ClassicEnvSampler classic(map);
    for (int cell = 0; cell < 5; ++cell)
      for (int x = 0; x < 256; x += 7) {
        Vec3 up = map.direction_in_texel(x, 10, 0.5f, 0.5f);
        EXPECT_EQ(adaptive.pdf_in_cell(cell, up), 0.0f) << "black tiles stay impossible, mix or not";
        EXPECT_EQ(classic.pdf_direction(up), 0.0f);
      }
  }
  {
    EnvironmentMap map(64, 32, std::vector<Vec3>(64 * 32, Vec3(0)));
    EnvTiles tiles(map, 32, 16);
    LightGrid grid = hard_cells(tiles, 0, 1);
    ClassicEnvSampler classic_of_map(map);
    AdaptiveEnvSampler adaptive(map, tiles, grid, CellMapper(), classic_of_map);
    EnvSample es;
    for (int cell = 0; cell < 5; ++cell) {
      EXPECT_FALSE(adaptive.sample_in_cell(cell, 123, 0.5f, 0.5f, es));
      EXPECT_EQ(adaptive.pdf_in_cell(cell, Vec3(0, 1, 0)), 0.0f);
    }
  }
}
