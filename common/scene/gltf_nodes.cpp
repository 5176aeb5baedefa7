// The glTF loader's node hierarchy: each node's transform (posed by the animation at the load's time),
// and the mesh instances, cameras and KHR_lights_punctual lamps it places.
#include <cmath>

#include "common/scene/gltf_internal.h"
#include "common/util/log.h"

namespace envgrid::gltf {

// A node's local matrix: its own matrix or TRS, with the animated properties at the load's time.
Mat4 Loader::node_matrix(int node_index, const tinygltf::Node& n) const {
  Mat4 m;
  if (n.matrix.size() == 16) {
    for (int i = 0; i < 16; ++i) m.m[i] = float(n.matrix[i]);
    return m;
  }
  NodeTransform trs;
  if (n.translation.size() == 3)
    for (int i = 0; i < 3; ++i) trs.translation[i] = n.translation[i];
  if (n.rotation.size() == 4)
    for (int i = 0; i < 4; ++i) trs.rotation[i] = n.rotation[i];
  if (n.scale.size() == 3)
    for (int i = 0; i < 3; ++i) trs.scale[i] = n.scale[i];
  if (time_) animation_.apply(node_index, *time_, trs);
  Mat4 t, r, s;
  for (int i = 0; i < 3; ++i) t.at(i, 3) = float(trs.translation[i]);
  {
    double x = trs.rotation[0], y = trs.rotation[1], z = trs.rotation[2], w = trs.rotation[3];
    double len = std::sqrt(x * x + y * y + z * z + w * w);
    if (len > 0) {
      x /= len;
      y /= len;
      z /= len;
      w /= len;
    }
    r.at(0, 0) = float(1 - 2 * (y * y + z * z));
    r.at(0, 1) = float(2 * (x * y - z * w));
    r.at(0, 2) = float(2 * (x * z + y * w));
    r.at(1, 0) = float(2 * (x * y + z * w));
    r.at(1, 1) = float(1 - 2 * (x * x + z * z));
    r.at(1, 2) = float(2 * (y * z - x * w));
    r.at(2, 0) = float(2 * (x * z - y * w));
    r.at(2, 1) = float(2 * (y * z + x * w));
    r.at(2, 2) = float(1 - 2 * (x * x + y * y));
  }
  for (int i = 0; i < 3; ++i) s.at(i, i) = float(trs.scale[i]);
  return t * r * s;
}

void Loader::visit(int node_index, const Mat4& parent, int depth, const std::string& json_path) {
  if (node_index < 0 || node_index >= int(model_.nodes.size()))
    fail(json_path + " = " + std::to_string(node_index) + " is not one of the file's " +
         std::to_string(model_.nodes.size()) + " nodes");
  if (depth > 256) fail("node hierarchy deeper than 256 levels (a cycle?) at node " + std::to_string(node_index));
  if (!on_path_.insert(node_index).second) fail("node " + std::to_string(node_index) + " is its own ancestor (cycle)");
  const auto& node = model_.nodes[node_index];
  const std::string node_path = "nodes[" + std::to_string(node_index) + "]";
  Mat4 world = parent * node_matrix(node_index, node);
  if (present_index(node.mesh, model_.meshes.size(), node_path + ".mesh", "meshes")) {
    int proto = prototype(node.mesh);
    if (proto >= 0) {
      Instance inst;
      inst.mesh = proto;
      inst.to_world = world;
      inst.normal_to_world = world.normal_matrix();
      scene_.instances.push_back(inst);
    }
  }
  if (present_index(node.camera, model_.cameras.size(), node_path + ".camera", "cameras"))
    add_camera(node, node.camera, world);
  if (auto ext = node.extensions.find("KHR_lights_punctual"); ext != node.extensions.end()) {
    const std::string at = node_path + ".extensions.KHR_lights_punctual.light";
    if (!ext->second.IsObject() || !ext->second.Has("light") || !ext->second.Get("light").IsNumber())
      fail(at + " is required (an index into the file's lights)");
    const double index = ext->second.Get("light").GetNumberAsDouble();
    if (index != std::floor(index) || index < 0 || index >= double(model_.lights.size()))
      fail(at + " = " + std::to_string(index) + " is not one of the file's " + std::to_string(model_.lights.size()) +
           " lights");
    add_lamp(int(index), world);
  }
  for (size_t c = 0; c < node.children.size(); ++c)
    visit(node.children[c], world, depth + 1, node_path + ".children[" + std::to_string(c) + "]");
  on_path_.erase(node_index);
}

// A KHR_lights_punctual light placed by its node: at the node's origin, shining down its -Z.
void Loader::add_lamp(int index, const Mat4& world) {
  const tinygltf::Light& gl = model_.lights[size_t(index)];
  const std::string at = "extensions.KHR_lights_punctual.lights[" + std::to_string(index) + "]";
  Vec3 color(1, 1, 1);
  if (!gl.color.empty()) {
    if (gl.color.size() != 3) fail(at + ".color must have 3 components, has " + std::to_string(gl.color.size()));
    color = Vec3(float(gl.color[0]), float(gl.color[1]), float(gl.color[2]));
    if (!is_finite(color) || color.x < 0 || color.y < 0 || color.z < 0)
      fail(at + ".color must be finite and non-negative");
  }
  if (!std::isfinite(gl.intensity) || gl.intensity < 0)
    fail(at + ".intensity = " + std::to_string(gl.intensity) + " must be finite and non-negative");
  const Vec3 position = world.point(Vec3(0, 0, 0));
  const Vec3 axis = world.vector(Vec3(0, 0, -1));
  if (gl.type != "point" && !(length(axis) > 0)) fail(at + ": its node's transform has no direction (a zero scale)");
  Lamp lamp;
  if (gl.type == "point") {
    lamp = make_point_lamp(position, color, float(gl.intensity));
  } else if (gl.type == "spot") {
    const double inner = gl.spot.innerConeAngle, outer = gl.spot.outerConeAngle;
    if (!(outer > 0 && outer <= kPi / 2 + 1e-6))
      fail(at + ".spot.outerConeAngle = " + std::to_string(outer) + " is not in (0, pi/2]");
    if (!(inner >= 0 && inner < outer))
      fail(at + ".spot.innerConeAngle = " + std::to_string(inner) + " is not in [0, outerConeAngle)");
    lamp = make_spot_lamp(position, axis, color, float(gl.intensity), float(inner), float(outer));
  } else if (gl.type == "directional") {
    lamp = make_directional_lamp(axis, color, float(gl.intensity));
  } else {
    fail(at + ".type = '" + gl.type + "' is not point, spot or directional");
  }
  lamp.name = gl.name.empty() ? "lights[" + std::to_string(index) + "]" : gl.name;
  lamps_.push_back(lamp);
}

void Loader::add_camera(const tinygltf::Node& node, int camera_index, const Mat4& world) {
  const auto& gc = model_.cameras[camera_index];
  if (gc.type != "perspective" && gc.type != "orthographic")
    fail("cameras[" + std::to_string(camera_index) + "].type = '" + gc.type + "' is not perspective or orthographic");
  if (gc.type != "perspective") {
    log_warn("skipped a non-perspective camera", {{"file", path_}, {"camera", gc.name}});
    return;
  }
  Camera c;
  c.name = !gc.name.empty() ? gc.name : node.name;
  c.position = world.point(Vec3(0, 0, 0));
  c.forward = normalize(world.vector(Vec3(0, 0, -1)));
  c.up = normalize(world.vector(Vec3(0, 1, 0)));
  c.right = normalize(cross(c.forward, c.up));
  c.up = cross(c.right, c.forward);
  c.yfov = float(gc.perspective.yfov);
  if (!(c.yfov > 0 && c.yfov < kPi))
    fail("camera '" + c.name + "' has yfov " + std::to_string(c.yfov) + " outside (0, pi)");
  scene_.cameras.push_back(c);
}

}  // namespace envgrid::gltf
