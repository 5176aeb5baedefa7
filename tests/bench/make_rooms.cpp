// Writes the adaptive sampler's hard cases (issue 22) as glTF for envgrid-bench: the demo room with a
// glossy dielectric floor, a polished metal floor, and a matte floor (the sun patch's sharp shadow
// edges), all under the demo's analytic sun and sky (sky.exr beside them).
#include <CLI/CLI.hpp>
#include <cstdio>

#include "common/scene/demo_scene.h"

int main(int argc, char** argv) {
  CLI::App app{"envgrid: write the sampler's hard-case rooms"};
  std::string dir = "rooms";
  app.add_option("dir", dir, "Output folder")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  using envgrid::WindowRoom;
  for (const WindowRoom& r :
       {WindowRoom{.name = "glossy_floor", .floor_roughness = 0.15f},
        WindowRoom{
            .name = "metal_floor", .floor_color = {0.9f, 0.9f, 0.9f}, .floor_roughness = 0.25f, .floor_metallic = 1},
        WindowRoom{.name = "matte_floor", .floor_roughness = 1.0f}})
    std::printf("%s\n", envgrid::write_window_room(dir, r).c_str());
  return 0;
}
