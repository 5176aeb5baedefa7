// The adaptive sampler (docs/method/algorithm.md §3-6): per-cell chi-square and pdf normalisation, zero-probability
// tiles, unbiasedness against the classic sampler, determinism of learning, the blob.
#include <gtest/gtest.h>

#include <cstring>

#include "common/lightgrid/adaptive_light.h"
#include "common/lightgrid/learn_part_blob.h"
#include "common/sampling/rng.h"
#include "common/scene/demo_scene.h"
#include "common/util/byte_fields.h"
#include "common/util/sha256.h"
#include "tests/unit/fixtures.h"
#include "tests/unit/stats.h"

using namespace envgrid;
using namespace envgrid::test;

namespace {

EnvironmentMap test_map(float rotation = 0) {
  const int W = 48, H = 24;
  std::vector<Vec3> t(W * H);
  for (int j = 0; j < H; ++j)
    for (int i = 0; i < W; ++i) t[j * W + i] = Vec3(0.2f + 0.05f * (i % 7), 0.3f + 0.02f * j, 0.5f);
  t[5 * W + 30] = Vec3(5e3f);                                // a sun
  for (int i = 0; i < W; ++i) t[(H - 1) * W + i] = Vec3(0);  // a black bottom row
  return EnvironmentMap(W, H, std::move(t), rotation);
}

// Four cells: one-hot, empty (falls back to classic), partial (every other tile zero), full.
LightGrid four_cell_grid(const EnvTiles& tiles) {
  const int T = tiles.count();
  std::vector<double> w(4 * T, 0.0), fallback(T);
  for (int t = 0; t < T; ++t) fallback[t] = tiles.sum(t);
  w[0 * T + 37] = 1.0;
  for (int t = 0; t < T; t += 2) w[2 * T + t] = 1.0 + t % 5;
  PixelRng rng(11, 0, 0, 0);
  for (int t = 0; t < T; ++t) w[3 * T + t] = 0.01 + rng.next_float();
  return LightGrid::from_weights({2, 2}, T, w, fallback, 0.0);
}

void chi_square_cell(const EnvironmentMap& map, const EnvTiles& tiles, const LightGrid& grid,
                     const AdaptiveEnvSampler& s, int cell, int n, const char* label) {
  const int W = map.width(), H = map.height();
  std::vector<double> obs(W * H, 0), exp(W * H, 0);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      int t = tiles.tile_of_texel(x, y);
      // A cell that learned nothing samples classic (it has no counts of its own).
      double p_tile = grid.samples_classic(cell) ? double(tiles.sum(t)) / tiles.total()
                                                 : double(grid.tile_count(cell, t)) / grid.cell_total(cell);
      exp[y * W + x] = tiles.sum(t) ? n * p_tile * map.sat().texel(x, y) / tiles.sum(t) : 0;
    }
  PixelRng rng(5, uint32_t(cell), 0, 0);
  int pdf_mismatch = 0;
  for (int k = 0; k < n; ++k) {
    EnvSample es;
    uint64_t bits = rng.next_u64();
    float u1 = rng.next_float(), u2 = rng.next_float();
    ASSERT_TRUE(s.sample_in_cell(cell, bits, u1, u2, es)) << label;
    ASSERT_TRUE(es.pdf > 0 && std::isfinite(es.pdf)) << label;
    // Rounding can move a direction across a texel edge (rotated map): allow a handful of such cases.
    if (std::abs(s.pdf_in_cell(cell, es.direction) - es.pdf) > 1e-4f * es.pdf) ++pdf_mismatch;
    int x, y;
    map.texel_of(es.direction, x, y);
    obs[y * W + x] += 1;
  }
  EXPECT_LT(pdf_mismatch, n / 10000 + 2) << label;
  auto r = chi_square(obs, exp);
  EXPECT_EQ(r.outside_mass, 0) << label << ": samples where the pdf is zero";
  EXPECT_GT(r.p_value, 1e-3) << label << " " << r.summary();
}

