// The glTF loader: instancing, primitive modes, index types, skipped primitives, confinement of URIs.
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>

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
  j["accessors"].push_back({{"bufferView", int(j["bufferViews"].size()) - 1}, {"componentType", 5121}, {"count", 6}, {"type", "SCALAR"}});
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
