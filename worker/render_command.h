// `envgrid-worker render`: one frame on this machine, from files to an EXR.
#pragma once
#include <CLI/CLI.hpp>
#include <optional>
#include <string>

namespace envgrid {

struct RenderOptions {
  std::string scene, env, output, preview;
  int width = 640, height = 480, spp = 16, max_depth = 8, threads = 0, bucket = 32;
  uint64_t seed = 0;
  std::string camera;  // name or index
  float env_rotation = 0, env_intensity = 1, preview_exposure = 0, fov = 50;
  std::string sampler = "adaptive";
  std::string tiles = "32x16", grid = "100x50";  // tiles: azimuth x elevation; grid: azimuth x polar
  int64_t learn_paths = -1;                      // -1: the documented default (docs/adaptive_sampling.md)
  std::string learn_contribution = "bsdf";
  float learn_classic_fraction = 0.5f, learn_mix = 0.2f;
  std::string gi = "brute";
  double lc_sample_size = 0.02;
  std::string save_grid, load_grid;
  std::string look_from, look_at;
  bool half = false, quiet = false;
  // Animation: one frame (--frame N at --fps, or --time SECONDS) or a range (--frames 1-24x2, one EXR per
  // frame: '#'s in --output become the zero-padded frame number, else ".NNNN" goes before the extension).
  std::optional<int> frame;
  std::optional<double> time;
  double fps = 24;
  std::string frames;
};

void add_render_options(CLI::App& cmd, RenderOptions& o);
// Returns the process exit code; prints errors itself.
int run_render(const RenderOptions& o);
int run_make_demo(const std::string& dir);
int run_image_diff(const std::string& a, const std::string& b);
struct FrameParams;
// The frame the options describe (shared with `envgrid-server submit`, so both mean the same render).
FrameParams frame_params_from(const RenderOptions& o);

}  // namespace envgrid