// Exact quadrature of the cell's pdf over texel-aligned sub-cells (the pdf is constant per texel).
double integrate_cell_pdf(const EnvironmentMap& map, const AdaptiveEnvSampler& s, int cell) {
  const int W = map.width(), H = map.height(), k = 3;
  double sum = 0;
  for (int j = 0; j < H * k; ++j) {
    double row = j / k, sub = j % k;
    double z0 = std::cos(M_PI * row / H), z1 = std::cos(M_PI * (row + 1) / H);
    double za = z0 + (z1 - z0) * sub / k, zb = z0 + (z1 - z0) * (sub + 1) / k;
    double z = 0.5 * (za + zb), r = std::sqrt(std::max(0.0, 1 - z * z));
    for (int i = 0; i < W * k; ++i) {
      double alpha = 2 * M_PI * ((i + 0.5) / (W * k) - 0.5);
      Vec3 map_dir(float(r * std::cos(alpha)), float(z), float(r * std::sin(alpha)));
      sum += s.pdf_in_cell(cell, map.to_world(map_dir)) * (2 * M_PI / (W * k)) * (za - zb);
    }
  }
  return sum;
}

}  // namespace

// The cell of a point is its camera-frame direction's (azimuth, polar angle) cell; the mapper's fast
// atan2 must give the cell that exact (double, libm) angles give, except within its 1e-5 rad error of a
// cell edge, and name the documented cells for the axes.
TEST(LightGridCells, FastMappingMatchesExactAnglesAwayFromCellEdges) {
  const Camera cam = Camera::look_at({1, 2, 3}, {4, 1, -2}, 0.8f);
  const GridSize size{100, 50};
  const CellMapper mapper(cam, size);
  for (float t : {0.0f, 0.5f, 1.0f, 2.0f}) {
    const double a = cell_atan2(std::sin(t), std::cos(t));
    EXPECT_NEAR(a, std::atan2(std::sin(t), std::cos(t)), 2e-5) << t;  // 1e-5 plus float rounding
  }
  EXPECT_EQ(mapper.cell_of(cam.position + cam.forward * 5.0f), 25 * 100 + 50);  // forward: the middle cell
  EXPECT_EQ(mapper.cell_of(cam.position + cam.up * 5.0f) / 100, 0);             // up: the top row
  EXPECT_EQ(mapper.cell_of(cam.position - cam.up * 5.0f) / 100, 49);            // down: the bottom row
  EXPECT_EQ(mapper.cell_of(cam.position), 25 * 100 + 50);                       // the camera centre itself
  PixelRng rng(3, 1, 2, 0);
  int checked = 0;
  for (int i = 0; i < 200000; ++i) {
    const Vec3 p = cam.position + Vec3(rng.next_float() - 0.5f, rng.next_float() - 0.5f, rng.next_float() - 0.5f) *
                                      (i % 2 ? 1e3f : 1e-3f);
    const Vec3 v = p - cam.position;
    const double cx = dot(v, cam.right), cy = dot(v, cam.up), cz = dot(v, cam.forward);
    const double azimuth = std::atan2(cx, cz), polar = std::atan2(std::sqrt(cx * cx + cz * cz), cy);
    const double fx = (azimuth + M_PI) / (2 * M_PI) * size.x, fy = polar / M_PI * size.y;
    // Skip points whose exact angle lies within 5e-4 cells (3e-5 rad) of an edge: the fast atan2 may differ there.
    if (std::fabs(fx - std::round(fx)) < 5e-4 || std::fabs(fy - std::round(fy)) < 5e-4) continue;
    const int expected = std::clamp(int(fy), 0, size.y - 1) * size.x + std::clamp(int(fx), 0, size.x - 1);
    ASSERT_EQ(mapper.cell_of(p), expected) << "point " << i;
    ++checked;
  }
  EXPECT_GT(checked, 199000);
}

TEST(EnvTiles, PartitionEveryTexelOnceForSizesTheCountsDoNotDivide) {
  for (auto [w, h] : {std::pair{15, 7}, std::pair{48, 24}, std::pair{1, 1}, std::pair{100, 3}}) {
    std::vector<Vec3> t(w * h, Vec3(1));
    EnvironmentMap map(w, h, t);
    EnvTiles tiles(map, 32, 16);
    std::vector<int> covered(w * h, 0);
    uint64_t sum = 0;
    for (int k = 0; k < tiles.count(); ++k) {
      const TexelRect& r = tiles.rect(k);
      for (int y = r.y0; y < r.y1; ++y)
        for (int x = r.x0; x < r.x1; ++x) {
          covered[y * w + x]++;
          ASSERT_EQ(tiles.tile_of_texel(x, y), k);
        }
      sum += tiles.sum(k);
    }
    for (int c : covered) ASSERT_EQ(c, 1) << w << "x" << h;
    EXPECT_EQ(sum, tiles.total());
  }
}

