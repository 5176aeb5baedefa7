// The O(1) sampling tables (issue: the adaptive sampler at the cost of the classic one): integer alias
// tables that give each index exactly its count's share, the tile texel tables against the SAT's pdf,
// classic cells that render bit for bit as the classic sampler, the classic choice that learning noise
// cannot fool, and rounds that stop the same way for any thread count and any split into parts.
#include <gtest/gtest.h>

#include <cstring>
#include <numeric>

#include "common/lightgrid/adaptive_light.h"
#include "common/lightgrid/learn_part_blob.h"
#include "common/lightgrid/tile_texel_sampler.h"
#include "common/render/renderer.h"
#include "common/sampling/alias_table.h"
#include "common/sampling/rng.h"
#include "common/scene/demo_scene.h"
#include "common/scene/gltf_writer.h"
#include "common/util/sha256.h"
#include "tests/unit/fixtures.h"
#include "tests/unit/stats.h"

using namespace envgrid;
using namespace envgrid::test;

namespace {

// The exact probability mass the buckets give index i, times n x total: its own bucket's threshold
// plus the remainder of every bucket that aliases to it.
std::vector<uint64_t> alias_mass(const AliasTable& t) {
  std::vector<uint64_t> mass(t.size(), 0);
  for (size_t b = 0; b < t.size(); ++b) {
    const AliasBucket& k = t.buckets()[b];
    mass[b] += k.threshold;
    mass[k.alias] += uint64_t(t.total()) - k.threshold;
  }
  return mass;
}

std::vector<std::vector<uint32_t>> count_cases() {
  std::vector<std::vector<uint32_t>> cases;
  cases.push_back({7});                            // one entry
  cases.push_back(std::vector<uint32_t>(512, 0));  // one-hot
  cases.back()[311] = 4000000000u;
  cases.push_back({0, 0, 5, 0, 1, 0, 0, 9});              // zeros between
  cases.push_back(std::vector<uint32_t>(512, 8388607u));  // full and equal: total near 2^32
  cases.push_back({4294967000u, 1, 1, 1, 1, 1});          // one huge, many tiny
  PixelRng rng(3, 0, 0, 0);
  std::vector<uint32_t> random(1000);
  for (auto& c : random) c = rng.next_float() < 0.3f ? 0 : uint32_t(rng.next_float() * 4e6f);
  cases.push_back(random);
  return cases;
}

// The demo room with a small analytic sky, its classic sampler and 32 x 16 tiles.
struct DemoFrame {
  std::unique_ptr<Scene> scene;
  EnvironmentMap env{128, 64, make_sun_sky_texels(128, 64)};
  ClassicEnvSampler classic{env};
  EnvTiles tiles{env, 32, 16};
  explicit DemoFrame(const std::string& name) : scene(load_gltf_scene(write_demo_scene(temp_dir(name).string()))) {}
};

}  // namespace

TEST(AliasTable, EveryIndexGetsExactlyItsCountsShare) {
  for (const auto& counts : count_cases()) {
    const AliasTable t(counts);
    const auto mass = alias_mass(t);
    for (size_t i = 0; i < counts.size(); ++i)
      ASSERT_EQ(mass[i], uint64_t(counts[i]) * counts.size()) << "index " << i << " of " << counts.size();
  }
  const AliasTable empty(std::vector<uint32_t>(16, 0));
  AliasDraw draw{99, 99};
  EXPECT_FALSE(empty.sample(12345, draw));
  EXPECT_EQ(draw.index, 99u);
}

