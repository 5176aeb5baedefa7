// The product's own demo: a room lit only through a window by an analytic sun-and-sky map. Made in
// code, because the product ships no third-party data.
#pragma once
#include <string>
#include <vector>

#include "common/math/vec.h"

namespace envgrid {

struct SunSky {
  Vec3 sun_direction = normalize(Vec3(0.75f, 0.55f, -0.35f));  // towards the sun, world space
  float sun_radius_degrees = 1.5f;
  Vec3 sun_radiance{4000.0f, 3600.0f, 3000.0f};
  Vec3 zenith{0.25f, 0.45f, 1.0f}, horizon{0.9f, 0.95f, 1.1f}, ground{0.18f, 0.16f, 0.14f};
};

// Texels of an equirectangular map (docs/method/algorithm.md §1) of the analytic sky: a gradient, a ground, a sun
// disk evaluated at each texel centre.
std::vector<Vec3> make_sun_sky_texels(int width, int height, const SunSky& sky = {});

// Writes DIR/room.gltf, DIR/room.bin and DIR/sky.exr. Returns the path of room.gltf.
std::string write_demo_scene(const std::string& dir);

// The demo room with its floor's material given: the adaptive sampler's hard cases (a glossy floor under
// a sun through the window; a matte one whose sun patch has sharp shadow edges). Writes DIR/NAME.gltf,
// DIR/NAME.bin and DIR/sky.exr (map_width x map_width / 2); returns the .gltf path.
struct WindowRoom {
  std::string name = "room";
  Vec3 floor_color{0.45f, 0.3f, 0.2f};
  float floor_roughness = 0.5f, floor_metallic = 0;
  int map_width = 1024;
};
std::string write_window_room(const std::string& dir, const WindowRoom& room);

}  // namespace envgrid