TEST(AdaptiveSampler, ChiSquarePerCell) {
  auto map = test_map(25.0f);
  EnvTiles tiles(map, 16, 8);
  LightGrid grid = four_cell_grid(tiles);
  EXPECT_EQ(grid.mode(0), CellMode::learned);
  EXPECT_EQ(grid.mode(1), CellMode::classic_empty);
  ClassicEnvSampler classic_of_map(map);
  AdaptiveEnvSampler s(map, tiles, grid, CellMapper(), classic_of_map);
  chi_square_cell(map, tiles, grid, s, 0, 200000, "one-hot cell");
  chi_square_cell(map, tiles, grid, s, 1, 300000, "empty cell (classic fallback)");
  chi_square_cell(map, tiles, grid, s, 2, 300000, "cell with zero tiles");
  chi_square_cell(map, tiles, grid, s, 3, 300000, "full cell");
}

TEST(AdaptiveSampler, PdfIntegratesToOnePerCell) {
  auto map = test_map(25.0f);
  EnvTiles tiles(map, 16, 8);
  LightGrid grid = four_cell_grid(tiles);
  ClassicEnvSampler classic_of_map(map);
  AdaptiveEnvSampler s(map, tiles, grid, CellMapper(), classic_of_map);
  for (int cell = 0; cell < 4; ++cell) EXPECT_NEAR(integrate_cell_pdf(map, s, cell), 1.0, 1e-5) << "cell " << cell;
}

TEST(AdaptiveSampler, ZeroProbabilityTileHasPdfExactlyZeroAndBsdfTakesFullWeight) {
  auto map = test_map();
  EnvTiles tiles(map, 16, 8);
  LightGrid grid = four_cell_grid(tiles);
  ClassicEnvSampler classic_of_map(map);
  AdaptiveEnvSampler s(map, tiles, grid, CellMapper(), classic_of_map);
  // Cell 0 knows only tile 37: a direction in tile 36 (which has energy in the map) has pdf 0.
  const TexelRect& r = tiles.rect(36);
  ASSERT_GT(tiles.sum(36), 0u);
  Vec3 d = map.direction_in_texel(r.x0, r.y0, 0.5f, 0.5f);
  EXPECT_EQ(s.pdf_in_cell(0, d), 0.0f);
  EXPECT_GT(ClassicEnvSampler(map).pdf_direction(d), 0.0f);
  EXPECT_EQ(power_heuristic(0.7f, s.pdf_in_cell(0, d)), 1.0f);
  // The black bottom row has pdf 0 in every cell, the fallback included.
  Vec3 down = map.direction_in_texel(3, map.height() - 1, 0.5f, 0.5f);
  for (int c = 0; c < 4; ++c) EXPECT_EQ(s.pdf_in_cell(c, down), 0.0f);
}

TEST(AdaptiveSampler, FurnaceAgreesWithClassic) {
  auto dir = temp_dir("adaptive_furnace");
  auto scene = furnace_sphere(dir);
  std::vector<Vec3> t(32 * 16, Vec3(1));
  EnvironmentMap env(32, 16, t);
  ClassicEnvSampler classic(env);
  LearnSettings ls;
  ls.paths = 20000;
  ls.max_depth = 2;
  ls.grid = {10, 5};
  ls.tiles_u = 8;
  ls.tiles_v = 4;
  auto light = AdaptiveLight::learn(*scene, scene->cameras[0], 32, 32, env, classic, std::string(64, '0'), ls, 2);
  RenderJob job;
  job.scene = scene.get();
  job.camera = scene->cameras[0];
  job.env = &env;
  job.classic = &classic;
  job.adaptive = light.sampler.get();
  job.sampler = SamplerKind::adaptive;
  job.width = job.height = 32;
  job.spp = 16;
  job.path.max_depth = 2;
  Image img = checked_render_frame(job, 16, 2);
  check_no_nan(img);
  std::vector<double> v;
  for (size_t i = 0; i < img.rgba.size(); i += 4) v.push_back(img.rgba[i]);
  auto mean = mean_of(v);
  EXPECT_NEAR(mean.mean, 1.0, 4 * mean.standard_error + 1e-6);
}

