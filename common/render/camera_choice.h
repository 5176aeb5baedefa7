// Which camera a render uses: a scene camera by name or index, an explicit look-from/look-at, or an
// automatic framing of the scene bounds when the scene has no camera.
#pragma once
#include <string>

#include "common/scene/scene.h"

namespace envgrid {

struct CameraRequest {
  std::string camera;              // name or index; empty = the first scene camera
  std::string look_from, look_at;  // "X,Y,Z"; look_from overrides the scene camera
  float fov_degrees = 50;          // for look_from and automatic framing
};

// Throws std::runtime_error naming the option and the problem.
Camera choose_camera(const Scene& scene, const CameraRequest& request);
Vec3 parse_vec3(const std::string& text, const char* option);

}  // namespace envgrid