TEST(AliasTable, ChiSquareOfDrawsAgainstCounts) {
  for (const auto& counts : count_cases()) {
    const AliasTable t(counts);
    const int n = 400000;
    std::vector<double> obs(counts.size(), 0), exp(counts.size(), 0);
    for (size_t i = 0; i < counts.size(); ++i) exp[i] = n * double(counts[i]) / t.total();
    PixelRng rng(9, uint32_t(counts.size()), 0, 0);
    for (int k = 0; k < n; ++k) {
      AliasDraw d;
      ASSERT_TRUE(t.sample(rng.next_u64(), d));
      ASSERT_EQ(d.count, counts[d.index]) << "the bucket's count is not the drawn index's";
      obs[d.index] += 1;
    }
    const auto r = chi_square(obs, exp);
    EXPECT_EQ(r.outside_mass, 0) << counts.size() << ": an index of count 0 was drawn";
    EXPECT_GT(r.p_value, 1e-4) << counts.size() << " " << r.summary();
  }
}

// Texels inside tiles of every shape: 1 texel, whole map rows, the usual tiles, on a map with black
// texels, a sun and a zero tile.
TEST(TileTexelSampler, ChiSquareAgainstTheSatsCountsInEveryTileShape) {
  const int W = 64, H = 32;
  std::vector<Vec3> t(W * H);
  PixelRng rng(4, 0, 0, 0);
  for (auto& v : t) v = rng.next_float() < 0.2f ? Vec3(0) : Vec3(0.1f + rng.next_float());
  t[5 * W + 40] = Vec3(1e6f);
  for (int y = 24; y < 32; ++y)
    for (int x = 0; x < 16; ++x) t[y * W + x] = Vec3(0);  // tile (0, 3) of 4 x 4 is black
  const EnvironmentMap map(W, H, std::move(t));
  struct Shape {
    int u, v;
    const char* name;
  };
  for (const Shape s : {Shape{W, H, "1-texel tiles"}, Shape{1, H, "whole-row tiles"}, Shape{4, 4, "16x8 tiles"},
                        Shape{3, 5, "uneven tiles"}}) {
    const EnvTiles tiles(map, s.u, s.v);
    const TileTexelSampler sampler(map, tiles);
    PixelRng draw(6, uint32_t(s.u), uint32_t(s.v), 0);
    int checked = 0;
    for (int tile = 0; tile < tiles.count(); tile += std::max(1, tiles.count() / 12)) {
      const TexelRect r = tiles.rect(tile);
      int x = -1, y = -1;
      if (tiles.sum(tile) == 0) {
        uint32_t count;
        EXPECT_FALSE(sampler.sample(tile, draw.next_u64(), x, y, count)) << s.name << " tile " << tile;
        continue;
      }
      const int n = 20000 + 40 * (r.x1 - r.x0) * (r.y1 - r.y0);
      std::vector<double> obs(W * H, 0), exp(W * H, 0);
      for (int yy = r.y0; yy < r.y1; ++yy)
        for (int xx = r.x0; xx < r.x1; ++xx) exp[yy * W + xx] = n * double(map.sat().texel(xx, yy)) / tiles.sum(tile);
      for (int k = 0; k < n; ++k) {
        uint32_t count = 0;
        ASSERT_TRUE(sampler.sample(tile, draw.next_u64(), x, y, count));
        ASSERT_TRUE(x >= r.x0 && x < r.x1 && y >= r.y0 && y < r.y1) << s.name << ": outside its tile";
        ASSERT_EQ(count, map.sat().texel(x, y)) << s.name << ": the bucket's count is not the SAT's";
        obs[y * W + x] += 1;
      }
      const auto c = chi_square(obs, exp);
      EXPECT_EQ(c.outside_mass, 0) << s.name << " tile " << tile << ": a zero texel drawn";
      EXPECT_GT(c.p_value, 1e-4) << s.name << " tile " << tile << " " << c.summary();
      ++checked;
    }
    EXPECT_GT(checked, 3) << s.name;
  }
}

