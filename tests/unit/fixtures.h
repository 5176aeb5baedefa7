// Scenes and maps the tests build in code, written to a fresh temporary folder.
#pragma once
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "common/env/classic_env_sampler.h"
#include "common/lightgrid/learning.h"
#include "common/render/renderer.h"
#include "common/scene/gltf_loader.h"
#include "common/scene/gltf_writer.h"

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
