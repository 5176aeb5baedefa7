// `envgrid-worker render`: one frame on this machine, from files to an EXR.
#pragma once
#include <CLI/CLI.hpp>
#include <map>
#include <optional>
#include <string>

#include "common/farm/frame_params.h"

namespace envgrid {

// FrameParams's defaults as the CLI's: the table's cli_default and cli_float applied, a derived default left
// 0 (not given; frame_params_from derives it).
FrameParams cli_frame_defaults();

struct RenderOptions {
  std::string scene, env, output, preview;
  std::string samples_preview;  // a PNG of the EXR's noise.samples channel
  int threads = 0;
  float preview_exposure = 0;
  // A local render's time limit in seconds, loading and the prepass included: spp is lowered to what
  // fits (0: none). A farm job's time is its workers', so `submit` refuses it.
  double time_limit = 0;
  std::string save_grid, load_grid;
  bool half = false, quiet = false;
  // The options of the table (common/farm/render_options.h): bound by add_render_options to their fields, or
  // as text (by JSON name: tiles, grid, look_from, look_at) that frame_params_from parses.
  FrameParams frame = cli_frame_defaults();
  std::map<std::string, std::string> text;
  // Animation: one frame (--frame N at --fps, or --time SECONDS) or a range (--frames 1-24x2, one EXR per
  // frame: '#'s in --output become the zero-padded frame number, else ".NNNN" goes before the extension).
  std::string frames;
};

void add_render_options(CLI::App& cmd, RenderOptions& o);
// Returns the process exit code; prints errors itself.
int run_render(const RenderOptions& o);
int run_make_demo(const std::string& dir);
int run_image_diff(const std::string& a, const std::string& b);
// The frame the options describe (shared with `envgrid-server submit`, so both mean the same render).
FrameParams frame_params_from(const RenderOptions& o);

// The files a render writes for one frame (a range's frame numbered as its EXR; empty: not asked for).
struct FrameOutputs {
  std::string exr, preview, samples_preview;
};
FrameOutputs frame_outputs(const RenderOptions& o, std::optional<int> frame);
// Checks, before any work, every file the render (or a range's frames) will write: each folder created
// when missing, writable, with room for the images (common/image/output_path.h); throws naming the path.
void check_render_outputs(const RenderOptions& o, const FrameParams& params, const std::optional<FrameRange>& range);

}  // namespace envgrid
