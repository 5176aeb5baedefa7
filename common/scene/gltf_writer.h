// Writes small glTF 2.0 scenes (.gltf + .bin): the demo scene and the tests' procedural scenes are made
// with it, so that they go through the same loader as users' files.
#pragma once
#include <array>
#include <optional>
#include <string>
#include <vector>

#include "common/math/vec.h"

namespace envgrid {

struct MeshData {
  std::vector<Vec3> positions;
  std::vector<Vec3> normals;  // optional
  std::vector<Vec2> uvs;      // optional
  std::vector<uint32_t> indices;
};

// Building blocks (outward-facing unless stated).
MeshData make_box(Vec3 lo, Vec3 hi, bool inward = false);
MeshData make_sphere(Vec3 center, float radius, int rings, int segments);
MeshData make_quad(Vec3 corner, Vec3 edge_u, Vec3 edge_v);  // normal = cross(edge_u, edge_v)
void append_mesh(MeshData& into, const MeshData& add);

struct MaterialDesc {
  std::string name;
  Vec3 base_color{0.8f, 0.8f, 0.8f};
  float metallic = 0, roughness = 1;
  std::optional<float> specular;  // KHR_materials_specular specularFactor
  Vec3 emissive{0, 0, 0};
  float emissive_strength = 1;
  float transmission = 0;
  bool double_sided = true;
  std::string base_color_texture_uri;  // optional, relative to the .gltf
};

struct NodeDesc {
  std::string name;
  int mesh = -1, camera = -1;
  Vec3 translation{0, 0, 0};
  std::array<float, 4> rotation{0, 0, 0, 1};  // quaternion x, y, z, w
  Vec3 scale{1, 1, 1};
  std::vector<int> children;
};

// One channel of an animation: `values` holds 3 (translation, scale) or 4 (rotation) numbers per key, three
// times that for CUBICSPLINE (in-tangent, value, out-tangent), as glTF stores them.
struct AnimationChannelDesc {
  int node = -1;
  std::string path;  // translation | rotation | scale
  std::string interpolation = "LINEAR";
  std::vector<float> times;
  std::vector<float> values;
};

struct AnimationDesc {
  std::string name;
  std::vector<AnimationChannelDesc> channels;
};

// The rotation (quaternion x, y, z, w) of a camera node at `from` looking at `to` (+Y up).
std::array<float, 4> look_at_rotation(Vec3 from, Vec3 to);

class GltfWriter {
 public:
  int add_material(const MaterialDesc& m);
  int add_mesh(const MeshData& mesh, int material, const std::string& name = "");
  int add_camera(float yfov_radians, const std::string& name = "");
  int add_node(const NodeDesc& node, bool root = true);
  // Node placing a camera at `from` looking at `to` (+Y up).
  int add_camera_node(int camera, Vec3 from, Vec3 to, const std::string& name = "camera");
  int add_animation(const AnimationDesc& animation);
  // Writes path (.gltf) and path without extension + ".bin". Throws on I/O failure.
  void write(const std::string& gltf_path) const;

 private:
  struct MeshRecord {
    MeshData data;
    int material;
    std::string name;
  };
  std::vector<MaterialDesc> materials_;
  std::vector<MeshRecord> meshes_;
  std::vector<std::pair<float, std::string>> cameras_;
  std::vector<NodeDesc> nodes_;
  std::vector<int> roots_;
  std::vector<AnimationDesc> animations_;
};

// A linear-RGB equirectangular map written as float EXR.
void write_env_exr(const std::string& path, int width, int height, const std::vector<Vec3>& texels);

}  // namespace envgrid
