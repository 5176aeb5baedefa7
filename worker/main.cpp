// envgrid-worker: renders locally (`render`), writes the demo scene (`make-demo`).
#include <CLI/CLI.hpp>

#include "worker/render_command.h"
#include "worker/work_command.h"

int main(int argc, char** argv) {
  CLI::App app{"envgrid worker: adaptive environment sampling path tracer"};
  app.require_subcommand(1);
  envgrid::RenderOptions render;
  auto* render_cmd = app.add_subcommand("render", "Render a glTF scene lit by an environment map to OpenEXR");
  envgrid::add_render_options(*render_cmd, render);
  std::string demo_dir = "demo";
  auto* demo_cmd = app.add_subcommand("make-demo", "Write the demo scene (room.gltf, sky.exr) into a folder");
  demo_cmd->add_option("dir", demo_dir, "Output folder")->capture_default_str();
  envgrid::WorkOptions work;
  auto* work_cmd = app.add_subcommand("work", "Run as a farm worker daemon against an envgrid-server");
  envgrid::add_work_options(*work_cmd, work);
  std::string diff_a, diff_b;
  auto* diff_cmd = app.add_subcommand("image-diff", "Exit 0 when two images have bit-identical RGBA pixels");
  diff_cmd->add_option("a", diff_a)->required();
  diff_cmd->add_option("b", diff_b)->required();
  CLI11_PARSE(app, argc, argv);
  if (*render_cmd) return envgrid::run_render(render);
  if (*work_cmd) return envgrid::run_work(work);
  if (*diff_cmd) return envgrid::run_image_diff(diff_a, diff_b);
  if (*demo_cmd) return envgrid::run_make_demo(demo_dir);
  return 2;
}
