#include "common/scene/demo_scene.h"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "common/scene/gltf_writer.h"

namespace envgrid {

std::vector<Vec3> make_sun_sky_texels(int width, int height, const SunSky& sky) {
  std::vector<Vec3> t(size_t(width) * height);
  const float cos_sun = std::cos(sky.sun_radius_degrees * kPi / 180.0f);
  for (int j = 0; j < height; ++j)
    for (int i = 0; i < width; ++i) {
      float s = (i + 0.5f) / width, tt = (j + 0.5f) / height;
      float theta = kPi * tt, alpha = 2 * kPi * (s - 0.5f);
      Vec3 d(std::sin(theta) * std::cos(alpha), std::cos(theta), std::sin(theta) * std::sin(alpha));
      Vec3 c;
      if (d.y >= 0) {
        float k = std::pow(1 - d.y, 3.0f);
        c = sky.zenith * (1 - k) + sky.horizon * k;
      } else {
        c = sky.ground;
      }
      if (dot(d, sky.sun_direction) >= cos_sun) c = sky.sun_radiance;
      t[size_t(j) * width + i] = c;
    }
  return t;
}

std::string write_demo_scene(const std::string& dir) { return write_window_room(dir, WindowRoom{}); }

std::string write_window_room(const std::string& dir, const WindowRoom& room) {
  namespace fs = std::filesystem;
  fs::create_directories(dir);
  GltfWriter w;
  int wall = w.add_material({.name = "wall", .base_color = {0.8f, 0.78f, 0.74f}, .roughness = 0.9f});
  int floor = w.add_material({.name = "floor",
                              .base_color = room.floor_color,
                              .metallic = room.floor_metallic,
                              .roughness = room.floor_roughness});
  int box_red = w.add_material({.name = "box", .base_color = {0.7f, 0.15f, 0.1f}, .roughness = 0.6f});
  int metal = w.add_material({.name = "metal", .base_color = {0.95f, 0.8f, 0.5f}, .metallic = 1, .roughness = 0.25f});

  // Room interior: x in [-2, 2], y in [0, 3], z in [-3, 3]; a window in the +X wall.
  const float X = 2, Y = 3, Z = 3;
  const float wz0 = -1.2f, wz1 = 1.0f, wy0 = 1.0f, wy1 = 2.3f;
  MeshData walls;
  append_mesh(walls, make_quad({-X, Y, -Z}, {0, 0, 2 * Z}, {2 * X, 0, 0}));  // ceiling, facing down
  append_mesh(walls, make_quad({-X, 0, -Z}, {2 * X, 0, 0}, {0, Y, 0}));      // back wall z = -3, facing +z
  append_mesh(walls, make_quad({X, 0, Z}, {-2 * X, 0, 0}, {0, Y, 0}));       // front wall z = +3, facing -z
  append_mesh(walls, make_quad({-X, 0, Z}, {0, 0, -2 * Z}, {0, Y, 0}));      // left wall x = -2, facing +x
  // Window wall x = +2, facing -x, around the opening.
  auto window_wall = [&](float z0, float z1, float y0, float y1) {
    append_mesh(walls, make_quad({X, y0, z0}, {0, 0, z1 - z0}, {0, y1 - y0, 0}));
  };
  window_wall(-Z, wz0, 0, Y);
  window_wall(wz1, Z, 0, Y);
  window_wall(wz0, wz1, 0, wy0);
  window_wall(wz0, wz1, wy1, Y);
  int walls_mesh = w.add_mesh(walls, wall, "walls");
  int floor_mesh = w.add_mesh(make_quad({-X, 0, -Z}, {0, 0, 2 * Z}, {2 * X, 0, 0}), floor, "floor");
  // Outside shell (thickness) so the walls are not paper-thin seen from the sun.
  // Its +X face is cut around the window like the inner wall.
  MeshData shell;
  const float o = 0.2f;
  append_mesh(shell, make_quad({-X - o, Y + o, -Z - o}, {2 * X + 2 * o, 0, 0}, {0, 0, 2 * Z + 2 * o}));  // roof, up
  append_mesh(shell, make_quad({-X - o, -o, -Z - o}, {0, 0, 2 * Z + 2 * o}, {2 * X + 2 * o, 0, 0}));     // bottom, down
  append_mesh(shell, make_quad({-X - o, -o, -Z - o}, {0, Y + 2 * o, 0}, {2 * X + 2 * o, 0, 0}));  // z-, facing -z
  append_mesh(shell, make_quad({-X - o, -o, Z + o}, {2 * X + 2 * o, 0, 0}, {0, Y + 2 * o, 0}));   // z+, facing +z
  append_mesh(shell, make_quad({-X - o, -o, -Z - o}, {0, 0, 2 * Z + 2 * o}, {0, Y + 2 * o, 0}));  // x-, facing -x
  auto outer = [&](float z0, float z1, float y0, float y1) {
    append_mesh(shell, make_quad({X + o, y0, z0}, {0, y1 - y0, 0}, {0, 0, z1 - z0}));  // facing +x
  };
  outer(-Z - o, wz0, -o, Y + o);
  outer(wz1, Z + o, -o, Y + o);
  outer(wz0, wz1, -o, wy0);
  outer(wz0, wz1, wy1, Y + o);
  // Window reveals (the wall's thickness inside the opening).
  append_mesh(shell, make_quad({X, wy0, wz0}, {o, 0, 0}, {0, 0, wz1 - wz0}));  // sill, up
  append_mesh(shell, make_quad({X, wy1, wz0}, {0, 0, wz1 - wz0}, {o, 0, 0}));  // lintel, down
  append_mesh(shell, make_quad({X, wy0, wz0}, {0, wy1 - wy0, 0}, {o, 0, 0}));  // side, +z
  append_mesh(shell, make_quad({X, wy0, wz1}, {o, 0, 0}, {0, wy1 - wy0, 0}));  // side, -z
  int shell_mesh = w.add_mesh(shell, wall, "shell");
  int box_mesh = w.add_mesh(make_box({-0.35f, 0, -0.35f}, {0.35f, 0.7f, 0.35f}), box_red, "box");
  int ball_mesh = w.add_mesh(make_sphere({0, 0.45f, 0}, 0.45f, 24, 48), metal, "ball");

  w.add_node({.name = "walls", .mesh = walls_mesh});
  w.add_node({.name = "floor", .mesh = floor_mesh});
  w.add_node({.name = "shell", .mesh = shell_mesh});
  // The same box mesh twice: two instances of one prototype.
  w.add_node(
      {.name = "box_a", .mesh = box_mesh, .translation = {0.6f, 0, -1.6f}, .rotation = {0, 0.2588f, 0, 0.9659f}});
  w.add_node({.name = "box_b", .mesh = box_mesh, .translation = {-0.9f, 0, -2.2f}, .scale = {1, 1.6f, 1}});
  w.add_node({.name = "ball", .mesh = ball_mesh, .translation = {-0.6f, 0, 0.3f}});
  int cam = w.add_camera(60.0f * kPi / 180.0f, "main");
  w.add_camera_node(cam, {-1.6f, 1.6f, 2.6f}, {0.6f, 0.7f, -1.0f}, "main_camera");

  std::string gltf = (fs::path(dir) / (room.name + ".gltf")).string();
  w.write(gltf);
  SunSky sky;
  const int mw = room.map_width, mh = std::max(1, room.map_width / 2);
  write_env_exr((fs::path(dir) / "sky.exr").string(), mw, mh, make_sun_sky_texels(mw, mh, sky));
  return gltf;
}

}  // namespace envgrid
