// The glTF loader: instancing, primitive modes, index types, skipped primitives, confinement of URIs.
#include <gtest/gtest.h>

#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>

#include "common/image/image.h"
#include "common/render/path_tracer.h"
#include "common/scene/demo_scene.h"
#include "common/util/log.h"
#include "tests/unit/fixtures.h"

using namespace envgrid;
using namespace envgrid::test;
using json = nlohmann::json;

namespace {
json read_json(const std::string& p) {
  std::ifstream f(p);
  return json::parse(f);
}
void write_json(const std::string& p, const json& j) {
  std::ofstream f(p);
  f << j.dump();
}
// A one-quad scene whose JSON the test then edits.
std::string quad_scene(const std::string& name) {
  auto dir = temp_dir(name);
  GltfWriter w;
  int m = w.add_material({.name = "m"});
  w.add_node({.mesh = w.add_mesh(make_quad({-1, -1, 0}, {2, 0, 0}, {0, 2, 0}), m)});
  std::string p = (dir / "quad.gltf").string();
  w.write(p);
  return p;
}
}  // namespace

TEST(GltfLoader, AMeshUsedByTwoNodesIsOnePrototypeAndTwoInstances) {
  auto dir = temp_dir("instancing");
  SceneLoadStats stats;
  auto scene = load_gltf_scene(write_demo_scene(dir.string()), &stats);
  // The demo has 5 meshes and 6 mesh nodes: the box is used twice.
  EXPECT_EQ(stats.prototypes, 5u);
  EXPECT_EQ(stats.instances, 6u);
  EXPECT_EQ(scene->meshes.size(), 5u);
}

TEST(GltfLoader, NonTrianglePrimitivesAreSkippedWithOneCountingWarning) {
  std::string p = quad_scene("skip_points");
  json j = read_json(p);
  json prim = j["meshes"][0]["primitives"][0];
  json points = prim, lines = prim;
  points["mode"] = 0;
  lines["mode"] = 1;
  j["meshes"][0]["primitives"].push_back(points);
  j["meshes"][0]["primitives"].push_back(lines);
  j["meshes"][0]["primitives"].push_back(points);
  write_json(p, j);
  clear_recent_warnings();
  SceneLoadStats stats;
  auto scene = load_gltf_scene(p, &stats);
  EXPECT_EQ(stats.skipped_primitives, 3u);
  EXPECT_EQ(scene->triangle_count, 2u);
  auto warnings = recent_warnings();
  ASSERT_EQ(warnings.size(), 1u);
  EXPECT_NE(warnings[0].find("count=3"), std::string::npos) << warnings[0];
}

TEST(GltfLoader, StripsFansAndUnindexedPrimitivesBecomeTriangles) {
  std::string p = quad_scene("modes");
  json j = read_json(p);
  json prim = j["meshes"][0]["primitives"][0];
  json unindexed = prim;
  unindexed.erase("indices");  // 4 vertices, no indices: one triangle (the 4th vertex is left over)
  json strip = unindexed, fan = unindexed;
  strip["mode"] = 5;  // 4 vertices: 2 triangles
  fan["mode"] = 6;    // 4 vertices: 2 triangles
  j["meshes"][0]["primitives"] = {unindexed, strip, fan};
  write_json(p, j);
  auto scene = load_gltf_scene(p);
  EXPECT_EQ(scene->triangle_count, 1u + 2u + 2u);
}

TEST(GltfLoader, UnsignedByteAndShortIndices) {
  std::string p = quad_scene("index_types");
  json j = read_json(p);
  // Append the quad's indices as uint8 to the binary buffer and point a new accessor at them.
  std::string bin_path = (std::filesystem::path(p).parent_path() / j["buffers"][0]["uri"].get<std::string>()).string();
  std::ifstream in(bin_path, std::ios::binary);
  std::string bin((std::istreambuf_iterator<char>(in)), {});
  in.close();
  size_t off = bin.size();
  for (unsigned char i : {0, 1, 2, 0, 2, 3}) bin.push_back(char(i));
  std::ofstream(bin_path, std::ios::binary) << bin;
  j["buffers"][0]["byteLength"] = bin.size();
  j["bufferViews"].push_back({{"buffer", 0}, {"byteOffset", off}, {"byteLength", 6}});
  j["accessors"].push_back(
      {{"bufferView", int(j["bufferViews"].size()) - 1}, {"componentType", 5121}, {"count", 6}, {"type", "SCALAR"}});
  j["meshes"][0]["primitives"][0]["indices"] = int(j["accessors"].size()) - 1;
  write_json(p, j);
  auto scene = load_gltf_scene(p);
  EXPECT_EQ(scene->triangle_count, 2u);
}