// A million draws over one-hot, empty, zero-tile and random cells: each sample's pdf is pdf_direction's
// for its direction, bit for bit (an unrotated and a rotated map).
TEST(AdaptiveSampler, SamplePdfEqualsPdfDirectionBitForBitOnAMillionDirections) {
  for (float rotation : {0.0f, 37.0f}) {
    const int W = 256, H = 128;
    std::vector<Vec3> t(make_sun_sky_texels(W, H));
    const EnvironmentMap map(W, H, std::move(t), rotation);
    const ClassicEnvSampler classic(map);
    const EnvTiles tiles(map, 32, 16);
    const int T = tiles.count();
    std::vector<double> w(4 * size_t(T), 0.0), fallback(T);
    for (int k = 0; k < T; ++k) fallback[k] = tiles.sum(k);
    w[0 * T + 100] = 1;                                       // one-hot
    for (int k = 0; k < T; k += 3) w[2 * T + k] = 1 + k % 7;  // zero tiles between
    PixelRng rng(8, 0, 0, 0);
    for (int k = 0; k < T; ++k) w[3 * T + k] = rng.next_float();
    const LightGrid grid = LightGrid::from_weights({4, 1}, T, w, fallback, 0.0);
    const AdaptiveEnvSampler s(map, tiles, grid, CellMapper(), classic);
    size_t differs = 0, drawn = 0;
    for (int k = 0; k < 1000000; ++k) {
      const int cell = k % 4;
      EnvSample es;
      if (!s.sample_in_cell(cell, rng.next_u64(), rng.next_float(), rng.next_float(), es)) continue;
      ++drawn;
      if (s.pdf_in_cell(cell, es.direction) != es.pdf) ++differs;
    }
    EXPECT_EQ(drawn, 1000000u);
    EXPECT_EQ(differs, 0u) << "rotation " << rotation;
  }
}

// Two cells split the image at its centre column (azimuth < 0 and > 0): the left one marked classic.
// Direct light only, so a pixel reads only its camera hit's cell: the left half renders bit for bit as
// the classic sampler, the right half does not.
TEST(AdaptiveSampler, ClassicCellRendersBitIdenticallyToTheClassicSampler) {
  const DemoFrame f("classic_cells");
  const Scene* scene = f.scene.get();
  const EnvironmentMap& env = f.env;
  const ClassicEnvSampler& classic = f.classic;
  const EnvTiles& tiles = f.tiles;
  const int T = tiles.count();
  std::vector<double> w(2 * size_t(T)), fallback(T);
  PixelRng rng(2, 0, 0, 0);
  for (int k = 0; k < T; ++k) {
    fallback[k] = tiles.sum(k);
    w[k] = w[T + k] = 0.01 + rng.next_float();
  }
  const LightGrid grid = LightGrid::from_weights({2, 1}, T, w, fallback, 0.2, {1, 0});
  ASSERT_EQ(grid.mode(0), CellMode::classic_chosen);
  ASSERT_EQ(grid.mode(1), CellMode::learned);
  const Camera& cam = scene->cameras[0];
  const AdaptiveEnvSampler adaptive(env, tiles, grid, CellMapper(cam, grid.grid()), classic);
  const int W = 48, H = 32;
  RenderJob job = frame_job(*scene, cam, env, classic, W, H, 8, 0, 5);
  const Image reference = checked_render_frame(job, 16, 2);
  job.sampler = SamplerKind::adaptive;
  job.adaptive = &adaptive;
  const Image img = checked_render_frame(job, 8, 1);
  size_t left_differs = 0, right_differs = 0;
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      if (x == W / 2 - 1 || x == W / 2) continue;  // the centre columns straddle the cell edge
      const size_t i = (size_t(y) * W + x) * 4;
      const bool same = std::memcmp(&img.rgba[i], &reference.rgba[i], 3 * sizeof(float)) == 0;
      (x < W / 2 ? left_differs : right_differs) += !same;
    }
  EXPECT_EQ(left_differs, 0u) << "pixels of the classic cell differ from the classic sampler";
  EXPECT_GT(right_differs, size_t(W * H / 16))
      << "the learned cell must sample differently (else the test sees nothing)";
}

