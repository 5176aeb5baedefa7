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

// Texels of an equirectangular map (ALGORITHM.md §1) of the analytic sky: a gradient, a ground, a sun
// disk evaluated at each texel centre.
std::vector<Vec3> make_sun_sky_texels(int width, int height, const SunSky& sky = {});

// Writes DIR/room.gltf, DIR/room.bin and DIR/sky.exr. Returns the path of room.gltf.
std::string write_demo_scene(const std::string& dir);

}  // namespace envgrid