TEST(AdaptiveSampler, UnbiasedAgainstClassicInAnOccludedRoom) {
  RoomFixture f("unbiased");
  const int W = 40, H = 30, spp = 128, depth = 2;
  auto light = AdaptiveLight::learn(*f.scene, f.scene->cameras[0], W, H, *f.env, *f.classic, f.env_digest,
                                    f.settings(100000, depth), 2);
  auto render_two = [&](SamplerKind kind, uint64_t seed_base, float intensity_scale) {
    std::pair<Image, Image> out;
    for (int k = 0; k < 2; ++k) {
      RenderJob j = f.job(W, H, spp, depth, seed_base + k);
      j.sampler = kind;
      j.adaptive = light.sampler.get();
      Image img = checked_render_frame(j, 16, 2);
      check_no_nan(img);
      for (float& x : img.rgba) x *= intensity_scale;
      (k == 0 ? out.first : out.second) = std::move(img);
    }
    return out;
  };
  // Region means of the average of two renders, with the noise variance estimated from their difference.
  auto regions = [&](const std::pair<Image, Image>& p, std::vector<double>& mean, std::vector<double>& var) {
    const int cols = 4, rows = 3;
    mean.assign(cols * rows + 1, 0);
    var.assign(cols * rows + 1, 0);
    std::vector<double> count(cols * rows + 1, 0);
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        double a = luminance(Vec3(p.first.pixel(x, y)[0], p.first.pixel(x, y)[1], p.first.pixel(x, y)[2]));
        double b = luminance(Vec3(p.second.pixel(x, y)[0], p.second.pixel(x, y)[1], p.second.pixel(x, y)[2]));
        for (int r : {(y * rows / H) * cols + x * cols / W, cols * rows}) {
          mean[r] += 0.5 * (a + b);
          var[r] += (a - b) * (a - b) / 4;  // variance of the pixel's average of two
          count[r] += 1;
        }
      }
    for (size_t r = 0; r < mean.size(); ++r) {
      mean[r] /= count[r];
      var[r] /= count[r] * count[r];
    }
  };
  std::vector<double> mc, vc, ma, va;
  regions(render_two(SamplerKind::classic, 100, 1.0f), mc, vc);
  regions(render_two(SamplerKind::adaptive, 200, 1.0f), ma, va);
  double max_z = 0;
  for (size_t r = 0; r < mc.size(); ++r) {
    double z = (ma[r] - mc[r]) / std::sqrt(va[r] + vc[r]);
    max_z = std::max(max_z, std::abs(z));
    EXPECT_LT(std::abs(z), 4.5) << "region " << r << ": adaptive " << ma[r] << " classic " << mc[r];
  }
  // Power: a 5 % energy error in the adaptive image must be detected by the same bound.
  std::vector<double> mb, vb;
  regions(render_two(SamplerKind::adaptive, 200, 1.05f), mb, vb);
  double z_all = (mb.back() - mc.back()) / std::sqrt(vb.back() + vc.back());
  EXPECT_GT(std::abs(z_all), 4.5) << "the test cannot see a 5% bias (max |z| unbiased " << max_z << ")";
}

TEST(AdaptiveSampler, LearnedGridIsBitIdenticalForOneAndTwoThreads) {
  RoomFixture f("learn_threads");
  auto ls = f.settings(30000, 3);
  auto a = AdaptiveLight::learn(*f.scene, f.scene->cameras[0], 32, 24, *f.env, *f.classic, f.env_digest, ls, 1);
  auto b = AdaptiveLight::learn(*f.scene, f.scene->cameras[0], 32, 24, *f.env, *f.classic, f.env_digest, ls, 2);
  ASSERT_EQ(a.blob.size(), b.blob.size());
  EXPECT_EQ(0, std::memcmp(a.blob.data(), b.blob.data(), a.blob.size()));
  EXPECT_EQ(a.blob_digest, b.blob_digest);
  EXPECT_GT(a.stats.learned_cells, 10);
}