// Halves of the rounds that are independent draws from the classic distribution itself must mostly choose
// classic even with few samples (noise is no gain: the estimate is unbiased, where the sums' own
// second moment would read 4-samples noise as a 100x gain); cosine-weighted halves keep the learned one.
TEST(Learning, ClassicChoiceIsNotFooledByLearningNoise) {
  const int T = 512, per_kind = 200;
  std::vector<double> classic(T);
  PixelRng rng(12, 0, 0, 0);
  double sum = 0;
  for (int t = 0; t < T; ++t) sum += classic[t] = 0.2 + rng.next_float() + (t == 77 ? 50.0 : 0.0);
  for (auto& c : classic) c /= sum;
  std::vector<double> cdf(T);
  std::partial_sum(classic.begin(), classic.end(), cdf.begin());
  std::vector<double> flat(T, 1.0), cosine(T);
  for (int t = 0; t < T; ++t) cosine[t] = std::max(0.0, std::cos(M_PI * (t / 32) / 16.0));  // upper rows only
  struct Kind {
    int samples;
    const std::vector<double>* shape;
  };
  const Kind kinds[] = {{4, &flat}, {30, &flat}, {3000, &flat}, {300, &cosine}, {3000, &cosine}};
  const int K = 5, cells = K * per_kind;
  std::vector<double> even(size_t(cells) * T, 0), odd(size_t(cells) * T, 0);
  double naive_4 = 0;
  for (int c = 0; c < cells; ++c) {
    const Kind& k = kinds[c / per_kind];
    for (auto* half : {&even, &odd})
      for (int n = 0; n < k.samples; ++n) {
        // A sample from classic, weighted by the shape (learning's importance-weighted sums).
        const int t =
            std::min(T - 1, int(std::lower_bound(cdf.begin(), cdf.end(), rng.next_float() * cdf.back()) - cdf.begin()));
        (*half)[size_t(c) * T + t] += (*k.shape)[t];
      }
    if (c < per_kind) {  // what the combined sums' own second moment would estimate
      double m = 0, s2 = 0;
      for (int t = 0; t < T; ++t) s2 += even[size_t(c) * T + t] + odd[size_t(c) * T + t];
      for (int t = 0; t < T; ++t) {
        const double f = (even[size_t(c) * T + t] + odd[size_t(c) * T + t]) / s2;
        m += f * f / classic[t];
      }
      naive_4 += m / per_kind;
    }
  }
  const auto chosen = choose_classic_cells(even, odd, classic, cells, T, 1.1);
  auto share = [&](int kind) {
    return double(std::count(chosen.begin() + kind * per_kind, chosen.begin() + (kind + 1) * per_kind, 1)) / per_kind;
  };
  EXPECT_GT(naive_4, 20.0) << "the naive estimate must see a large false gain, or the test sees nothing";
  EXPECT_GT(share(0), 0.9) << "4 samples from classic";
  EXPECT_GT(share(1), 0.5) << "30 samples from classic (a majority: the estimate is unbiased, not noise-free)";
  EXPECT_GT(share(2), 0.95) << "3000 samples from classic";
  EXPECT_LT(share(3), 0.05) << "300 cosine-weighted samples";
  EXPECT_EQ(share(4), 0.0) << "3000 cosine-weighted samples";
  const auto never = choose_classic_cells(even, odd, classic, cells, T, 0.0);
  EXPECT_EQ(std::count(never.begin(), never.end(), 1), 0) << "0 turns the choice off";
}

