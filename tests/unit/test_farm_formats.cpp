// Wire formats of the farm: job requests (validation names the field), bundle paths, tile results.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "common/farm/frame_params.h"
#include "common/farm/tile_result.h"
#include "common/lightgrid/grid_blob.h"
#include "tests/unit/fixtures.h"

using namespace envgrid;
using json = nlohmann::json;

namespace {
json minimal() { return envgrid::test::minimal_job_json(); }
std::string error_of(const json& j) {
  try {
    job_request_from_json(j);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}
}  // namespace

TEST(JobRequest, DefaultsAndRoundTrip) {
  JobRequest r = job_request_from_json(minimal());
  EXPECT_EQ(r.frame.sampler, "adaptive");
  EXPECT_EQ(r.frame.grid_x, 100);
  EXPECT_EQ(r.frame.tiles_u, 32);
  JobRequest back = job_request_from_json(to_json(r));
  EXPECT_EQ(to_json(back), to_json(r));
}

TEST(JobRequest, ValidationNamesTheField) {
  auto with = [](const char* k, json v) {
    json j = minimal();
    j[k] = v;
    return j;
  };
  EXPECT_NE(error_of(with("spp", 0)).find("spp"), std::string::npos);
  EXPECT_NE(error_of(with("spp", -3)).find("spp"), std::string::npos);
  EXPECT_NE(error_of(with("width", "wide")).find("width"), std::string::npos);
  EXPECT_NE(error_of(with("colour", 1)).find("colour: unknown field"), std::string::npos);
  EXPECT_NE(error_of(with("sampler", "magic")).find("sampler"), std::string::npos);
  EXPECT_NE(error_of(with("tiles", "0x16")).find("tiles"), std::string::npos);
  EXPECT_NE(error_of(with("look_at", json::array({1, 2}))).find("look_at"), std::string::npos);
  EXPECT_NE(error_of(with("env", "nothex")).find("env"), std::string::npos);
  EXPECT_NE(error_of(with("gi", "photons")).find("gi: must be one of auto, brute, lightcache, got 'photons'"),
            std::string::npos);
  EXPECT_NE(error_of(with("lc_sample_size", 0)).find("lc_sample_size"), std::string::npos);
  EXPECT_NE(error_of(with("lc_sample_size", -0.5)).find("lc_sample_size"), std::string::npos);
  EXPECT_NE(error_of(with("learn_paths", 0)).find("learn_paths"), std::string::npos);
  EXPECT_EQ(job_request_from_json(with("gi", "lightcache")).frame.gi, "lightcache");
  json j = minimal();
  j["scene"]["files"]["../escape.bin"] = std::string(64, 'c');
  EXPECT_NE(error_of(j).find("leaves the bundle"), std::string::npos);
  EXPECT_EQ(error_of(minimal()), "");
  // Any .gltf / .glb name is a main scene, however short; a bare extension is not.
  for (const char* name : {"a.glb", "b.gltf"}) {
    json k = minimal();
    k["scene"]["files"][name] = std::string(64, 'd');
    k["scene"]["main"] = name;
    EXPECT_EQ(error_of(k), "") << name;
  }
  json k = minimal();
  k["scene"]["files"][".glb"] = std::string(64, 'd');
  k["scene"]["main"] = ".glb";
  EXPECT_NE(error_of(k).find("scene.main"), std::string::npos);
}

TEST(BundlePaths, OnlyRelativePathsInsideTheBundle) {
  for (const char* ok : {"a.gltf", "textures/wood.png", "a/b/c.bin"}) EXPECT_TRUE(is_safe_bundle_path(ok)) << ok;
  for (const char* bad : {"", "/etc/passwd", "../x", "a/../../x", "a//b", "./a", "http://x/y", "c:\\x", "a\\b"})
    EXPECT_FALSE(is_safe_bundle_path(bad)) << bad;
}

TEST(TileResult, RoundTripAndRefusals) {
  TileResult t;
  t.rect = {16, 8, 20, 11};
  t.frame_width = 64;
  t.frame_height = 48;
  t.spp = 7;
  t.seed = 99;
  for (int i = 0; i < 4 * 3 * 4; ++i) t.rgba.push_back(float(i) * 0.5f);
  for (int i = 0; i < 4 * 3; ++i) t.noise.samples.push_back(float(1 + i % 7));
  for (int i = 0; i < 4 * 3 * 3; ++i) t.noise.variance.push_back(float(i) * 0.25f);
  t.noise.variance[5] = std::numeric_limits<float>::infinity();  // a pixel of one sample
  auto bytes = serialize_tile(t);
  EXPECT_EQ(bytes.size(), kTileHeaderBytes + 12 * 8 * 4);
  TileResult back = parse_tile(bytes);
  EXPECT_EQ(back.rgba, t.rgba);
  EXPECT_EQ(back.noise.samples, t.noise.samples);
  EXPECT_EQ(back.noise.variance, t.noise.variance);
  EXPECT_EQ(back.seed, 99u);
  auto truncated = bytes;
  truncated.pop_back();
  EXPECT_THROW(parse_tile(truncated), std::runtime_error);
  auto outside = t;
  outside.rect.x1 = 65;
  outside.rgba.resize(size_t(outside.rect.width() * 3 * 4));
  outside.noise.samples.resize(size_t(outside.rect.width() * 3), 1.0f);
  outside.noise.variance.resize(size_t(outside.rect.width() * 3 * 3));
  EXPECT_THROW(parse_tile(serialize_tile(outside)), std::runtime_error);
  auto magic = bytes;
  magic[0] = 'X';
  EXPECT_THROW(parse_tile(magic), std::runtime_error);
  // A sample count above spp, or a variance that is not a number, names the pixel.
  for (const auto& [field, value] : {std::pair{0, 8.0f}, std::pair{1, std::nanf("")}}) {
    TileResult bad = t;
    (field == 0 ? bad.noise.samples[3] : bad.noise.variance[9]) = value;
    try {
      parse_tile(serialize_tile(bad));
      ADD_FAILURE() << "accepted a bad noise channel";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("pixel 3"), std::string::npos) << e.what();
    }
  }
  // Pixels and channels that do not match the rectangle are a caller's bug, refused before writing.
  TileResult short_noise = t;
  short_noise.noise.variance.pop_back();
  EXPECT_THROW(serialize_tile(short_noise), std::invalid_argument);
}

// The fuzzer's seed (tests/fuzz/make_seeds.py) is a valid tile of the current format, or the fuzzer
// would only explore the refusal of a wrong version.
TEST(TileResult, TheFuzzSeedIsValid) {
  const auto bytes = read_file_bytes(std::string(ENVGRID_SOURCE_DIR) + "/tests/fuzz/corpus/tile_result/valid.tile");
  const TileResult t = parse_tile(bytes, "valid.tile");
  EXPECT_EQ(t.noise.samples, (std::vector<float>{16, 9}));
  EXPECT_EQ(t.spp, 16);
}
