// Bad input through the real command line: a clear error naming the file and the problem, a non-zero
// exit code, no crash.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>

#include "common/scene/demo_scene.h"
#include "tests/unit/fixtures.h"

using namespace envgrid;
using namespace envgrid::test;

namespace {

struct RunResult {
  int exit_code = -1;
  bool crashed = false;
  std::string output;
};

RunResult run_worker(const std::string& args) {
  std::string cmd = std::string(ENVGRID_WORKER_BIN) + " " + args + " 2>&1";
  RunResult r;
  FILE* p = popen(cmd.c_str(), "r");
  char buf[4096];
  size_t n;
  while ((n = fread(buf, 1, sizeof buf, p)) > 0) r.output.append(buf, n);
  int status = pclose(p);
  r.crashed = WIFSIGNALED(status);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

void write_file(const std::filesystem::path& p, const std::string& bytes) {
  std::ofstream f(p, std::ios::binary);
  f << bytes;
}

std::string read_file(const std::filesystem::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

// A .glb from a .gltf whose single buffer is a sibling .bin file.
std::string make_glb(const std::filesystem::path& gltf_path) {
  auto doc = nlohmann::json::parse(read_file(gltf_path));
  std::string bin = read_file(gltf_path.parent_path() / doc["buffers"][0]["uri"].get<std::string>());
  doc["buffers"][0].erase("uri");
  std::string json = doc.dump();
  while (json.size() % 4) json += ' ';
  while (bin.size() % 4) bin += '\0';
  auto u32 = [](uint32_t v) { return std::string(reinterpret_cast<const char*>(&v), 4); };
  uint32_t total = 12 + 8 + uint32_t(json.size()) + 8 + uint32_t(bin.size());
  return "glTF" + u32(2) + u32(total) + u32(uint32_t(json.size())) + "JSON" + json + u32(uint32_t(bin.size())) + "BIN" +
         std::string(1, '\0') + bin;
}

void expect_clear_error(const RunResult& r, const std::string& must_name, const std::string& problem) {
  EXPECT_FALSE(r.crashed) << r.output;
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find(must_name), std::string::npos) << "error does not name " << must_name << ": " << r.output;
  EXPECT_NE(r.output.find(problem), std::string::npos) << "error does not say '" << problem << "': " << r.output;
}

class BadInput : public ::testing::Test {
 protected:
  void SetUp() override {
    dir = temp_dir("bad_input");
    gltf = write_demo_scene(dir.string());
    env = (dir / "sky.exr").string();
  }
  std::string render_args(const std::string& scene, const std::string& map) {
    return "render " + scene + " --env " + map + " -o " + (dir / "out.exr").string() +
           " --width 8 --height 8 --spp 1 -q";
  }
  std::filesystem::path dir;
  std::string gltf, env;
};

}  // namespace

TEST_F(BadInput, GoodInputRendersAndExitsZero) {
  // The baseline the other cases differ from: the same command line succeeds.
  auto r = run_worker(render_args(gltf, env));
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("samples/s"), std::string::npos) << r.output;
}

TEST_F(BadInput, GlbRoundTripLoads) {
  write_file(dir / "room.glb", make_glb(gltf));
  auto scene = load_gltf_scene((dir / "room.glb").string());
  EXPECT_GT(scene->triangle_count, 100u);
  EXPECT_EQ(scene->cameras.size(), 1u);
}

TEST_F(BadInput, MissingSceneFile) {
  expect_clear_error(run_worker(render_args((dir / "nope.gltf").string(), env)), "nope.gltf", "not found");
}

TEST_F(BadInput, MissingEnvironmentMap) {
  expect_clear_error(run_worker(render_args(gltf, (dir / "nope.exr").string())), "nope.exr", "not found");
}

TEST_F(BadInput, TruncatedGlb) {
  std::string glb = make_glb(gltf);
  write_file(dir / "truncated.glb", glb.substr(0, glb.size() / 2));
  auto r = run_worker(render_args((dir / "truncated.glb").string(), env));
  expect_clear_error(r, "truncated.glb", "cannot load glTF");
}