// Early stopping from integer sums only: the same rounds and blob bytes for 1 and 2 threads and for every
// round split into 1, 3 and 8 parts; a lower threshold learns more rounds, 0 learns all.
TEST(Learning, EarlyStopIsDeterministicForThreadsAndParts) {
  const auto dir = temp_dir("early_stop");
  auto scene = load_gltf_scene(write_demo_scene(dir.string()));
  write_env_exr((dir / "sky.exr").string(), 128, 64, make_sun_sky_texels(128, 64));
  const EnvironmentMap env = EnvironmentMap::load((dir / "sky.exr").string());
  const ClassicEnvSampler classic(env);
  const std::string env_digest = sha256_file((dir / "sky.exr").string());
  const Camera& cam = scene->cameras[0];
  const int W = 32, H = 24;
  LearnSettings ls;
  ls.paths = 40000;
  ls.max_depth = 2;
  ls.grid = {20, 10};
  ls.stop_change = 0.12;
  const AdaptiveLight one = AdaptiveLight::learn(*scene, cam, W, H, env, classic, env_digest, ls, 1);
  const AdaptiveLight two = AdaptiveLight::learn(*scene, cam, W, H, env, classic, env_digest, ls, 2);
  EXPECT_GE(one.stats.rounds, kLearnMinRounds);
  EXPECT_LT(one.stats.rounds, kLearnRounds) << "the threshold must stop this frame early, or the test sees nothing";
  EXPECT_EQ(one.stats.rounds, two.stats.rounds);
  ASSERT_EQ(one.blob, two.blob);
  const GridProvenance prov = make_provenance(ls, env, W, H, scene->digest, env_digest, cam);
  const EnvTiles tiles(env, ls.tiles_u, ls.tiles_v);
  for (int per_round : {1, 3, 8}) {
    const auto cuts = round_part_cuts(ls.paths, per_round);
    std::vector<std::vector<uint8_t>> parts;
    for (size_t k = 0; k + 1 < cuts.size(); ++k)
      parts.push_back(serialize_learn_part(
          learn_partial(*scene, cam, W, H, env, classic, tiles, ls, cuts[k], cuts[k + 1], 1 + int(k % 2)), prov));
    std::reverse(parts.begin(), parts.end());
    const AdaptiveLight merged =
        AdaptiveLight::finish(merge_learn_parts(parts, {}, prov, ls, tiles), ls, prov, *scene, env, cam, W, H);
    EXPECT_EQ(merged.stats.rounds, one.stats.rounds) << per_round << " parts a round";
    EXPECT_TRUE(merged.blob == one.blob) << per_round << " parts a round";
    if (per_round == 3) {
      // The server's question after each round: stop exactly where the one-pass learner stopped.
      for (int r = 1; r <= one.stats.rounds; ++r) {
        std::vector<std::vector<uint8_t>> first;
        for (size_t k = 0; k + 1 < cuts.size(); ++k)
          if (cuts[k + 1] <= learn_round_begin(ls.paths, r)) first.push_back(parts[parts.size() - 1 - k]);
        EXPECT_EQ(learning_stops_after(first, ls), r == one.stats.rounds) << "after round " << r;
      }
    }
  }
  LearnSettings all = ls;
  all.stop_change = 0;
  const AdaptiveLight every = AdaptiveLight::learn(*scene, cam, W, H, env, classic, env_digest, all, 2);
  EXPECT_EQ(every.stats.rounds, kLearnRounds);
  LearnSettings lower = ls;
  lower.stop_change = 0.02;
  const AdaptiveLight more = AdaptiveLight::learn(*scene, cam, W, H, env, classic, env_digest, lower, 2);
  EXPECT_GT(more.stats.rounds, one.stats.rounds);
}

// A round of a budget below one path per pixel still samples the whole frame: the first round's learned
// cells lie above and below the image centre (in pixel order, a round was a band of rows from the top).
TEST(Learning, EveryRoundSamplesTheWholeFrame) {
  const DemoFrame f("round_spread");
  const Scene* scene = f.scene.get();
  const EnvironmentMap& env = f.env;
  const ClassicEnvSampler& classic = f.classic;
  const EnvTiles& tiles = f.tiles;
  const Camera& cam = scene->cameras[0];
  const int W = 64, H = 48;
  LearnSettings ls;
  ls.paths = 8192;   // 1024 paths a round for 3072 pixels
  ls.max_depth = 0;  // camera hits only: a cell is where a pixel looks
  const LearnPartial first =
      learn_partial(*scene, cam, W, H, env, classic, tiles, ls, 0, learn_round_begin(ls.paths, 1), 2);
  int above = 0, below = 0;
  for (int c = 0; c < ls.grid.cells(); ++c)
    if (first.hits[size_t(c)] > 0) (c / ls.grid.x < ls.grid.y / 2 ? above : below) += 1;
  std::printf("[round spread] first round: %d learned cells above the centre, %d below\n", above, below);
  EXPECT_GT(above, 2);
  EXPECT_GT(below, 2) << "the first round learned only the top of the frame";
}