// The farm's split learning: parts of the paths, learned with different thread counts, serialised, parsed
// and merged in any order give the one-pass grid's bytes; a missing, doubled, foreign or corrupted part is
// refused by name.
TEST(Learning, PartsMergedAreBitIdenticalToOnePass) {
  RoomFixture f("learn_parts");
  const auto ls = f.settings(30000, 3);
  const Camera& cam = f.scene->cameras[0];
  const int W = 32, H = 24;
  auto one = AdaptiveLight::learn(*f.scene, cam, W, H, *f.env, *f.classic, f.env_digest, ls, 2);
  const GridProvenance prov = make_provenance(ls, *f.env, W, H, f.scene->digest, f.env_digest, cam);
  const EnvTiles tiles(*f.env, ls.tiles_u, ls.tiles_v);
  // Each round in two parts (3750 paths a round): bytes[k] = paths [cuts[k], cuts[k + 1]).
  const std::vector<uint64_t> cuts = round_part_cuts(ls.paths, 2);
  ASSERT_EQ(cuts.size(), 17u);
  ASSERT_EQ(cuts[2], 3750u);
  std::vector<std::vector<uint8_t>> bytes(cuts.size() - 1);
  for (size_t k = 0; k + 1 < cuts.size(); ++k)
    bytes[k] = serialize_learn_part(
        learn_partial(*f.scene, cam, W, H, *f.env, *f.classic, tiles, ls, cuts[k], cuts[k + 1], 1 + int(k % 2)), prov);
  std::vector<std::vector<uint8_t>> reversed(bytes.rbegin(), bytes.rend());  // merged in reverse order
  auto merged =
      AdaptiveLight::finish(merge_learn_parts(reversed, {}, prov, ls, tiles), ls, prov, *f.scene, *f.env, cam, W, H);
  ASSERT_EQ(merged.blob.size(), one.blob.size());
  EXPECT_EQ(0, std::memcmp(merged.blob.data(), one.blob.data(), one.blob.size()));
  EXPECT_EQ(merged.stats.shadow_rays, one.stats.shadow_rays);
  EXPECT_EQ(merged.stats.rounds, one.stats.rounds);
  EXPECT_GT(one.stats.learned_cells, 10);
  // Sparse: far smaller than the dense sums (cells x tiles x 8 bytes).
  EXPECT_LT(bytes[0].size(), size_t(ls.grid.cells()) * 512 * 8 / 4);

  auto refused = [&](const std::vector<std::vector<uint8_t>>& b, const std::string& expected_words) {
    try {
      merge_learn_parts(b, {}, prov, ls, tiles);
      ADD_FAILURE() << "accepted; expected an error with '" << expected_words << "'";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(expected_words), std::string::npos) << e.what();
    }
  };
  auto all_but = [&](size_t skip) {
    std::vector<std::vector<uint8_t>> out;
    for (size_t k = 0; k < bytes.size(); ++k)
      if (k != skip) out.push_back(bytes[k]);
    return out;
  };
  refused(all_but(0), "paths [0, 1875) are missing");
  refused(all_but(3), "paths [5625, 7500) are missing");
  refused({bytes[0], bytes[1]}, "before learning converged");
  auto twice = bytes;
  twice.push_back(bytes[1]);
  refused(twice, "learned twice");
  auto straddling = all_but(2);
  straddling.erase(straddling.begin() + 1);  // parts [1875, 3750) and [3750, 5625) replaced by one part
  straddling.push_back(serialize_learn_part(
      learn_partial(*f.scene, cam, W, H, *f.env, *f.classic, tiles, ls, cuts[1], cuts[3], 2), prov));
  refused(straddling, "more than one learning round");
  auto corrupted = bytes;
  corrupted[1].back() ^= 1;
  refused(corrupted, "checksum");
  auto truncated = bytes;
  truncated[1].resize(truncated[1].size() - 5);
  refused(truncated, "truncated");
  auto magic = bytes;
  magic[1][0] = 'X';
  refused(magic, "bad magic");
  LearnSettings other = ls;
  other.seed = 99;
  auto foreign = bytes;
  foreign[1] =
      serialize_learn_part(learn_partial(*f.scene, cam, W, H, *f.env, *f.classic, tiles, other, cuts[1], cuts[2], 2),
                           make_provenance(other, *f.env, W, H, f.scene->digest, f.env_digest, cam));
  refused(foreign, "learned for another frame");
  // Values in a cell without hits (pooling reads only cells with hits): the first hit entry removed
  // from a part, its counts and digest made consistent again (offsets of proto/learn_part.md).
  auto without_hits = bytes;
  std::vector<uint8_t>& b = without_hits[1];
  constexpr size_t kHeader = 192, kEntry = 12, kHitEntries = 80, kPayloadDigest = 136;
  ASSERT_GT(get_field<uint64_t>(b, kHitEntries), 0u);
  put_field<uint64_t>(b, kHitEntries, get_field<uint64_t>(b, kHitEntries) - 1);
  b.erase(b.begin() + long(kHeader), b.begin() + long(kHeader + kEntry));
  put_digest_field(b, kPayloadDigest, sha256_hex(b.data() + kHeader, b.size() - kHeader));
  refused(without_hits, "which has no hits");
}