TEST_F(BadInput, MalformedJson) {
  write_file(dir / "broken.gltf", "{ \"asset\": {\"version\": \"2.0\"}, \"nodes\": [ {\"mesh\": 0 ");
  expect_clear_error(run_worker(render_args((dir / "broken.gltf").string(), env)), "broken.gltf", "cannot load glTF");
}

TEST_F(BadInput, TextureThatDoesNotExist) {
  GltfWriter w;
  int m = w.add_material({.name = "textured", .base_color_texture_uri = "missing_texture.png"});
  int mesh = w.add_mesh(make_quad({-1, -1, 0}, {2, 0, 0}, {0, 2, 0}), m);
  w.add_node({.mesh = mesh});
  w.write((dir / "missing_tex.gltf").string());
  expect_clear_error(run_worker(render_args((dir / "missing_tex.gltf").string(), env)), "missing_texture.png", "");
}

TEST_F(BadInput, TextureThatIsNotAnImage) {
  write_file(dir / "fake.png", "this is not a PNG file at all");
  GltfWriter w;
  int m = w.add_material({.name = "textured", .base_color_texture_uri = "fake.png"});
  int mesh = w.add_mesh(make_quad({-1, -1, 0}, {2, 0, 0}, {0, 2, 0}), m);
  w.add_node({.mesh = mesh});
  w.write((dir / "fake_tex.gltf").string());
  expect_clear_error(run_worker(render_args((dir / "fake_tex.gltf").string(), env)), "fake.png", "");
}

// A PNG whose header claims w x h texels (and which has no data): refused before decoding.
std::string huge_png_header(uint32_t width, uint32_t height, char color_type) {
  auto be32 = [](uint32_t v) { return std::string{char(v >> 24), char(v >> 16), char(v >> 8), char(v)}; };
  std::string ihdr = "IHDR" + be32(width) + be32(height) + std::string{8, color_type, 0, 0, 0};
  uint32_t crc = 0xffffffffu;  // PNG's CRC-32 over the chunk type and data
  for (unsigned char c : ihdr) {
    crc ^= c;
    for (int k = 0; k < 8; ++k) crc = (crc >> 1) ^ (0xedb88320u & (0u - (crc & 1)));
  }
  return std::string("\x89PNG\r\n\x1a\n", 8) + be32(13) + ihdr + be32(~crc) + be32(0) + "IEND" + be32(0xae426082u);
}

TEST_F(BadInput, TextureWhoseHeaderClaimsTenBillionTexels) {
  // Both are refused by our limit of 2^28 texels, before stb_image sees them.
  struct Case {
    uint32_t w, h;
    char type;
    const char* says;
  };
  for (Case c : {Case{100000, 100000, 6, "100000 x 100000 texels is larger than the limit"},
                 Case{20000, 20000, 0, "20000 x 20000 texels is larger than the limit"}}) {
    write_file(dir / "huge.png", huge_png_header(c.w, c.h, c.type));
    GltfWriter w;
    int m = w.add_material({.name = "textured", .base_color_texture_uri = "huge.png"});
    w.add_node({.mesh = w.add_mesh(make_quad({-1, -1, 0}, {2, 0, 0}, {0, 2, 0}), m)});
    w.write((dir / "huge_tex.gltf").string());
    expect_clear_error(run_worker(render_args((dir / "huge_tex.gltf").string(), env)), "huge.png", c.says);
  }
}

TEST_F(BadInput, EnvironmentMapWhoseHeaderClaimsTenBillionTexels) {
  write_file(dir / "huge.hdr", "#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 100000 +X 100000\n\x02\x02");
  expect_clear_error(run_worker(render_args(gltf, (dir / "huge.hdr").string())), "huge.hdr", "too large");
}

TEST_F(BadInput, NotANumberOptionsAreRefusedByName) {
  for (const char* opt : {"--env-intensity", "--env-rotation", "--learn-mix", "--learn-classic-fraction", "--fov"}) {
    auto r = run_worker(render_args(gltf, env) + " " + opt + " nan");
    EXPECT_FALSE(r.crashed) << opt;
    EXPECT_NE(r.exit_code, 0) << opt << ": " << r.output;
    EXPECT_NE(r.output.find(std::string(opt) + ": must be a finite number"), std::string::npos) << r.output;
  }
}