// Pooling and the stopping rule visit only the learned cells' non-zero tiles; they must give exactly the
// dense definitions: the grid from_weights builds from pool_neighbour_cells of the dense sums, and the
// hits-weighted total variation between the dense pooled distributions of successive rounds.
TEST(Learning, SparsePoolingAndChangeAreTheDenseSumsBitForBit) {
  const DemoFrame f("sparse_pooling");
  const Camera& cam = f.scene->cameras[0];
  const int W = 48, H = 32;
  LearnSettings ls;
  ls.paths = 24000;
  ls.max_depth = 3;
  ls.grid = {24, 12};
  ls.classic_below_gain = 0;  // the classic choice has its own tests; here the pooled weights alone
  const size_t cells = size_t(ls.grid.cells()), T = size_t(f.tiles.count());
  std::vector<double> fallback(T);
  for (size_t t = 0; t < T; ++t) fallback[t] = double(f.tiles.sum(int(t)));
  auto dense_pooled = [&](const LearnPartial& sums) {
    return pool_neighbour_cells(std::vector<double>(sums.values.begin(), sums.values.end()), sums.hits, ls.grid, int(T),
                                ls.neighbour_weight, ls.pool_full_below_hits);
  };
  LearnPartial all = learn_partial(*f.scene, cam, W, H, f.env, f.classic, f.tiles, ls, 0, 0, 1);
  LearnedDistributions previous;
  std::vector<double> dense_previous(cells * T, 0.0);
  int learned_rows = 0;
  for (int r = 0; r < 3; ++r) {
    all.add(learn_partial(*f.scene, cam, W, H, f.env, f.classic, f.tiles, ls, learn_round_begin(ls.paths, r),
                          learn_round_begin(ls.paths, r + 1), 2));
    all.path_end = learn_round_begin(ls.paths, r + 1);
    const std::vector<double> pooled = dense_pooled(all);
    double weighted = 0, weight = 0;
    learned_rows = 0;
    for (size_t c = 0; c < cells; ++c) {
      if (all.hits[c] == 0) continue;
      ++learned_rows;
      double sum = 0, tv = 0;
      for (size_t t = 0; t < T; ++t) sum += pooled[c * T + t];
      for (size_t t = 0; t < T; ++t) {
        const double p = sum > 0 ? pooled[c * T + t] / sum : 0.0;
        tv += std::fabs(p - dense_previous[c * T + t]);
        dense_previous[c * T + t] = p;
      }
      weighted += double(all.hits[c]) * 0.5 * (r == 0 ? 2.0 : tv);
      weight += double(all.hits[c]);
    }
    const double change = learned_change(all, previous, ls, int(T));
    EXPECT_EQ(change, weighted / weight) << "round " << r;  // the same bits, not merely close
    if (r > 0) {
      EXPECT_LT(change, 1.0) << "round " << r;
    }
  }
  EXPECT_GT(learned_rows, 20);
  const LightGrid sparse = finish_learning(all, {}, f.tiles, ls);
  const LightGrid dense = LightGrid::from_weights(ls.grid, int(T), dense_pooled(all), fallback, ls.defensive_mix);
  ASSERT_EQ(sparse.cdf().size(), dense.cdf().size());
  EXPECT_TRUE(sparse.cdf() == dense.cdf());
  EXPECT_TRUE(sparse.modes() == dense.modes());
}