// The fuzzer's seed must be a blob this build accepts, or fuzzing starts from the version check and never
// reaches the rest of the parser (the seed had stayed at format 1 through the change to format 2).
TEST(GridBlob, FuzzSeedIsAValidBlobOfTheCurrentFormat) {
  const std::string seed = std::string(ENVGRID_SOURCE_DIR) + "/tests/fuzz/corpus/grid_blob/valid.blob";
  GridProvenance p;
  LightGrid grid = parse_grid_blob(read_file_bytes(seed), &p, seed);
  EXPECT_EQ(grid.grid().cells(), 1);
  EXPECT_EQ(grid.tiles(), 2);
  EXPECT_EQ(p.neighbour_weight, 0.25);
}

// The light-cache seed too: a blob of the current format whose payload ends with a cache section.
TEST(GridBlob, LightCacheFuzzSeedIsAValidBlob) {
  const std::string seed = std::string(ENVGRID_SOURCE_DIR) + "/tests/fuzz/corpus/grid_blob/lightcache.blob";
  GridProvenance p;
  LightCache cache;
  parse_grid_blob(read_file_bytes(seed), &p, seed, &cache);
  EXPECT_EQ(p.gi, GiMode::lightcache);
  ASSERT_EQ(cache.entries().size(), 2u);
  EXPECT_EQ(cache.entries()[1].count, 6u);
}

// And the seed of a frame asked with gi = auto: the auto bit and the recorded choice read back.
TEST(GridBlob, GiAutoFuzzSeedIsAValidBlob) {
  const std::string seed = std::string(ENVGRID_SOURCE_DIR) + "/tests/fuzz/corpus/grid_blob/auto.blob";
  GridProvenance p;
  parse_grid_blob(read_file_bytes(seed), &p, seed);
  EXPECT_TRUE(p.gi_auto);
  EXPECT_EQ(p.gi, GiMode::lightcache);
  EXPECT_EQ(p.gi_choice.answers_per_sample, 0.76);
  EXPECT_NE(p.gi_choice.reason.find("0.76 expected cache answers per sample"), std::string::npos) << p.gi_choice.reason;
}

// Likewise the learning-part seed: a valid part of the frame the blob seed was learned for.
TEST(Learning, FuzzSeedIsAValidPartOfTheBlobSeedsFrame) {
  const std::string dir = std::string(ENVGRID_SOURCE_DIR) + "/tests/fuzz/corpus/";
  GridProvenance frame;
  parse_grid_blob(read_file_bytes(dir + "grid_blob/valid.blob"), &frame);
  LearnPartial part = parse_learn_part(read_file_bytes(dir + "learn_part/valid.part"), frame, "seed");
  EXPECT_EQ(part.path_end, 13u);  // one whole learning round (round 0 of 100 paths is [0, 13))
  EXPECT_EQ(part.hits[0], 5u);
  EXPECT_EQ(part.values[1], 456u);
  ASSERT_EQ(part.path_radiance.size(), 39u);  // its 13 paths' pixel estimates
  EXPECT_EQ(part.path_radiance[38], 0.75f);
}

