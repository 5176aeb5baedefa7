// Throughput benchmark of the rendering core (not a test): samples/s and rays/s for grey_white_room
// at 512x512 with the classic sampler. Reads ../shared/scenes or the folder given by --scenes.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <filesystem>
#include <thread>

#include "common/env/classic_env_sampler.h"
#include "common/render/renderer.h"
#include "common/scene/gltf_loader.h"

using namespace envgrid;
namespace fs = std::filesystem;

int main(int argc, char** argv) {
  CLI::App app{"envgrid core throughput benchmark"};
  std::string scenes = (fs::path(ENVGRID_SOURCE_DIR) / ".." / "shared" / "scenes").string();
  std::string map_name = "noon_grass_1k.hdr";
  int spp = 8, size = 512, depth = 8, threads = 0, repeats = 3;
  app.add_option("--scenes", scenes, "Folder with grey_white_room/ and envmaps/")->capture_default_str();
  app.add_option("--env", map_name, "Map in envmaps/")->capture_default_str();
  app.add_option("--spp", spp, "Samples per pixel per run")->capture_default_str();
  app.add_option("--size", size, "Image width and height")->capture_default_str();
  app.add_option("--max-depth", depth, "Bounces")->capture_default_str();
  app.add_option("--threads", threads, "Threads (0 = all)")->capture_default_str();
  app.add_option("--repeats", repeats, "Runs; the best is reported")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  fs::path scene_path = fs::path(scenes) / "grey_white_room" / "grey_white_room.gltf";
  fs::path map_path = fs::path(scenes) / "envmaps" / map_name;
  if (!fs::exists(scene_path) || !fs::exists(map_path)) {
    std::printf("SKIP: %s or %s not found (pass --scenes DIR)\n", scene_path.c_str(), map_path.c_str());
    return 0;
  }
  auto scene = load_gltf_scene(scene_path.string());
  auto env = EnvironmentMap::load(map_path.string());
  ClassicEnvSampler classic(env);
  RenderJob job;
  job.scene = scene.get();
  job.camera = scene->cameras.at(0);
  job.env = &env;
  job.classic = &classic;
  job.width = job.height = size;
  job.spp = spp;
  job.path.max_depth = depth;
  double best_sps = 0, best_rps = 0;
  for (int r = 0; r < repeats; ++r) {
    FrameStats st;
    job.seed = uint64_t(r);
    render_frame(job, 32, threads, &st);
    double sps = st.samples / st.seconds, rps = st.rays / st.seconds;
    std::printf("run %d: %.3f s  %.4g samples/s  %.4g rays/s  (%.2f rays/sample)\n", r, st.seconds, sps, rps,
                double(st.rays) / double(st.samples));
    best_sps = std::max(best_sps, sps);
    best_rps = std::max(best_rps, rps);
  }
  unsigned hw = threads > 0 ? unsigned(threads) : std::thread::hardware_concurrency();
  std::printf("grey_white_room %dx%d, %d spp, max depth %d, %s, %u threads: best %.4g samples/s, %.4g rays/s\n", size,
              size, spp, depth, map_name.c_str(), hw, best_sps, best_rps);
  return 0;
}
