#include "common/render/camera_choice.h"

#include <cstdio>
#include <cstdlib>
#include <stdexcept>

#include "common/util/log.h"

namespace envgrid {

Vec3 parse_vec3(const std::string& text, const char* option) {
  Vec3 v;
  char extra;
  if (std::sscanf(text.c_str(), "%f,%f,%f%c", &v.x, &v.y, &v.z, &extra) != 3 || !is_finite(v))
    throw std::runtime_error(std::string(option) + ": expected X,Y,Z, got '" + text + "'");
  return v;
}

Camera choose_camera(const Scene& scene, const CameraRequest& o) {
  const float fov = o.fov_degrees * kPi / 180.0f;
  if (!o.look_from.empty()) {
    Vec3 from = parse_vec3(o.look_from, "--look-from");
    Vec3 to = o.look_at.empty()
                  ? (scene.bounds.empty() ? from + Vec3(0, 0, -1) : (scene.bounds.lo + scene.bounds.hi) * 0.5f)
                  : parse_vec3(o.look_at, "--look-at");
    if (length(to - from) <= 0) throw std::runtime_error("--look-at: the target equals the camera position");
    return Camera::look_at(from, to, fov);
  }
  if (!o.camera.empty()) {
    for (const auto& c : scene.cameras)
      if (c.name == o.camera) return c;
    char* end = nullptr;
    long idx = std::strtol(o.camera.c_str(), &end, 10);
    if (end && *end == 0 && idx >= 0 && idx < long(scene.cameras.size())) return scene.cameras[idx];
    std::string names;
    for (size_t i = 0; i < scene.cameras.size(); ++i)
      names += (i ? ", " : "") + std::to_string(i) + ":" + scene.cameras[i].name;
    throw std::runtime_error("--camera: no camera '" + o.camera + "' in " + scene.source_path +
                             " (cameras: " + (names.empty() ? "none" : names) + ")");
  }
  if (!scene.cameras.empty()) return scene.cameras[0];
  if (scene.bounds.empty()) return Camera::look_at({0, 0, 0}, {0, 0, -1}, fov);
  // Automatic framing: the bounding sphere fills the vertical field of view, seen from the front-up-right.
  Vec3 center = (scene.bounds.lo + scene.bounds.hi) * 0.5f;
  float radius = 0.5f * length(scene.bounds.hi - scene.bounds.lo);
  float distance = radius / std::sin(0.5f * fov) * 1.05f;
  Vec3 dir = normalize(Vec3(0.35f, 0.3f, 1.0f));
  log_info("no camera in the scene: framing its bounds", {{"distance", std::to_string(distance)}});
  return Camera::look_at(center + dir * distance, center, fov);
}

}  // namespace envgrid