TEST(GltfLoader, ConfinedLoadRefusesUrisOutsideTheFolder) {
  std::string p = quad_scene("confined");
  json j = read_json(p);
  j["buffers"][0]["uri"] = "../../etc/passwd";
  write_json(p, j);
  SceneLoadOptions opts;
  opts.confine_to_folder = true;
  try {
    load_gltf_scene(p, nullptr, opts);
    FAIL() << "a URI outside the bundle was accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("../../etc/passwd"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("outside"), std::string::npos) << e.what();
  }
  j["buffers"][0]["uri"] = "/etc/passwd";
  write_json(p, j);
  EXPECT_THROW(load_gltf_scene(p, nullptr, opts), std::runtime_error);
  j["buffers"][0]["uri"] = "http://example.com/x.bin";
  write_json(p, j);
  EXPECT_THROW(load_gltf_scene(p, nullptr, opts), std::runtime_error);
}

TEST(GltfLoader, NodeCycleIsAnError) {
  std::string p = quad_scene("cycle");
  json j = read_json(p);
  j["nodes"].push_back({{"name", "a"}, {"children", {2}}});
  j["nodes"].push_back({{"name", "b"}, {"children", {1}}});
  j["scenes"][0]["nodes"].push_back(1);
  write_json(p, j);
  try {
    load_gltf_scene(p);
    FAIL() << "a node cycle was accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("cycle"), std::string::npos) << e.what();
  }
}

