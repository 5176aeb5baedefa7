// The light cache (common/lightcache, docs/method/lightcache.md): bytes identical for any thread count and split of
// the prepass, no leak through a wall thinner than a cell, no energy counted twice or lost (closed
// furnace), bias that falls with the sample size and the prepass, and refusals that name the problem.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>

#include "common/lightcache/light_cache.h"
#include "common/lightgrid/adaptive_light.h"
#include "common/lightgrid/learn_part_blob.h"
#include "common/scene/demo_scene.h"
#include "common/util/sha256.h"
#include "tests/unit/fixtures.h"
#include "tests/unit/stats.h"

using namespace envgrid;
using namespace envgrid::test;

namespace {

// A scene, a map and a camera with the prepass settings of the light cache.
struct CacheFixture {
  std::unique_ptr<Scene> scene;
  std::unique_ptr<EnvironmentMap> env;
  std::unique_ptr<ClassicEnvSampler> classic;
  std::string env_digest = std::string(64, '0');
  Camera camera;

  LearnSettings settings(uint64_t paths, int depth, float sample_size = 0.02f) const {
    LearnSettings ls;
    ls.paths = paths;
    ls.max_depth = depth;
    ls.grid = {20, 10};
    ls.gi = GiMode::lightcache;
    ls.cache.sample_size = sample_size;
    return ls;
  }
  AdaptiveLight prepass(const LearnSettings& ls, int w, int h, int threads = 2) const {
    return AdaptiveLight::learn(*scene, camera, w, h, *env, *classic, env_digest, ls, threads);
  }
  RenderJob job(int w, int h, int spp, int depth, uint64_t seed, const LightCache* cache) const {
    RenderJob j = frame_job(*scene, camera, *env, *classic, w, h, spp, depth, seed);
    j.path.cache = cache;
    return j;
  }
};

// A scene a test wrote, with a constant map of 1 (the closed rooms never see it) and its first camera.
CacheFixture written_scene(const std::string& gltf) {
  CacheFixture f;
  f.scene = load_gltf_scene(gltf);
  f.env = std::make_unique<EnvironmentMap>(constant_map(Vec3(1)));
  f.classic = std::make_unique<ClassicEnvSampler>(*f.env);
  f.camera = f.scene->cameras[0];
  return f;
}

// The demo room with a small sun-and-sky map.
CacheFixture demo_room(const std::string& name) {
  CacheFixture f;
  auto dir = temp_dir(name);
  f.scene = load_gltf_scene(write_demo_scene(dir.string()));
  f.env = std::make_unique<EnvironmentMap>(256, 128, make_sun_sky_texels(256, 128));
  f.classic = std::make_unique<ClassicEnvSampler>(*f.env);
  f.camera = f.scene->cameras[0];
  return f;
}

// Mean luminance of a rectangle of the average of two renders, and the variance of that mean estimated
// from their difference (independent seeds).
MeanEstimate region_mean(const Image& a, const Image& b, int x0, int y0, int x1, int y1) {
  double sum = 0, var = 0;
  int n = 0;
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x) {
      const float* p = a.pixel(x, y);
      const float* q = b.pixel(x, y);
      const double la = luminance({p[0], p[1], p[2]}), lb = luminance({q[0], q[1], q[2]});
      sum += 0.5 * (la + lb);
      var += (la - lb) * (la - lb) / 4;
      ++n;
    }
  MeanEstimate m;
  m.mean = sum / n;
  m.standard_error = std::sqrt(var) / n;
  m.n = size_t(n);
  return m;
}

}  // namespace

