// Scenes and maps the tests build in code, written to a fresh temporary folder.
#pragma once
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "common/env/classic_env_sampler.h"
#include "common/lightgrid/learning.h"
#include "common/render/renderer.h"
#include "common/scene/demo_scene.h"
#include "common/scene/gltf_loader.h"
#include "common/scene/gltf_writer.h"
#include "common/util/sha256.h"

namespace envgrid::test {

// One folder per test process, new even when the PID of an earlier run comes again (CI machines reuse PIDs
// and keep /tmp), removed when the process ends unless ENVGRID_KEEP_TEST_FILES is set.
inline const std::filesystem::path& test_process_dir() {
  // Never destroyed, so the exit handler can still read it.
  static const std::filesystem::path* const base = [] {
    const auto stamp = std::chrono::steady_clock::now().time_since_epoch().count();
    auto dir = std::filesystem::temp_directory_path() /
               ("envgrid-test-" + std::to_string(::getpid()) + "-" + std::to_string(stamp));
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
    if (!std::getenv("ENVGRID_KEEP_TEST_FILES"))
      std::atexit([] {
        std::error_code ignored;
        std::filesystem::remove_all(test_process_dir(), ignored);
      });
    return new std::filesystem::path(dir);
  }();
  return *base;
}

inline std::filesystem::path temp_dir(const std::string& name) {
  auto d = test_process_dir() / name;
  std::filesystem::create_directories(d);
  return d;
}

// The smallest valid job request: a one-file bundle and a map (digests that need not exist).
inline nlohmann::json minimal_job_json() {
  return {{"scene", {{"main", "a.gltf"}, {"files", {{"a.gltf", std::string(64, 'a')}}}}},
          {"env", std::string(64, 'b')}};
}

inline EnvironmentMap constant_map(Vec3 value, int w = 8, int h = 4) {
  return EnvironmentMap(w, h, std::vector<Vec3>(size_t(w) * h, value));
}

inline void check_no_nan(const Image& img) {
  for (float v : img.rgba)
    if (!std::isfinite(v)) throw std::runtime_error("image has a non-finite pixel");
}

// render_frame, with the image checked for NaN/Inf: every test render goes through this or render() below.
inline Image checked_render_frame(const RenderJob& job, int bucket, int threads) {
  Image img = render_frame(job, bucket, threads);
  check_no_nan(img);
  return img;
}

// A classic-sampler, brute-force job over a whole frame (tests set the sampler or the cache after).
inline RenderJob frame_job(const Scene& scene, const Camera& cam, const EnvironmentMap& env,
                           const ClassicEnvSampler& classic, int w, int h, int spp, int depth, uint64_t seed) {
  RenderJob job;
  job.scene = &scene;
  job.camera = cam;
  job.env = &env;
  job.classic = &classic;
  job.width = w;
  job.height = h;
  job.spp = spp;
  job.seed = seed;
  job.path.max_depth = depth;
  return job;
}

// Renders a loaded scene with the classic sampler; every test render is checked for NaN/Inf.
inline Image render(const Scene& scene, const Camera& cam, const EnvironmentMap& env, int w, int h, int spp, int depth,
                    uint64_t seed = 1, int bucket = 16, int threads = 2) {
  ClassicEnvSampler classic(env);
  return checked_render_frame(frame_job(scene, cam, env, classic, w, h, spp, depth, seed), bucket, threads);
}

// Adds KHR_lights_punctual lights and their nodes to a glTF file written by GltfWriter.
inline void add_lamps(const std::string& path, const nlohmann::json& lights,
                      const std::vector<nlohmann::json>& lamp_nodes) {
  std::ifstream in(path);
  nlohmann::json j = nlohmann::json::parse(in);
  j["extensionsUsed"].push_back("KHR_lights_punctual");
  j["extensions"]["KHR_lights_punctual"]["lights"] = lights;
  for (const auto& n : lamp_nodes) {
    j["nodes"].push_back(n);
    j["scenes"][0]["nodes"].push_back(int(j["nodes"].size()) - 1);
  }
  std::ofstream(path) << j.dump();
}

// The furnace: a white Lambert sphere of radius 1 at the origin, the camera at z = 4 looking at it.
// Under a uniform white map every pixel is exactly 1. Returns the loaded scene.
inline std::unique_ptr<Scene> furnace_sphere(const std::filesystem::path& dir) {
  GltfWriter w;
  int m = w.add_material({.name = "white", .base_color = Vec3(1), .specular = 0.0f});
  w.add_node({.mesh = w.add_mesh(make_sphere({0, 0, 0}, 1, 32, 64), m)});
  w.add_camera_node(w.add_camera(0.7f), {0, 0, 4}, {0, 0, 0});
  w.write((dir / "f.gltf").string());
  return load_gltf_scene((dir / "f.gltf").string());
}

// The demo room (sun through a window) with a small map of the same analytic sun and sky (fast tests);
// edit(path) may change its glTF before it is loaded (lamps, say).
struct RoomFixture {
  std::filesystem::path dir;
  std::unique_ptr<Scene> scene;
  std::unique_ptr<EnvironmentMap> env;
  std::unique_ptr<ClassicEnvSampler> classic;
  std::string env_digest;
  explicit RoomFixture(const std::string& name, const std::function<void(const std::string&)>& edit = {}) {
    dir = temp_dir(name);
    const std::string path = write_demo_scene(dir.string());
    if (edit) edit(path);
    scene = load_gltf_scene(path);
    write_env_exr((dir / "sky_small.exr").string(), 256, 128, make_sun_sky_texels(256, 128));
    env = std::make_unique<EnvironmentMap>(EnvironmentMap::load((dir / "sky_small.exr").string()));
    classic = std::make_unique<ClassicEnvSampler>(*env);
    env_digest = sha256_file((dir / "sky_small.exr").string());
  }
  LearnSettings settings(uint64_t paths, int depth) const {
    LearnSettings ls;
    ls.paths = paths;
    ls.max_depth = depth;
    ls.grid = {20, 10};
    return ls;
  }
  RenderJob job(int w, int h, int spp, int depth, uint64_t seed) const {
    return frame_job(*scene, scene->cameras[0], *env, *classic, w, h, spp, depth, seed);
  }
};

// Cuts of a learning budget into farm parts as the server makes them: every round (learn_round_begin)
// split into `per_round` parts, so no part straddles a round.
inline std::vector<uint64_t> round_part_cuts(uint64_t paths, int per_round) {
  std::vector<uint64_t> cuts{0};
  for (int r = 0; r < learn_round_count(paths); ++r) {
    const uint64_t begin = learn_round_begin(paths, r), end = learn_round_begin(paths, r + 1);
    for (int k = 1; k <= per_round; ++k) {
      const uint64_t cut = begin + (end - begin) * uint64_t(k) / uint64_t(per_round);
      if (cut > cuts.back()) cuts.push_back(cut);
    }
  }
  return cuts;
}

}  // namespace envgrid::test
