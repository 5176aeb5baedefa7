// Every scene in ../shared/scenes loads (skipped, saying so, where the folder is absent).
#include <gtest/gtest.h>

#include <filesystem>

#include "common/env/environment_map.h"
#include "common/scene/gltf_loader.h"

using namespace envgrid;
namespace fs = std::filesystem;

namespace {
fs::path shared_scenes() {
  if (const char* p = std::getenv("ENVGRID_SCENES")) return p;
  return fs::path(ENVGRID_SOURCE_DIR) / ".." / "shared" / "scenes";
}
}  // namespace

TEST(SharedScenes, EverySceneLoads) {
  fs::path root = shared_scenes();
  if (!fs::exists(root)) GTEST_SKIP() << "no shared scenes at " << root << " (set ENVGRID_SCENES)";
  const std::vector<std::pair<std::string, size_t>> scenes = {{"grey_white_room/grey_white_room.gltf", 1},
                                                              {"modern_hall/staircase2.gltf", 1},
                                                              {"godot_room/room.glb", 0},
                                                              {"zdm2/zdm2.glb", 0},
                                                              {"godot_living_room/living_room.glb", 0},
                                                              {"damaged_helmet/DamagedHelmet.gltf", 0},
                                                              {"usd_shaderball/usd_shaderball.glb", 0},
                                                              {"lamborghini/lamborghini.glb", 0},
                                                              {"monobloc_chair/plastic_monobloc_chair_01_1k.gltf", 0}};
  for (const auto& [rel, cameras] : scenes) {
    fs::path p = root / rel;
    if (!fs::exists(p)) {
      ADD_FAILURE() << "missing " << p;
      continue;
    }
    SceneLoadStats stats;
    std::unique_ptr<Scene> scene;
    ASSERT_NO_THROW(scene = load_gltf_scene(p.string(), &stats)) << rel;
    EXPECT_GT(scene->triangle_count, 1000u) << rel;
    EXPECT_EQ(scene->cameras.size(), cameras) << rel;
    EXPECT_FALSE(scene->bounds.empty()) << rel;
    EXPECT_EQ(scene->digest.size(), 64u);
  }
}

TEST(SharedScenes, EveryEnvironmentMapLoads) {
  fs::path root = shared_scenes() / "envmaps";
  if (!fs::exists(root)) GTEST_SKIP() << "no shared maps at " << root;
  int count = 0;
  for (const auto& e : fs::recursive_directory_iterator(root)) {
    auto ext = e.path().extension().string();
    if (ext != ".hdr" && ext != ".exr") continue;
    EnvironmentMap map = EnvironmentMap::load(e.path().string());
    EXPECT_GT(map.sat().total(), 0u) << e.path();
    ++count;
  }
  EXPECT_GE(count, 20);
}