// The cache's bytes (inside the grid blob) do not depend on the thread count, nor on how the prepass is
// split into parts and in which order the parts are merged: integer sums of records keyed exactly.
TEST(LightCache, BytesIdenticalForThreadsAndPartsInAnyOrder) {
  const CacheFixture f = demo_room("lc_bytes");
  const int W = 32, H = 24;
  const LearnSettings ls = f.settings(24000, 3);
  const AdaptiveLight one = f.prepass(ls, W, H, 1), two = f.prepass(ls, W, H, 2);
  ASSERT_TRUE(one.cache);
  EXPECT_GT(one.cache->entries().size(), 200u);
  EXPECT_GT(one.cache->sums().records, 24000u);
  ASSERT_EQ(one.blob.size(), two.blob.size());
  EXPECT_EQ(0, std::memcmp(one.blob.data(), two.blob.data(), one.blob.size()));

  const GridProvenance prov = make_provenance(ls, *f.env, W, H, f.scene->digest, f.env_digest, f.camera);
  const EnvTiles tiles(*f.env, ls.tiles_u, ls.tiles_v);
  const std::vector<std::vector<uint64_t>> splits = {round_part_cuts(24000, 1), round_part_cuts(24000, 3),
                                                     round_part_cuts(24000, 8)};
  for (const auto& cuts : splits) {
    std::vector<std::vector<uint8_t>> parts;
    for (size_t k = 0; k + 1 < cuts.size(); ++k)
      parts.push_back(serialize_learn_part(
          learn_partial(*f.scene, f.camera, W, H, *f.env, *f.classic, tiles, ls, cuts[k], cuts[k + 1], 1 + int(k % 2)),
          prov));
    // Merged in an order that is neither the paths' nor its reverse.
    std::rotate(parts.begin(), parts.begin() + parts.size() / 2, parts.end());
    if (parts.size() > 2) std::swap(parts[0], parts[parts.size() - 1]);
    const AdaptiveLight merged = AdaptiveLight::finish(merge_learn_parts(parts, {}, prov, ls, tiles), ls, prov,
                                                       *f.scene, *f.env, f.camera, W, H);
    ASSERT_EQ(merged.blob.size(), one.blob.size()) << cuts.size() - 1 << " parts";
    EXPECT_EQ(0, std::memcmp(merged.blob.data(), one.blob.data(), one.blob.size())) << cuts.size() - 1 << " parts";
  }
}

// Rendering with the cache is as deterministic as without: the same bits for any thread count and
// bucket size (the lookup's jitter comes from the pixel's own random numbers).
TEST(LightCache, RenderBitIdenticalForThreadsAndBuckets) {
  const CacheFixture f = demo_room("lc_render_bits");
  const int W = 32, H = 24;
  const AdaptiveLight light = f.prepass(f.settings(30000, 3), W, H);
  RenderJob job = f.job(W, H, 4, 3, 5, light.cache.get());
  FrameStats st;
  const Image a = render_frame(job, 8, 1, &st), b = checked_render_frame(job, 16, 2);
  EXPECT_GT(st.cache_hits, st.samples / 4) << "the cache must answer a good share of the bounces";
  ASSERT_EQ(a.rgba.size(), b.rgba.size());
  EXPECT_EQ(0, std::memcmp(a.rgba.data(), b.rgba.data(), a.rgba.size() * sizeof(float)));
}

// The map's intensity scales everything the cache holds (its NEE, what its paths find, its fixed-point
// unit), so a render with --env-intensity 2 is twice the one with 1 (the same paths: the samplers'
// distributions do not depend on the intensity).
TEST(LightCache, EnvironmentIntensityScalesTheCachedLight) {
  CacheFixture f = demo_room("lc_intensity");
  const int W = 32, H = 24;
  double mean[2];
  for (int k = 0; k < 2; ++k) {
    f.env = std::make_unique<EnvironmentMap>(256, 128, make_sun_sky_texels(256, 128), 0.0f, k == 0 ? 1.0f : 2.0f);
    f.classic = std::make_unique<ClassicEnvSampler>(*f.env);
    const AdaptiveLight light = f.prepass(f.settings(20000, 3), W, H);
    FrameStats st;
    const Image img = render_frame(f.job(W, H, 8, 3, 3, light.cache.get()), 8, 2, &st);
    EXPECT_GT(st.cache_hits, st.samples / 4);
    double sum = 0;
    for (size_t i = 0; i < img.rgba.size(); i += 4) sum += luminance({img.rgba[i], img.rgba[i + 1], img.rgba[i + 2]});
    mean[k] = sum;
  }
  EXPECT_NEAR(mean[1] / mean[0], 2.0, 2e-3);
}