namespace {
// `json` in a .glb container with no BIN chunk (its buffers are external files).
void write_glb(const std::string& p, const json& j) {
  std::string chunk = j.dump();
  while (chunk.size() % 4) chunk += ' ';
  auto u32 = [](uint32_t v) { return std::string(reinterpret_cast<const char*>(&v), 4); };
  std::ofstream f(p, std::ios::binary);
  f << "glTF" << u32(2) << u32(uint32_t(12 + 8 + chunk.size())) << u32(uint32_t(chunk.size())) << "JSON" << chunk;
}
std::string load_error(const std::string& p, const SceneLoadOptions& opts = {}) {
  try {
    load_gltf_scene(p, nullptr, opts);
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}
// A 1x1 PNG, for scenes that need a texture to exist.
const char* kPixelPng =
    "data:image/"
    "png;base64,iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mP8z8BQDwAEhQGAhKmMIQAAAABJRU5ErkJggg==";
}  // namespace

// glTF URIs are RFC 3986 URIs: "%20" is a space and "+" is a plus (tinygltf alone decodes them as form
// fields, so "view+X.bin" was opened as "view X.bin"), in .gltf and .glb alike, confined or not.
TEST(GltfLoader, UrisArePercentDecodedAndKeepAPlus) {
  const std::string p = quad_scene("uri_plus");
  const auto dir = std::filesystem::path(p).parent_path();
  json j = read_json(p);
  const std::string original = j["buffers"][0]["uri"].get<std::string>();
  std::filesystem::copy_file(dir / original, dir / "view+X.bin");
  std::filesystem::copy_file(dir / original, dir / "a b+c%.bin");
  std::filesystem::remove(dir / original);
  SceneLoadOptions confined;
  confined.confine_to_folder = true;
  for (const std::string uri : {"view+X.bin", "a%20b+c%25.bin"}) {
    j["buffers"][0]["uri"] = uri;
    write_json(p, j);
    const std::string glb = (dir / "quad.glb").string();
    write_glb(glb, j);
    for (const std::string& file : {p, glb})
      for (const auto& opts : {SceneLoadOptions{}, confined}) {
        std::unique_ptr<Scene> scene;
        ASSERT_NO_THROW(scene = load_gltf_scene(file, nullptr, opts)) << file << " with uri " << uri;
        EXPECT_EQ(scene->meshes.size(), 1u);
      }
  }
  // A "+" read as a space would have found this file instead: it must not be what loads.
  j["buffers"][0]["uri"] = "view+Y.bin";
  std::filesystem::copy_file(dir / "view+X.bin", dir / "view Y.bin");
  write_json(p, j);
  EXPECT_NE(load_error(p).find("view+Y.bin"), std::string::npos) << load_error(p);
}

TEST(GltfLoader, MalformedOrEscapingPercentEncodingIsRefused) {
  const std::string p = quad_scene("uri_bad_percent");
  json j = read_json(p);
  j["buffers"][0]["uri"] = "a%zz.bin";
  write_json(p, j);
  std::string e = load_error(p);
  EXPECT_NE(e.find("buffers[0].uri 'a%zz.bin': malformed percent-encoding"), std::string::npos) << e;
  j["buffers"][0]["uri"] = "a%2";
  write_json(p, j);
  EXPECT_NE(load_error(p).find("malformed percent-encoding"), std::string::npos) << load_error(p);
  // ".." spelled with escapes is ".." once decoded, and a confined load refuses it.
  SceneLoadOptions confined;
  confined.confine_to_folder = true;
  for (const char* uri : {"%2E%2E/%2e%2e/etc/passwd", "sub%2F..%2F..%2Fx.bin", "%2Fetc%2Fpasswd"}) {
    j["buffers"][0]["uri"] = uri;
    write_json(p, j);
    e = load_error(p, confined);
    EXPECT_NE(e.find("outside the scene's bundle"), std::string::npos) << uri << ": " << e;
  }
}

// Every index the loader follows, and every enum it reads, is checked against the schema: out of
// range (negative included) is an error naming the path in the file, never silently "absent".
TEST(GltfLoader, EveryIndexAndEnumOutOfRangeNamesItsPath) {
  const std::string p = quad_scene("bad_indices");
  json base = read_json(p);
  base["images"] = {{{"uri", kPixelPng}}};
  base["samplers"] = {json::object()};
  base["textures"] = {{{"source", 0}, {"sampler", 0}}};
  base["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"] = {{"index", 0}};
  base["cameras"] = {{{"type", "perspective"}, {"perspective", {{"yfov", 0.8}, {"znear", 0.01}}}}};
  base["nodes"].push_back({{"camera", 0}, {"translation", {0, 0, 5}}});
  base["scenes"][0]["nodes"].push_back(int(base["nodes"].size()) - 1);
  write_json(p, base);
  ASSERT_NO_THROW(load_gltf_scene(p)) << "the valid base scene must load";
  struct Case {
    std::function<void(json&)> edit;
    std::string expected;
  };
  const std::vector<Case> cases = {
      {[](json& j) { j["meshes"][0]["primitives"][0]["material"] = -5; },
       "meshes[0].primitives[0].material = -5 is not one of the file's 1 materials"},
      {[](json& j) { j["meshes"][0]["primitives"][0]["indices"] = -3; },
       "meshes[0].primitives[0].indices = -3 is not one of"},
      {[](json& j) { j["meshes"][0]["primitives"][0]["mode"] = 9; },
       "meshes[0].primitives[0].mode = 9 is not a glTF primitive mode"},
      {[](json& j) { j["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_0"] = 77; },
       "meshes[0].primitives[0].attributes.TEXCOORD_0 = 77 is not one of"},
      {[](json& j) { j["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["index"] = -2; },
       "materials[0].pbrMetallicRoughness.baseColorTexture.index = -2 is not one of the file's 1 textures"},
      {[](json& j) {
         j["materials"][0]["normalTexture"] = {{"index", 4}};
       },
       "materials[0].normalTexture.index = 4 is not one of"},
      {[](json& j) {
         j["materials"][0]["occlusionTexture"] = {{"index", -7}};
       },
       "materials[0].occlusionTexture.index = -7"},
      {[](json& j) {
         j["materials"][0]["emissiveTexture"] = {{"index", 0}, {"texCoord", -1}};
       },
       "materials[0].emissiveTexture.texCoord = -1 is negative"},
      {[](json& j) { j["materials"][0]["alphaMode"] = "opaque"; },
       "materials[0].alphaMode = 'opaque' is not OPAQUE, MASK or BLEND"},
      {[](json& j) { j["textures"][0]["sampler"] = 3; }, "textures[0].sampler = 3 is not one of the file's 1 samplers"},
      {[](json& j) { j["textures"][0]["source"] = -4; }, "textures[0].source = -4 is not one of the file's 1 images"},
      {[](json& j) { j["samplers"][0]["wrapS"] = 1234; }, "samplers[0].wrapS = 1234 is not 33071, 33648 or 10497"},
      {[](json& j) { j["samplers"][0]["magFilter"] = 9987; }, "samplers[0].magFilter = 9987 is not a glTF filter"},
      {[](json& j) { j["nodes"][0]["mesh"] = -2; }, "nodes[0].mesh = -2 is not one of the file's 1 meshes"},
      {[](json& j) { j["nodes"][0]["camera"] = 5; }, "nodes[0].camera = 5 is not one of the file's 1 cameras"},
      {[](json& j) { j["nodes"][0]["children"] = {40}; }, "nodes[0].children[0] = 40 is not one of the file's"},
      {[](json& j) { j["scenes"][0]["nodes"][0] = -9; }, "scenes[0].nodes[0] = -9 is not one of the file's"},
      {[](json& j) { j["scene"] = -6; }, "scene = -6 is not one of the file's 1 scenes"},
      {[](json& j) { j["cameras"][0]["type"] = "fisheye"; }, "Invalid camera type: \"fisheye\""},
      {[](json& j) { j["accessors"][0]["componentType"] = 5124; },
       "accessors[0].componentType = 5124 is not a glTF component type"},
      {[](json& j) { j["bufferViews"][0]["buffer"] = 8; },
       "bufferViews[0].buffer = 8 is not one of the file's 1 buffers"},
  };
  for (const Case& c : cases) {
    json j = base;
    c.edit(j);
    write_json(p, j);
    const std::string e = load_error(p);
    EXPECT_NE(e.find(c.expected), std::string::npos) << "expected '" << c.expected << "', got '" << e << "'";
    EXPECT_NE(e.find("quad.gltf"), std::string::npos) << e;
  }
}

TEST(TextureTransform, MatchesTheExtensionsFormula) {
  // KHR_texture_transform: uv' = T(offset) R(rotation) S(scale) uv, R = [cos r, sin r; -sin r, cos r].
  const float offset[2] = {0.5f, -0.25f}, scale[2] = {2.0f, 3.0f};
  const float r = 0.7f;
  const TextureSlot s = TextureSlot::with_transform(0, 0, offset, r, scale);
  for (Vec2 uv : {Vec2{0.25f, 0.5f}, Vec2{-1.0f, 2.0f}, Vec2{0.0f, 0.0f}}) {
    const double su = 2.0 * uv.x, sv = 3.0 * uv.y;
    const double u = std::cos(r) * su + std::sin(r) * sv + 0.5, v = -std::sin(r) * su + std::cos(r) * sv - 0.25;
    const Vec2 got = s.apply(uv);
    EXPECT_NEAR(got.x, u, 1e-5);
    EXPECT_NEAR(got.y, v, 1e-5);
  }
  // A quarter turn by hand: (u, v) -> (v, -u) before the offset.
  const float zero[2] = {0, 0}, one[2] = {1, 1};
  const Vec2 q = TextureSlot::with_transform(0, 0, zero, float(kPi / 2), one).apply({0.25f, 0.5f});
  EXPECT_NEAR(q.x, 0.5, 1e-6);
  EXPECT_NEAR(q.y, -0.25, 1e-6);
}

namespace {
// Appends `bytes` to the scene's buffer file as a new accessor of 4 elements (the quad's vertices);
// returns its index.
int append_accessor(json& j, const std::filesystem::path& dir, const void* bytes, size_t size, int component_type,
                    const char* type, bool normalized = false) {
  const std::string bin_name = j["buffers"][0]["uri"].get<std::string>();
  size_t at = std::filesystem::file_size(dir / bin_name);
  std::ofstream bin(dir / bin_name, std::ios::binary | std::ios::app);
  while (at % 4) {  // accessors start on their component size
    bin.put('\0');
    ++at;
  }
  bin.write(static_cast<const char*>(bytes), std::streamsize(size));
  bin.close();
  j["buffers"][0]["byteLength"] = at + size;
  j["bufferViews"].push_back({{"buffer", 0}, {"byteOffset", at}, {"byteLength", size}});
  json acc = {{"bufferView", int(j["bufferViews"].size()) - 1},
              {"componentType", component_type},
              {"count", 4},
              {"type", type}};
  if (normalized) acc["normalized"] = true;
  j["accessors"].push_back(acc);
  return int(j["accessors"].size()) - 1;
}

// The base colour a ray straight down onto the quad of quad_scene sees at uv (u, v) of TEXCOORD_0 (the
// quad spans x, y in [-1, 1] with u = (x + 1) / 2, v = (1 - y) / 2).
Vec3 base_colour_at(const Scene& scene, float u, float v) {
  RayHit hit;
  const Vec3 origin(2 * u - 1, 1 - 2 * v, 5);
  if (!scene.intersect(origin, Vec3(0, 0, -1), 100, hit)) return Vec3(-1);
  return shade(scene, scene.surface(hit, Vec3(0, 0, -1)), Vec3(0, 0, -1)).bsdf.base_color;
}
}  // namespace

// Offset, scale, rotation and the texCoord override of KHR_texture_transform, and TEXCOORD_1, against a
// 2 x 2 texture sampled at texel centres (bilinear filtering then returns one texel exactly).
TEST(TextureTransform, SamplesTheTexelsTheTransformNames) {
  const auto dir = temp_dir("texture_transform");
  Image tex(2, 2);
  const Vec3 texels[4] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1, 1, 1}};  // row 0: red, green; row 1: blue, white
  for (int i = 0; i < 4; ++i) {
    tex.rgba[size_t(i) * 4 + 0] = texels[i].x;
    tex.rgba[size_t(i) * 4 + 1] = texels[i].y;
    tex.rgba[size_t(i) * 4 + 2] = texels[i].z;
  }
  write_preview_png((dir / "checker.png").string(), tex);
  GltfWriter w;
  int m = w.add_material({.name = "m", .base_color = {1, 1, 1}, .base_color_texture_uri = "checker.png"});
  w.add_node({.mesh = w.add_mesh(make_quad({-1, -1, 0}, {2, 0, 0}, {0, 2, 0}), m)});
  const std::string p = (dir / "quad.gltf").string();
  w.write(p);
  json j = read_json(p);
  auto colour = [&](const json& doc, float u, float v) {
    write_json(p, doc);
    return base_colour_at(*load_gltf_scene(p), u, v);
  };
  auto expect = [](Vec3 got, Vec3 want, const std::string& what) {
    EXPECT_NEAR(got.x, want.x, 1e-3) << what;
    EXPECT_NEAR(got.y, want.y, 1e-3) << what;
    EXPECT_NEAR(got.z, want.z, 1e-3) << what;
  };
  expect(colour(j, 0.25f, 0.25f), texels[0], "no transform: texel (0, 0)");
  expect(colour(j, 0.75f, 0.75f), texels[3], "no transform: texel (1, 1)");
  json& info = j["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"];
  info["extensions"]["KHR_texture_transform"] = {{"offset", {0.5, 0.0}}};
  expect(colour(j, 0.25f, 0.25f), texels[1], "offset (0.5, 0): one texel right");
  info["extensions"]["KHR_texture_transform"] = {{"scale", {3.0, 1.0}}};
  expect(colour(j, 0.25f, 0.25f), texels[1], "scale (3, 1): u 0.25 -> 0.75");
  info["extensions"]["KHR_texture_transform"] = {{"rotation", kPi / 2}};
  // (u, v) = (0.25, 0.75) -> (v, -u) = (0.75, -0.25), which repeats to (0.75, 0.75): texel (1, 1) where
  // the untransformed uv reads texel (0, 1).
  expect(colour(j, 0.25f, 0.75f), texels[3], "quarter turn");
  // TEXCOORD_1 = (1 - u, v) through the texCoord override: u 0.25 samples texel column 1.
  const float uv1[8] = {1, 1, 0, 1, 0, 0, 1, 0};  // the quad's TEXCOORD_0 {0,1},{1,1},{1,0},{0,0}, mirrored in u
  const int uv1_accessor = append_accessor(j, dir, uv1, sizeof uv1, 5126, "VEC2");
  j["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_1"] = uv1_accessor;
  info["extensions"]["KHR_texture_transform"] = {{"texCoord", 1}};
  expect(colour(j, 0.25f, 0.25f), texels[1], "texCoord override to TEXCOORD_1");
  info.erase("extensions");
  info["texCoord"] = 1;
  expect(colour(j, 0.25f, 0.75f), texels[3], "texCoord 1 without a transform");
  info["texCoord"] = 2;
  write_json(p, j);
  EXPECT_NE(load_error(p).find("texCoord 2 is not supported"), std::string::npos) << load_error(p);
}

// COLOR_0 multiplies the base colour (factor and texture), as float VEC4 and as normalised unsigned
// bytes VEC3; colours outside [0, 1] are refused.
TEST(GltfLoader, VertexColoursMultiplyTheBaseColour) {
  const std::string p = quad_scene("vertex_colours");
  const auto dir = std::filesystem::path(p).parent_path();
  json j = read_json(p);
  const std::vector<double> factor = j["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"];
  // The quad's base colour with COLOR_0 = the given accessor, against factor x expected.
  auto expect_colour = [&](int accessor, Vec3 expected) {
    j["meshes"][0]["primitives"][0]["attributes"]["COLOR_0"] = accessor;
    write_json(p, j);
    const Vec3 c = base_colour_at(*load_gltf_scene(p), 0.3f, 0.6f);
    EXPECT_NEAR(c.x, factor[0] * expected.x, 1e-6);
    EXPECT_NEAR(c.y, factor[1] * expected.y, 1e-6);
    EXPECT_NEAR(c.z, factor[2] * expected.z, 1e-6);
  };
  const float rgba[16] = {0.5f, 0.25f, 1, 1, 0.5f, 0.25f, 1, 1, 0.5f, 0.25f, 1, 1, 0.5f, 0.25f, 1, 1};
  expect_colour(append_accessor(j, dir, rgba, sizeof rgba, 5126, "VEC4"), Vec3(0.5f, 0.25f, 1.0f));
  const uint8_t bytes[12] = {51, 102, 255, 51, 102, 255, 51, 102, 255, 51, 102, 255};  // 0.2, 0.4, 1.0
  expect_colour(append_accessor(j, dir, bytes, sizeof bytes, 5121, "VEC3", true), Vec3(0.2f, 0.4f, 1.0f));
  const float bad[12] = {2, 0, 0, 2, 0, 0, 2, 0, 0, 2, 0, 0};
  j["meshes"][0]["primitives"][0]["attributes"]["COLOR_0"] = append_accessor(j, dir, bad, sizeof bad, 5126, "VEC3");
  write_json(p, j);
  EXPECT_NE(load_error(p).find("COLOR_0 0 is outside [0, 1]"), std::string::npos) << load_error(p);
}

// KHR_mesh_quantization: integer and normalised-integer attributes load as the floats they stand for;
// sparse accessors substitute their elements into a base (or into zeros without a bufferView).
TEST(GltfLoader, QuantizedAndSparseAttributes) {
  const std::string p = quad_scene("quantized");
  const auto dir = std::filesystem::path(p).parent_path();
  json j = read_json(p);
  const auto reference = load_gltf_scene(p);
  const Primitive& want = reference->meshes[0].primitives[0];
  json& attrs = j["meshes"][0]["primitives"][0]["attributes"];
  const int16_t positions[12] = {-1, -1, 0, 1, -1, 0, 1, 1, 0, -1, 1, 0};  // the quad's corners, as SHORT
  const int8_t normals[12] = {0, 0, 127, 0, 0, 127, 0, 0, 127, 0, 0, 127};
  const uint16_t uvs[8] = {0, 65535, 65535, 65535, 65535, 0, 0, 0};
  attrs["POSITION"] = append_accessor(j, dir, positions, sizeof positions, 5122, "VEC3");
  j["accessors"][attrs["POSITION"].get<int>()]["min"] = {-1, -1, 0};
  j["accessors"][attrs["POSITION"].get<int>()]["max"] = {1, 1, 0};
  attrs["NORMAL"] = append_accessor(j, dir, normals, sizeof normals, 5120, "VEC3", true);
  attrs["TEXCOORD_0"] = append_accessor(j, dir, uvs, sizeof uvs, 5123, "VEC2", true);
  j["extensionsUsed"] = {"KHR_mesh_quantization"};
  j["extensionsRequired"] = {"KHR_mesh_quantization"};
  write_json(p, j);
  auto scene = load_gltf_scene(p);
  const Primitive& got = scene->meshes[0].primitives[0];
  ASSERT_EQ(got.positions.size(), want.positions.size());
  for (size_t i = 0; i < 4; ++i) {
    EXPECT_EQ(got.positions[i].x, want.positions[i].x) << i;
    EXPECT_EQ(got.positions[i].y, want.positions[i].y) << i;
    EXPECT_EQ(got.uvs[i].x, want.uvs[i].x) << i;
    EXPECT_EQ(got.uvs[i].y, want.uvs[i].y) << i;
    EXPECT_NEAR(got.normals[i].z, 1.0, 1e-6) << i;
  }
  EXPECT_TRUE(scene->ignored.empty());

  // Sparse: zeros, with elements 1 and 3 substituted.
  const uint8_t indices[2] = {1, 3};
  const float values[6] = {5, 6, 7, 8, 9, 10};
  const int index_acc = append_accessor(j, dir, indices, sizeof indices, 5121, "SCALAR");
  const int value_acc = append_accessor(j, dir, values, sizeof values, 5126, "VEC3");
  json sparse_acc = {{"componentType", 5126},
                     {"count", 4},
                     {"type", "VEC3"},
                     {"sparse",
                      {{"count", 2},
                       {"indices", {{"bufferView", j["accessors"][index_acc]["bufferView"]}, {"componentType", 5121}}},
                       {"values", {{"bufferView", j["accessors"][value_acc]["bufferView"]}}}}}};
  j["accessors"].push_back(sparse_acc);
  const int sparse_index = int(j["accessors"].size()) - 1;
  attrs["NORMAL"] = sparse_index;
  write_json(p, j);
  scene = load_gltf_scene(p);
  const auto& n = scene->meshes[0].primitives[0].normals;
  EXPECT_EQ(n[0].x, 0.0f);
  EXPECT_EQ(n[1].x, 5.0f);
  EXPECT_EQ(n[2].z, 0.0f);
  EXPECT_EQ(n[3].z, 10.0f);
  // Indices that do not increase are refused, naming the accessor.
  const uint8_t bad_indices[2] = {3, 1};
  const int bad_acc = append_accessor(j, dir, bad_indices, sizeof bad_indices, 5121, "SCALAR");
  j["accessors"][sparse_index]["sparse"]["indices"]["bufferView"] = j["accessors"][bad_acc]["bufferView"];
  write_json(p, j);
  const std::string e = load_error(p);
  EXPECT_NE(e.find(".sparse.indices[1] = 1 is not increasing"), std::string::npos) << e;
}