// The light cache's options: an unknown gi, a zero or negative sample size and an empty prepass are
// refused naming the option and the value; a light-cache render of the same frame succeeds.
TEST_F(BadInput, LightCacheOptionsAreRefusedByName) {
  struct Case {
    const char* args;
    const char* option;
    const char* value;
  };
  for (const Case& c :
       {Case{"--gi photons", "--gi", "photons"}, Case{"--lc-sample-size 0", "--lc-sample-size", "0"},
        Case{"--lc-sample-size -0.1", "--lc-sample-size", "-0.1"}, Case{"--lc-paths 0", "--lc-paths", "0"}}) {
    auto r = run_worker(render_args(gltf, env) + " " + c.args);
    EXPECT_FALSE(r.crashed) << c.args;
    EXPECT_NE(r.exit_code, 0) << c.args << ": " << r.output;
    EXPECT_NE(r.output.find(c.option), std::string::npos) << c.args << ": " << r.output;
    EXPECT_NE(r.output.find(c.value), std::string::npos) << c.args << ": " << r.output;
  }
  auto ok = run_worker(render_args(gltf, env) + " --gi lightcache --lc-paths 20000 --max-depth 2");
  EXPECT_EQ(ok.exit_code, 0) << ok.output;
}

TEST_F(BadInput, EnvironmentMapThatIsNotAnImage) {
  write_file(dir / "fake.hdr", "#?RADIANCE\nthis is garbage\n");
  expect_clear_error(run_worker(render_args(gltf, (dir / "fake.hdr").string())), "fake.hdr", "");
}

TEST_F(BadInput, UnsupportedRequiredExtension) {
  write_file(dir / "ext.gltf", R"({"asset":{"version":"2.0"},"extensionsUsed":["KHR_draco_mesh_compression"],)"
                               R"("extensionsRequired":["KHR_draco_mesh_compression"],"scenes":[{"nodes":[]}]})");
  expect_clear_error(run_worker(render_args((dir / "ext.gltf").string(), env)), "KHR_draco_mesh_compression",
                     "not supported");
}

TEST_F(BadInput, AccessorCountPastItsBuffer) {
  std::string json = read_file(gltf);
  // An accessor that claims 4e8 elements in a small buffer must be refused, not read or allocated.
  auto pos = json.find("\"count\": 4,");
  ASSERT_NE(pos, std::string::npos);
  json.replace(pos, std::string("\"count\": 4,").size(), "\"count\": 400000000,");
  write_file(dir / "room.gltf", json);
  expect_clear_error(run_worker(render_args(gltf, env)), "room.gltf", "reads past the end");
}

TEST_F(BadInput, IndexPastTheVertexCount) {
  auto doc = nlohmann::json::parse(read_file(gltf));
  // Point one primitive's indices at a bogus accessor built from its own positions' data: the values are
  // float bits, far past the vertex count.
  auto& prim = doc["meshes"][0]["primitives"][0];
  auto acc = doc["accessors"][prim["attributes"]["POSITION"].get<int>()];
  acc["componentType"] = 5125;
  acc["type"] = "SCALAR";
  acc.erase("min");
  acc.erase("max");
  doc["accessors"].push_back(acc);
  prim["indices"] = int(doc["accessors"].size()) - 1;
  write_file(dir / "room.gltf", doc.dump());
  expect_clear_error(run_worker(render_args(gltf, env)), "room.gltf", "past the vertex count");
}

// A negative material index (the schema requires >= 0) is refused naming its path in the file, as a
// too large one is; neither renders silently with the default material.
TEST_F(BadInput, MaterialIndexOutOfRangeNamesItsPath) {
  for (int bad : {-5, 999}) {
    auto doc = nlohmann::json::parse(read_file(gltf));
    doc["meshes"][0]["primitives"][0]["material"] = bad;
    write_file(dir / "room.gltf", doc.dump());
    expect_clear_error(run_worker(render_args(gltf, env)), "room.gltf",
                       "meshes[0].primitives[0].material = " + std::to_string(bad) + " is not one of");
  }
}