// A closed box whose walls all emit and reflect alike: the irradiance is the same everywhere, so spatial
// averaging cannot bias the cache, and any difference from brute force is energy counted twice or lost
// (emission cached and added, NEE at the cached vertex counted again, a wrong albedo). Both must also
// equal the analytic value Le x sum_{k=0}^{depth+1} albedo^k.
TEST(LightCache, ClosedFurnaceRendersTheSameMeanWithAndWithoutTheCache) {
  auto dir = temp_dir("lc_furnace");
  GltfWriter w;
  const float albedo = 0.8f, le = 0.5f;
  int m = w.add_material(
      {.name = "glowing", .base_color = Vec3(albedo), .roughness = 1, .specular = 0.0f, .emissive = Vec3(le)});
  w.add_node({.name = "box", .mesh = w.add_mesh(make_box({-1, -1, -1}, {1, 1, 1}, true), m, "box")});
  w.add_camera_node(w.add_camera(1.2f), {0.2f, -0.1f, 0.6f}, {-0.3f, 0.2f, -1.0f});
  w.write((dir / "box.gltf").string());
  const CacheFixture f = written_scene((dir / "box.gltf").string());
  const int W = 24, H = 16, spp = 32, depth = 4;
  double expected = 0;
  for (int k = 0; k <= depth + 1; ++k) expected += le * std::pow(albedo, k);
  const AdaptiveLight light = f.prepass(f.settings(60000, depth), W, H);
  const LightCache* no_cache = nullptr;
  const LightCache* with_cache = light.cache.get();
  for (const LightCache* cache : {no_cache, with_cache}) {
    FrameStats st;
    const Image a = render_frame(f.job(W, H, spp, depth, 1, cache), 8, 2, &st);
    const Image b = checked_render_frame(f.job(W, H, spp, depth, 2, cache), 8, 2);
    const MeanEstimate e = region_mean(a, b, 0, 0, W, H);
    EXPECT_NEAR(e.mean, expected, 4 * e.standard_error + 1e-4) << (cache ? "light cache" : "brute force");
    if (cache) {
      EXPECT_GT(st.cache_hits, st.samples / 2) << "the furnace must be answered by the cache";
    }
  }
}

