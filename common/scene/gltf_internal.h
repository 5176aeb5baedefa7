// The glTF loader's internals, shared by its files (gltf_*.cpp): the Loader that turns tinygltf's model
// into a Scene, its error, and the extensions it models. Only the loader's files include this.
#pragma once
#include <tiny_gltf.h>

#include <cstddef>
#include <cstdint>
#include <map>
#include <optional>
#include <set>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "common/scene/animation.h"
#include "common/scene/scene.h"

namespace envgrid::gltf {

// KHR_mesh_quantization: attributes as (normalised) integers, which read_floats converts anyway.
inline const std::set<std::string> kSupportedExtensions = {
    "KHR_texture_transform",      "KHR_mesh_quantization", "KHR_materials_emissive_strength",
    "KHR_materials_transmission", "KHR_materials_ior",     "KHR_materials_specular",
    "KHR_lights_punctual"};

struct LoadError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// An accessor's elements, checked to lie inside their buffer: the first one's bytes, and the stride.
struct ElementRange {
  const unsigned char* base = nullptr;
  size_t stride = 0, count = 0;
};

// tinygltf's model -> the Scene (load), or its animation alone (animation_only). Every failure throws
// a LoadError naming the file and, by its JSON path, what is wrong.
class Loader {
 public:
  Loader(const std::string& path, const tinygltf::Model& model, Scene& scene, std::optional<double> time = {})
      : path_(path), model_(model), scene_(scene), time_(time) {}

  [[noreturn]] void fail(const std::string& what) const { throw LoadError(path_ + ": " + what); }

  void load();  // gltf_loader.cpp
  // The animation alone, without loading the scene (load_gltf_animation).
  SceneAnimation animation_only() const { return read_animation(); }

  size_t skipped_ = 0;
  SceneAnimation animation_;
  std::vector<Lamp> lamps_;

 private:
  // Accessors and buffer views, every index and byte range checked (gltf_accessors.cpp).
  bool present_index(int value, size_t count, const std::string& json_path, const char* kind) const;
  const tinygltf::Accessor& accessor(int index, const std::string& what) const;
  ElementRange elements(const tinygltf::Accessor& acc, int index, const std::string& what) const;
  const unsigned char* view_range(int view_index, size_t offset, size_t bytes) const;
  std::vector<float> read_floats(int accessor_index, int components, const std::string& what) const;
  void apply_sparse(const tinygltf::Accessor& acc, int accessor_index, int components, std::vector<float>& out) const;
  std::vector<uint32_t> read_indices(int accessor_index, const std::string& what) const;

  // Materials and their textures (gltf_materials.cpp).
  template <class Info>
  TextureSlot texture_slot(const Info& info, bool srgb, const std::string& what, const std::string& json_path);
  int texture_slot_index(int index, int texcoord, bool srgb, const std::string& what, const std::string& json_path);
  void load_textures();
  void load_materials();

  // The animation channels (gltf_animation.cpp).
  SceneAnimation read_animation() const;

  // The node hierarchy and what it places (gltf_nodes.cpp).
  Mat4 node_matrix(int node_index, const tinygltf::Node& n) const;
  void visit(int node_index, const Mat4& parent, int depth, const std::string& json_path);
  void add_lamp(int index, const Mat4& world);
  void add_camera(const tinygltf::Node& node, int camera_index, const Mat4& world);

  // A mesh's prototype, loaded on first use (gltf_meshes.cpp).
  int prototype(int mesh_index);

  std::string path_;
  const tinygltf::Model& model_;
  Scene& scene_;
  std::vector<int> prototype_of_mesh_;
  std::set<int> on_path_;
  std::map<std::pair<int, bool>, int> texture_cache_;
  std::optional<double> time_;  // unset: the nodes' own transforms (the file's rest pose)
};

// tinygltf's image decoder (stb_image) with a size limit and the image's file name added to its error
// (gltf_materials.cpp).
bool decode_image_naming_it(tinygltf::Image* image, const int index, std::string* err, std::string* warn, int req_w,
                            int req_h, const unsigned char* bytes, int size, void* user);

}  // namespace envgrid::gltf