TEST(GridBlob, SaveThenLoadRendersBitIdentically) {
  RoomFixture f("blob_roundtrip");
  auto ls = f.settings(30000, 2);
  const Camera& cam = f.scene->cameras[0];
  auto learned = AdaptiveLight::learn(*f.scene, cam, 24, 18, *f.env, *f.classic, f.env_digest, ls, 2);
  const std::string path = (f.dir / "grid.bin").string();
  write_file_bytes(path, learned.blob);
  GridProvenance expected = make_provenance(ls, *f.env, 24, 18, f.scene->digest, f.env_digest, cam);
  auto loaded = AdaptiveLight::from_blob(read_file_bytes(path), expected, *f.env, cam, path);
  EXPECT_EQ(loaded.blob_digest, learned.blob_digest);
  GridProvenance read_back;
  parse_grid_blob(learned.blob, &read_back);
  EXPECT_EQ(read_back.neighbour_weight, ls.neighbour_weight);
  EXPECT_EQ(read_back.pool_full_below_hits, ls.pool_full_below_hits);
  EXPECT_EQ(read_back.defensive_mix, ls.defensive_mix);
  RenderJob j = f.job(24, 18, 4, 2, 3);
  j.sampler = SamplerKind::adaptive;
  j.adaptive = learned.sampler.get();
  Image a = checked_render_frame(j, 8, 2);
  j.adaptive = loaded.sampler.get();
  Image b = checked_render_frame(j, 8, 2);
  EXPECT_EQ(0, std::memcmp(a.rgba.data(), b.rgba.data(), a.rgba.size() * sizeof(float)));
  // Default sizes: the header, one mode per cell, and 512 tiles x 4 bytes per learned cell: every cell
  // learned (the largest blob, 10.24 MB), and 37 learned, 5 chosen classic and the rest empty.
  EXPECT_EQ(serialize_grid_blob(LightGrid::from_weights({100, 50}, 512, std::vector<double>(5000 * 512, 1.0),
                                                        std::vector<double>(512, 1.0), 0),
                                expected)
                .size(),
            kGridBlobHeaderBytes + 5000u * 512u * 4u + 5000u);
  std::vector<double> some(5000 * 512, 0.0);
  std::vector<uint8_t> chosen(5000, 0);
  for (size_t c = 0; c < 42; ++c) {
    some[c * 97 * 512 + c] = 1.0;
    chosen[c * 97] = c < 5;
  }
  const LightGrid sparse = LightGrid::from_weights({100, 50}, 512, some, std::vector<double>(512, 1.0), 0.2, chosen);
  const std::vector<uint8_t> small = serialize_grid_blob(sparse, expected);
  EXPECT_EQ(small.size(), kGridBlobHeaderBytes + 5000u + 37u * 512u * 4u);
  const LightGrid read = parse_grid_blob(small, nullptr);
  EXPECT_TRUE(read.modes() == sparse.modes());
  EXPECT_TRUE(read.cdf() == sparse.cdf());
  EXPECT_EQ(std::count(read.modes().begin(), read.modes().end(), uint8_t(CellMode::classic_chosen)), 5);
  EXPECT_EQ(read.cell_total(97 * 41), sparse.cell_total(97 * 41));
  EXPECT_GT(read.tile_count(97 * 41, 41), read.tile_count(97 * 41, 40));
  EXPECT_EQ(read.tile_count(1, 0), 0u) << "an empty cell has no counts";
}