// Two rooms side by side share a wall thinner than a cache cell and one floor that runs under it. Only
// the left room has a window (a hole in its ceiling, the sun through it); the right one gets a dim sky
// through its open front. With the cache, the dark room's mean stays within a computed bound of brute
// force (four standard errors of the two estimates plus 3 % for the cache's blur); the same cache with
// the normal classes and side probes switched off (a deliberately leaking key) must break that bound.
TEST(LightCache, NoLeakThroughAWallThinnerThanACell) {
  auto dir = temp_dir("lc_leak");
  GltfWriter w;
  int wall = w.add_material({.name = "wall", .base_color = Vec3(0.8f), .roughness = 1, .specular = 0.0f});
  // The shared wall: 1 cm thick, inside one column of cells (sizes here are 1/16 to 1/8, on a grid
  // anchored at 0), not on a cell boundary where no key could mix its sides anyway.
  const float t = 0.01f, wx = 0.031f, wl = wx - t / 2, wr = wx + t / 2;
  MeshData room;
  append_mesh(room, make_quad({-2, 0, 1}, {4, 0, 0}, {0, 0, -2}));  // floor, both rooms, facing up
  append_mesh(room, make_quad({-2, 0, -1}, {4, 0, 0}, {0, 2, 0}));  // back wall, facing +z
  append_mesh(room, make_quad({-2, 0, 1}, {0, 0, -2}, {0, 2, 0}));  // left outer wall, facing +x
  append_mesh(room, make_quad({2, 0, -1}, {0, 0, 2}, {0, 2, 0}));   // right outer wall, facing -x
  append_mesh(room, make_box({wl, 0, -1}, {wr, 2, 1}));             // the shared wall
  // Ceilings facing down: the right room's whole, the left room's around a 1 x 1 window.
  auto ceiling = [&](float x0, float x1, float z0, float z1) {
    append_mesh(room, make_quad({x0, 2, z0}, {0, 0, z1 - z0}, {x1 - x0, 0, 0}));
  };
  ceiling(wr, 2, -1, 1);
  ceiling(-2, -1.5f, -1, 1);
  ceiling(-0.5f, wl, -1, 1);
  ceiling(-1.5f, -0.5f, -1, -0.5f);
  ceiling(-1.5f, -0.5f, 0.5f, 1);
  w.add_node({.name = "rooms", .mesh = w.add_mesh(room, wall, "rooms")});
  w.add_camera_node(w.add_camera(0.75f), {wx, 1, 4.2f}, {wx, 1, 0});
  w.write((dir / "rooms.gltf").string());
  CacheFixture f;
  f.scene = load_gltf_scene((dir / "rooms.gltf").string());
  // Dim sky and a sun standing high behind the window (its light falls down into the left room only).
  const int mw = 128, mh = 64;
  std::vector<Vec3> texels(size_t(mw) * mh, Vec3(0.05f));
  {
    EnvironmentMap probe(mw, mh, texels);
    int sx, sy;
    probe.texel_of(normalize(Vec3(-0.15f, 1.0f, -0.25f)), sx, sy);
    texels[size_t(sy) * mw + sx] = Vec3(40000.0f);
  }
  f.env = std::make_unique<EnvironmentMap>(mw, mh, texels);
  f.classic = std::make_unique<ClassicEnvSampler>(*f.env);
  f.camera = f.scene->cameras[0];
  const int W = 48, H = 24, spp = 48, depth = 3;
  // The right room's interior as the camera sees it (the wall's front edge is at the image centre).
  const int x0 = W / 2 + 4, x1 = W - 3, y0 = 3, y1 = H - 3;
  auto measure = [&](const LightCache* cache, uint64_t seed) {
    return region_mean(checked_render_frame(f.job(W, H, spp, depth, seed, cache), 8, 2),
                       checked_render_frame(f.job(W, H, spp, depth, seed + 1, cache), 8, 2), x0, y0, x1, y1);
  };
  const MeanEstimate brute = measure(nullptr, 10);
  const MeanEstimate lit_room =
      region_mean(checked_render_frame(f.job(W, H, spp, depth, 30, nullptr), 8, 2),
                  checked_render_frame(f.job(W, H, spp, depth, 31, nullptr), 8, 2), 3, 3, W / 2 - 4, H - 3);
  ASSERT_GT(lit_room.mean, 5 * brute.mean) << "the scene must have a lit and a dark room";
  LearnSettings ls = f.settings(150000, depth);
  const AdaptiveLight guarded = f.prepass(ls, W, H);
  ls.cache.separate = false;
  const AdaptiveLight leaking = f.prepass(ls, W, H);
  const MeanEstimate cached = measure(guarded.cache.get(), 20), leaked = measure(leaking.cache.get(), 20);
  const double bound = 4 * std::hypot(brute.standard_error, cached.standard_error) + 0.03 * brute.mean;
  std::printf("[leak] dark room: brute %.5f +- %.5f, cache %.5f +- %.5f, leaking key %.5f; lit room %.4f; bound %.5f\n",
              brute.mean, brute.standard_error, cached.mean, cached.standard_error, leaked.mean, lit_room.mean, bound);
  EXPECT_LT(std::abs(cached.mean - brute.mean), bound);
  EXPECT_GT(std::abs(leaked.mean - brute.mean), 3 * bound) << "the test must see a leaking key";
}