TEST_F(BadInput, UnknownCameraIsAnErrorListingTheCameras) {
  auto r = run_worker(render_args(gltf, env) + " --camera nosuchcam");
  expect_clear_error(r, "nosuchcam", "main");
}

TEST_F(BadInput, GlbOnWhichTinygltfThrowsIsAClearError) {
  // Found by fuzzing (kept in the seed corpus): tinygltf reaches a vector::at on this .glb.
  const std::string glb =
      std::string(ENVGRID_SOURCE_DIR) + "/tests/fuzz/corpus/gltf/regression-tinygltf-out-of-range.glb";
  write_file(dir / "thrown.glb", read_file(glb));
  expect_clear_error(run_worker(render_args((dir / "thrown.glb").string(), env)), "thrown.glb",
                     "cannot load glTF: malformed file");
}

// Extensions the render leaves out are named, once per file, with what is ignored and on how many
// objects; the supported ones are not; the EXR's metadata lists the same (envgrid:ignored).
TEST_F(BadInput, IgnoredExtensionsAreNamedInOneWarningAndInTheExr) {
  auto doc = nlohmann::json::parse(read_file(gltf));
  ASSERT_GE(doc["materials"].size(), 3u);
  doc["extensionsUsed"] = {"KHR_materials_sheen",   "KHR_lights_punctual",     "KHR_materials_ior",
                           "KHR_texture_transform", "KHR_materials_clearcoat", "EXT_made_up"};
  doc["extensions"]["KHR_lights_punctual"]["lights"] = {{{"type", "point"}, {"intensity", 100}}};
  doc["nodes"].push_back({{"extensions", {{"KHR_lights_punctual", {{"light", 0}}}}}});
  doc["scenes"][0]["nodes"].push_back(int(doc["nodes"].size()) - 1);
  for (int m : {0, 1, 2}) doc["materials"][m]["extensions"]["KHR_materials_sheen"] = {{"sheenColorFactor", {1, 1, 1}}};
  doc["materials"][1]["extensions"]["KHR_materials_clearcoat"] = {{"clearcoatFactor", 1}};
  doc["materials"][0]["extensions"]["KHR_materials_ior"] = {{"ior", 1.4}};
  const std::vector<std::string> expected = {
      "EXT_made_up: the extension ignored", "KHR_materials_clearcoat: clearcoat ignored on 1 material",
      "KHR_materials_sheen: sheen ignored on 3 materials"};  // lamps (KHR_lights_punctual) are modelled
  // A texture transform (modelled) on a texture reference is not reported.
  doc["images"] = {
      {{"uri",
        "data:image/"
        "png;base64,iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mP8z8BQDwAEhQGAhKmMIQAAAABJRU5ErkJggg="
        "="}}};
  doc["textures"] = {{{"source", 0}}};
  doc["materials"][1]["pbrMetallicRoughness"]["baseColorTexture"] = {
      {"index", 0}, {"extensions", {{"KHR_texture_transform", {{"scale", {2, 2}}}}}}};
  write_file(dir / "room.gltf", doc.dump());
  auto scene = load_gltf_scene(gltf);
  EXPECT_EQ(scene->ignored, expected);

  auto r = run_worker(render_args(gltf, env));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  size_t warnings = 0;
  for (size_t at = 0; (at = r.output.find("glTF extensions the render leaves out", at)) != std::string::npos; ++at)
    ++warnings;
  EXPECT_EQ(warnings, 1u) << r.output;
  for (const auto& e : expected) EXPECT_NE(r.output.find(e), std::string::npos) << e << " missing from: " << r.output;
  for (const char* supported : {"KHR_materials_ior:", "KHR_texture_transform:"})
    EXPECT_EQ(r.output.find(supported), std::string::npos) << "a supported extension was reported: " << r.output;
  ImageMetadata meta;
  read_image((dir / "out.exr").string(), &meta);
  std::string ignored;
  for (const auto& [k, v] : meta)
    if (k == "envgrid:ignored") ignored = v;
  EXPECT_EQ(ignored, expected[0] + "; " + expected[1] + "; " + expected[2]);

  // A file that uses only what is modelled reports nothing.
  write_demo_scene(dir.string());
  EXPECT_TRUE(load_gltf_scene(gltf)->ignored.empty());
}