TEST(GridBlob, CorruptedTruncatedOrMismatchedBlobIsRefused) {
  RoomFixture f("blob_refuse");
  auto ls = f.settings(5000, 1);
  const Camera& cam = f.scene->cameras[0];
  auto learned = AdaptiveLight::learn(*f.scene, cam, 16, 12, *f.env, *f.classic, f.env_digest, ls, 2);
  GridProvenance expected = make_provenance(ls, *f.env, 16, 12, f.scene->digest, f.env_digest, cam);
  auto refused = [&](std::vector<uint8_t> bytes, const GridProvenance& exp, const std::string& why) {
    try {
      AdaptiveLight::from_blob(std::move(bytes), exp, *f.env, cam, "test.blob");
      ADD_FAILURE() << "accepted a blob that should be refused for: " << why;
    } catch (const std::runtime_error& e) {
      std::string msg = e.what();
      EXPECT_NE(msg.find("test.blob"), std::string::npos) << msg;
      EXPECT_NE(msg.find(why), std::string::npos) << msg;
    }
  };
  auto corrupt = learned.blob;
  corrupt[kGridBlobHeaderBytes + 1234] ^= 0x40;
  refused(corrupt, expected, "checksum");
  refused(std::vector<uint8_t>(learned.blob.begin(), learned.blob.end() - 100), expected, "truncated");
  refused(std::vector<uint8_t>(learned.blob.begin(), learned.blob.begin() + 100), expected, "truncated");
  auto bad_magic = learned.blob;
  bad_magic[0] = 'X';
  refused(bad_magic, expected, "magic");
  auto other_scene = expected;
  other_scene.scene_digest = std::string(64, 'a');
  refused(learned.blob, other_scene, "scene");
  auto other_grid = expected;
  other_grid.grid = {30, 10};
  refused(learned.blob, other_grid, "grid");
  auto other_camera = expected;
  Camera moved = cam;
  moved.position.x += 0.01f;
  other_camera.camera_digest = camera_digest(moved, 16, 12);
  refused(learned.blob, other_camera, "camera");
  auto other_map = expected;
  other_map.env_digest = std::string(64, 'b');
  refused(learned.blob, other_map, "environment map");
  // The untouched blob is accepted.
  EXPECT_NO_THROW(AdaptiveLight::from_blob(learned.blob, expected, *f.env, cam, "test.blob"));
  // A brute-force blob is refused by a frame that asked gi = auto, and an auto one by a brute frame.
  auto asked_auto = expected;
  asked_auto.gi_auto = true;
  refused(learned.blob, asked_auto, "gi brute, this render has auto");
  auto ls_auto = ls;
  ls_auto.gi = GiMode::lightcache;
  ls_auto.gi_auto = true;
  auto chosen = AdaptiveLight::learn(*f.scene, cam, 16, 12, *f.env, *f.classic, f.env_digest, ls_auto, 2);
  const GridProvenance expected_auto = make_provenance(ls_auto, *f.env, 16, 12, f.scene->digest, f.env_digest, cam);
  EXPECT_NO_THROW(AdaptiveLight::from_blob(chosen.blob, expected_auto, *f.env, cam, "test.blob"));
  refused(chosen.blob, expected, "gi auto, this render has brute");
  // A gi that the recorded measures do not give is refused (expected answers per sample at 272).
  auto lying = chosen.blob;
  const double answers = chosen.provenance.gi == GiMode::lightcache ? 0.01 : 0.99;
  std::memcpy(lying.data() + 272, &answers, 8);
  refused(lying, expected_auto, "is not what its recorded auto choice gives");
}

TEST(Learning, NeighbourPoolingAddsNeighboursToLearnedCellsOnly) {
  // 4 x 3 cells, 3 tiles. Azimuth wraps (cell 0 and cell 3 of a row are neighbours); polar angle does not.
  const GridSize g{4, 3};
  const int T = 3;
  std::vector<double> w(size_t(g.cells()) * T, 0.0);
  auto at = [&](std::vector<double>& v, int gx, int gy) { return &v[(size_t(gy) * g.x + gx) * T]; };
  at(w, 0, 1)[0] = 1;
  at(w, 1, 1)[1] = 2;
  at(w, 3, 1)[2] = 4;
  std::vector<uint64_t> hits(size_t(g.cells()), 10);
  hits[size_t(1) * g.x + 3] = 40;  // cell (3,1) learned from 40 samples: it pools at 10/40 of the weight
  std::vector<double> p = pool_neighbour_cells(w, hits, g, T, 0.25, 10);
  auto expect = [&](int gx, int gy, std::vector<double> v) {
    for (int t = 0; t < T; ++t) EXPECT_DOUBLE_EQ(at(p, gx, gy)[t], v[t]) << "cell " << gx << "," << gy << " tile " << t;
  };
  expect(0, 1, {1, 0.5, 1.0});  // its own, plus a quarter of (1,1) and of (3,1) across the seam
  expect(1, 1, {0.25, 2, 0});
  expect(3, 1, {0.0625, 0, 4});
  expect(2, 1, {0, 0, 0});  // learned nothing: stays empty, so it keeps the classic fallback
  expect(0, 0, {0, 0, 0});
  expect(2, 2, {0, 0, 0});
  EXPECT_EQ(pool_neighbour_cells(w, hits, g, T, 0.0, 10), w);
}