// The cache's error falls as its cells shrink and its prepass grows (three settings). Measured on the
// cache itself, against the exact answer, so no render noise hides it: a closed grey room lit only by a
// panel under its ceiling, max depth 1, where the cache holds exactly the panel's irradiance (emission
// found by each record's bounce). At a grid of floor points the looked-up irradiance is compared with the
// panel's irradiance integrated numerically (form factor, 128 x 128 midpoint rule). The error is blur
// (a cell averages a falling-off irradiance) plus the cache's own noise: both must fall, monotonically.
TEST(LightCache, ErrorFallsWithSampleSizeAndPrepass) {
  auto dir = temp_dir("lc_convergence");
  GltfWriter w;
  const float le = 2.0f, half = 0.6f, panel_y = 0.95f;
  int grey = w.add_material({.name = "grey", .base_color = Vec3(0.6f), .roughness = 1, .specular = 0.0f});
  int glow = w.add_material(
      {.name = "panel", .base_color = Vec3(0.0f), .roughness = 1, .specular = 0.0f, .emissive = Vec3(le)});
  w.add_node({.name = "room", .mesh = w.add_mesh(make_box({-1, -1, -1}, {1, 1, 1}, true), grey, "room")});
  w.add_node(
      {.name = "panel",
       .mesh = w.add_mesh(make_quad({-half, panel_y, -half}, {0, 0, 2 * half}, {2 * half, 0, 0}), glow, "panel")});
  w.add_camera_node(w.add_camera(1.3f), {0.0f, 0.6f, 0.95f}, {0.0f, -1.0f, -0.3f});
  w.write((dir / "room.gltf").string());
  const CacheFixture f = written_scene((dir / "room.gltf").string());
  // The panel's irradiance at a floor point (facing up; the panel faces down, nothing in between).
  auto exact = [&](Vec3 p) {
    const int n = 128;
    const double da = (2.0 * half / n) * (2.0 * half / n);
    double e = 0;
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) {
        const Vec3 q(-half + (i + 0.5f) * 2 * half / n, panel_y, -half + (j + 0.5f) * 2 * half / n);
        const Vec3 d = q - p;
        const double r2 = dot(d, d), cos_p = d.y / std::sqrt(r2);
        e += le * cos_p * cos_p / r2 * da;  // cos at the panel equals cos at the floor (parallel planes)
      }
    return e;
  };
  struct Setting {
    float sample_size;
    uint64_t paths;
  };
  const Setting settings[] = {{1.0f, 5000}, {0.25f, 60000}, {0.0625f, 900000}};
  std::vector<double> errors, ratios;
  for (const Setting& s : settings) {
    const AdaptiveLight light = f.prepass(f.settings(s.paths, 1, s.sample_size), 32, 24);
    double err2 = 0, ref = 0, sum_cached = 0;
    int answered = 0, asked = 0;
    for (int i = 0; i < 16; ++i)
      for (int j = 0; j < 16; ++j) {
        const Vec3 p(-0.9f + 1.8f * (i + 0.5f) / 16, -1.0f, -0.9f + 1.8f * (j + 0.5f) / 16);
        Vec3 cached;
        ++asked;
        const float size = light.cache->geometry().cell_size(p);
        if (!light.cache->lookup(*f.scene, p, {0, 1, 0}, size, 0, 0.5f, 0.5f, cached)) continue;
        ++answered;
        const double e = exact(p), c = luminance(cached);
        err2 += (c - e) * (c - e);
        ref += e;
        sum_cached += c;
      }
    ASSERT_GT(answered, asked * 9 / 10) << "sample size " << s.sample_size;
    errors.push_back(std::sqrt(err2 / answered) / (ref / answered));
    ratios.push_back(sum_cached / ref);
    std::printf(
        "[convergence] sample size %.4f, %llu paths: rms error %.2f %% of the mean irradiance, mean ratio %.4f (%zu "
        "cells)\n",
        s.sample_size, (unsigned long long)s.paths, 100 * errors.back(), sum_cached / ref,
        light.cache->entries().size());
  }
  EXPECT_LT(errors[1], 0.8 * errors[0]);
  EXPECT_LT(errors[2], 0.8 * errors[1]);
  EXPECT_LT(errors[2], 0.10) << "the finest setting must be close to the exact irradiance";
  EXPECT_NEAR(ratios[2], 1.0, 0.03) << "no energy lost or gained on average";
}

// Blobs that do not match their frame, are cut or are corrupted are refused, naming the reason.
TEST(LightCache, MismatchedTruncatedOrCorruptedCacheIsRefusedByName) {
  const CacheFixture f = demo_room("lc_refuse");
  const int W = 16, H = 12;
  const LearnSettings ls = f.settings(6000, 2);
  const AdaptiveLight light = f.prepass(ls, W, H);
  const GridProvenance expected = make_provenance(ls, *f.env, W, H, f.scene->digest, f.env_digest, f.camera);
  auto refusal = [&](std::vector<uint8_t> bytes, const GridProvenance& exp) -> std::string {
    try {
      AdaptiveLight::from_blob(std::move(bytes), exp, *f.env, f.camera, "test.blob");
    } catch (const std::exception& e) {
      return e.what();
    }
    return "";
  };
  EXPECT_EQ(refusal(light.blob, expected), "");
  // Another frame: gi = brute, or another sample size.
  LearnSettings brute = ls;
  brute.gi = GiMode::brute;
  EXPECT_NE(
      refusal(light.blob, make_provenance(brute, *f.env, W, H, f.scene->digest, f.env_digest, f.camera)).find("gi"),
      std::string::npos);
  LearnSettings finer = ls;
  finer.cache.sample_size = 0.01f;
  EXPECT_NE(refusal(light.blob, make_provenance(finer, *f.env, W, H, f.scene->digest, f.env_digest, f.camera))
                .find("light-cache sample size"),
            std::string::npos);
  // Cut inside the cache section, and one byte of an entry flipped.
  std::vector<uint8_t> cut(light.blob.begin(), light.blob.end() - 20);
  EXPECT_NE(refusal(cut, expected).find("truncated"), std::string::npos) << refusal(cut, expected);
  std::vector<uint8_t> flipped = light.blob;
  flipped[flipped.size() - 30] ^= 0x40;
  EXPECT_NE(refusal(flipped, expected).find("checksum"), std::string::npos) << refusal(flipped, expected);
  // The section parser on its own: bad magic, entries out of order, a count the bytes do not hold.
  std::vector<uint8_t> section;
  append_cache_section(section, *light.cache);
  ASSERT_GT(light.cache->entries().size(), 2u);
  auto parse_error = [](const std::vector<uint8_t>& b) -> std::string {
    try {
      parse_cache_section(b.data(), b.size(), "section");
    } catch (const std::exception& e) {
      return e.what();
    }
    return "";
  };
  EXPECT_EQ(parse_error(section), "");
  std::vector<uint8_t> magic = section;
  magic[0] = 'X';
  EXPECT_NE(parse_error(magic).find("bad magic"), std::string::npos);
  std::vector<uint8_t> swapped = section;
  const size_t entry = 96, first = section.size() - light.cache->entries().size() * entry;
  std::swap_ranges(swapped.begin() + long(first), swapped.begin() + long(first + entry),
                   swapped.begin() + long(first + entry));
  EXPECT_NE(parse_error(swapped).find("order"), std::string::npos) << parse_error(swapped);
  std::vector<uint8_t> short_section(section.begin(), section.end() - long(entry));
  EXPECT_NE(parse_error(short_section).find("truncated"), std::string::npos) << parse_error(short_section);
  // A learning part of a gi = brute frame cannot be merged into a light-cache frame.
  const EnvTiles tiles(*f.env, ls.tiles_u, ls.tiles_v);
  const GridProvenance brute_prov = make_provenance(brute, *f.env, W, H, f.scene->digest, f.env_digest, f.camera);
  const auto brute_part = serialize_learn_part(learn_partial(*f.scene, f.camera, W, H, *f.env, *f.classic, tiles, brute,
                                                             0, learn_round_begin(brute.paths, 1), 1),
                                               brute_prov);
  try {
    merge_learn_parts({brute_part}, {"brute part"}, expected, ls, tiles);
    ADD_FAILURE() << "a brute part merged into a light-cache frame";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("brute part"), std::string::npos) << e.what();
  }
}

// The key: the same point and normal always give the same key; the two sides of a wall and a floor and
// a wall never share one; cells grow with the distance from the camera by powers of two.
TEST(LightCache, KeysSeparateSidesAndGrowWithDistance) {
  const Camera cam = Camera::look_at({0, 1, 5}, {0, 1, 0}, 0.8f);
  Bounds b;
  b.extend({-10, -10, -10});
  b.extend({10, 10, 10});
  const CacheGeometry g(cam, 64, 48, 0.02f, b);
  const Vec3 p(0.3f, 1.2f, 0.0f);
  EXPECT_TRUE(g.key(p, {0, 0, 1}) == g.key(p, {0, 0, 1}));
  EXPECT_FALSE(g.key(p, {0, 0, 1}) == g.key(p, {0, 0, -1}));
  EXPECT_FALSE(g.key(p, {0, 1, 0}) == g.key(p, {0, 0, 1}));
  const float near_size = g.cell_size({0, 1, 4}), far_size = g.cell_size({0, 1, -15});
  EXPECT_GE(far_size / near_size, 8.0f);  // 20x the distance
  EXPECT_EQ(std::exp2(std::round(std::log2(near_size))), near_size);
  // Within a factor 2 of the target: 0.02 x the image width at that distance.
  const float target = 0.02f * 2 * std::tan(0.4f) * 64.0f / 48.0f * 5.0f;
  const float at_origin = g.cell_size({0, 1, 0});
  EXPECT_LE(at_origin, target);
  EXPECT_GT(at_origin, target / 2);
}
