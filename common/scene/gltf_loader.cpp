#include "common/scene/gltf_loader.h"

#include <stb/stb_image.h>
#include <tiny_gltf.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <map>
#include <set>
#include <stdexcept>

#include "common/util/log.h"
#include "common/util/sha256.h"

namespace envgrid {
namespace {

namespace fs = std::filesystem;

const std::set<std::string> kSupportedExtensions = {"KHR_materials_emissive_strength", "KHR_materials_transmission",
                                                    "KHR_materials_ior", "KHR_materials_specular"};

struct LoadError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

class Loader {
 public:
  Loader(const std::string& path, const tinygltf::Model& model, Scene& scene) : path_(path), model_(model), scene_(scene) {}

  [[noreturn]] void fail(const std::string& what) const { throw LoadError(path_ + ": " + what); }

  // Reads an accessor as `components` floats per element (normalised integers are converted).
  std::vector<float> read_floats(int accessor_index, int components, const std::string& what) const {
    const auto& acc = accessor(accessor_index, what);
    if (tinygltf::GetNumComponentsInType(acc.type) != components)
      fail(what + ": accessor " + std::to_string(accessor_index) + " has " +
           std::to_string(tinygltf::GetNumComponentsInType(acc.type)) + " components, expected " +
           std::to_string(components));
    const ElementRange range = elements(acc, accessor_index, what);
    std::vector<float> out(range.count * components);
    for_each_element(range, [&](size_t i, const unsigned char* src) {
      for (int c = 0; c < components; ++c) out[i * components + c] = component_as_float(acc, src, c);
    });
    return out;
  }

  std::vector<uint32_t> read_indices(int accessor_index, const std::string& what) const {
    const auto& acc = accessor(accessor_index, what);
    if (acc.type != TINYGLTF_TYPE_SCALAR) fail(what + ": index accessor is not SCALAR");
    const ElementRange range = elements(acc, accessor_index, what);
    std::vector<uint32_t> out(range.count);
    for_each_element(range, [&](size_t i, const unsigned char* src) {
      switch (acc.componentType) {
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: out[i] = *src; break;
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: { uint16_t v; std::memcpy(&v, src, 2); out[i] = v; break; }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: { uint32_t v; std::memcpy(&v, src, 4); out[i] = v; break; }
        default: fail(what + ": index component type " + std::to_string(acc.componentType) + " is not an unsigned integer");
      }
    });
    return out;
  }

  void load() {
    for (const auto& ext : model_.extensionsRequired)
      if (!kSupportedExtensions.count(ext)) fail("required extension " + ext + " is not supported");
    load_textures();
    load_materials();
    prototype_of_mesh_.assign(model_.meshes.size(), -2);
    int scene_index = model_.defaultScene >= 0 ? model_.defaultScene : 0;
    if (!model_.scenes.empty()) {
      if (scene_index >= int(model_.scenes.size())) fail("defaultScene " + std::to_string(scene_index) + " does not exist");
      for (int root : model_.scenes[scene_index].nodes) visit(root, Mat4(), 0);
    }
    if (skipped_ > 0)
      log_warn("skipped non-triangle primitives", {{"file", path_}, {"count", std::to_string(skipped_)}});
  }

  size_t skipped_ = 0;

 private:
  const tinygltf::Accessor& accessor(int index, const std::string& what) const {
    if (index < 0 || index >= int(model_.accessors.size()))
      fail(what + ": accessor " + std::to_string(index) + " does not exist");
    const auto& acc = model_.accessors[index];
    if (acc.sparse.isSparse) fail(what + ": sparse accessor " + std::to_string(index) + " is not supported");
    return acc;
  }

  struct ElementRange {
    const unsigned char* base = nullptr;
    size_t stride = 0, count = 0;
  };

  // Checks that the accessor's elements lie inside its buffer view and buffer, before anything is
  // allocated for them (a header may claim any count).
  ElementRange elements(const tinygltf::Accessor& acc, int index, const std::string& what) const {
    if (acc.count == 0) return {};
    if (acc.bufferView < 0) fail(what + ": accessor " + std::to_string(index) + " has no bufferView");
    if (acc.bufferView >= int(model_.bufferViews.size()))
      fail(what + ": accessor " + std::to_string(index) + " names bufferView " + std::to_string(acc.bufferView) +
           " which does not exist");
    const auto& view = model_.bufferViews[acc.bufferView];
    if (view.buffer < 0 || view.buffer >= int(model_.buffers.size()))
      fail(what + ": bufferView " + std::to_string(acc.bufferView) + " names a buffer that does not exist");
    const auto& buffer = model_.buffers[view.buffer];
    const int comp_size = tinygltf::GetComponentSizeInBytes(acc.componentType);
    const int ncomp = tinygltf::GetNumComponentsInType(acc.type);
    if (comp_size <= 0 || ncomp <= 0) fail(what + ": accessor " + std::to_string(index) + " has an invalid type");
    const size_t elem_size = size_t(comp_size) * ncomp;
    const size_t stride = view.byteStride ? view.byteStride : elem_size;
    const bool fits = acc.count < (size_t(1) << 32) && view.byteOffset <= buffer.data.size() &&
                      view.byteLength <= buffer.data.size() - view.byteOffset && acc.byteOffset <= view.byteLength &&
                      (acc.count - 1) * stride + elem_size <= view.byteLength - acc.byteOffset;
    if (!fits)
      fail(what + ": accessor " + std::to_string(index) + " (" + std::to_string(acc.count) +
           " elements) reads past the end of bufferView " + std::to_string(acc.bufferView) + " / buffer " +
           std::to_string(view.buffer) + " (" + std::to_string(buffer.data.size()) + " bytes)");
    return {buffer.data.data() + view.byteOffset + acc.byteOffset, stride, acc.count};
  }

  template <class F>
  void for_each_element(const ElementRange& range, F&& f) const {
    for (size_t i = 0; i < range.count; ++i) f(i, range.base + i * range.stride);
  }

  static float component_as_float(const tinygltf::Accessor& acc, const unsigned char* src, int c) {
    switch (acc.componentType) {
      case TINYGLTF_COMPONENT_TYPE_FLOAT: { float v; std::memcpy(&v, src + 4 * c, 4); return v; }
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return acc.normalized ? src[c] / 255.0f : float(src[c]);
      case TINYGLTF_COMPONENT_TYPE_BYTE: { int8_t v; std::memcpy(&v, src + c, 1); return acc.normalized ? std::max(v / 127.0f, -1.0f) : float(v); }
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: { uint16_t v; std::memcpy(&v, src + 2 * c, 2); return acc.normalized ? v / 65535.0f : float(v); }
      case TINYGLTF_COMPONENT_TYPE_SHORT: { int16_t v; std::memcpy(&v, src + 2 * c, 2); return acc.normalized ? std::max(v / 32767.0f, -1.0f) : float(v); }
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: { uint32_t v; std::memcpy(&v, src + 4 * c, 4); return float(v); }
      default: return 0;
    }
  }

  // One decoded Texture per (glTF texture, colour space); created on first use by a material.
  int texture_slot(const tinygltf::TextureInfo& info, bool srgb, const std::string& what) {
    return texture_slot_index(info.index, info.texCoord, srgb, what);
  }
  int texture_slot_index(int index, int texcoord, bool srgb, const std::string& what) {
    if (index < 0) return -1;
    if (index >= int(model_.textures.size())) fail(what + ": texture " + std::to_string(index) + " does not exist");
    if (texcoord != 0) fail(what + ": texCoord " + std::to_string(texcoord) + " is not supported (only TEXCOORD_0)");
    auto key = std::make_pair(index, srgb);
    if (auto it = texture_cache_.find(key); it != texture_cache_.end()) return it->second;
    const auto& tex = model_.textures[index];
    if (tex.source < 0 || tex.source >= int(model_.images.size()))
      fail(what + ": texture " + std::to_string(index) + " has no image");
    const auto& img = model_.images[tex.source];
    std::string img_name = img.uri.empty() ? "image " + std::to_string(tex.source) : img.uri;
    if (img.image.empty() || img.width <= 0 || img.height <= 0)
      fail(what + ": image '" + img_name + "' could not be loaded or decoded");
    if (img.component < 1 || img.component > 4) fail("image '" + img_name + "' has an unsupported channel count");
    WrapMode ws = WrapMode::repeat, wt = WrapMode::repeat;
    if (tex.sampler >= 0 && tex.sampler < int(model_.samplers.size())) {
      auto mode = [](int m) {
        return m == TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE ? WrapMode::clamp
               : m == TINYGLTF_TEXTURE_WRAP_MIRRORED_REPEAT ? WrapMode::mirror : WrapMode::repeat;
      };
      ws = mode(model_.samplers[tex.sampler].wrapS);
      wt = mode(model_.samplers[tex.sampler].wrapT);
    }
    size_t expected = size_t(img.width) * img.height * img.component * (img.bits == 16 ? 2 : 1);
    if (img.image.size() < expected) fail("image '" + img_name + "' has fewer bytes than its size says");
    if (img.bits == 16)
      scene_.textures.push_back(Texture::from_16bit(img.width, img.height, img.component,
                                                    reinterpret_cast<const uint16_t*>(img.image.data()), srgb, ws, wt, img_name));
    else
      scene_.textures.push_back(Texture::from_8bit(img.width, img.height, img.component, img.image.data(), srgb, ws, wt, img_name));
    int slot = int(scene_.textures.size()) - 1;
    texture_cache_[key] = slot;
    return slot;
  }

  void load_textures() { scene_.textures.reserve(model_.textures.size() * 2); }

  static double number_or(const tinygltf::Value& obj, const char* key, double fallback) {
    if (!obj.IsObject() || !obj.Has(key)) return fallback;
    const auto& v = obj.Get(key);
    return v.IsNumber() ? v.GetNumberAsDouble() : fallback;
  }

  void load_materials() {
    for (size_t i = 0; i < model_.materials.size(); ++i) {
      const auto& gm = model_.materials[i];
      std::string what = "material " + std::to_string(i) + " '" + gm.name + "'";
      Material m;
      m.name = gm.name;
      const auto& pbr = gm.pbrMetallicRoughness;
      if (pbr.baseColorFactor.size() == 4) {
        m.base_color = Vec3(float(pbr.baseColorFactor[0]), float(pbr.baseColorFactor[1]), float(pbr.baseColorFactor[2]));
        m.base_alpha = float(pbr.baseColorFactor[3]);
      }
      m.base_color_texture = {texture_slot(pbr.baseColorTexture, true, what), 0};
      m.metallic = float(pbr.metallicFactor);
      m.roughness = float(pbr.roughnessFactor);
      m.metallic_roughness_texture = {texture_slot(pbr.metallicRoughnessTexture, false, what), 0};
      m.normal_texture = {texture_slot_index(gm.normalTexture.index, gm.normalTexture.texCoord, false, what), 0};
      m.normal_scale = float(gm.normalTexture.scale);
      if (gm.emissiveFactor.size() == 3)
        m.emissive = Vec3(float(gm.emissiveFactor[0]), float(gm.emissiveFactor[1]), float(gm.emissiveFactor[2]));
      m.emissive_texture = {texture_slot(gm.emissiveTexture, true, what), 0};
      m.alpha_mode = gm.alphaMode == "MASK" ? AlphaMode::mask : gm.alphaMode == "BLEND" ? AlphaMode::blend : AlphaMode::opaque;
      m.alpha_cutoff = float(gm.alphaCutoff);
      m.double_sided = gm.doubleSided;
      for (const auto& [name, value] : gm.extensions) {
        if (name == "KHR_materials_emissive_strength") {
          m.emissive_strength = float(number_or(value, "emissiveStrength", 1.0));
        } else if (name == "KHR_materials_transmission") {
          m.transmission = float(number_or(value, "transmissionFactor", 0.0));
          if (value.Has("transmissionTexture")) fail(what + ": transmissionTexture is not supported");
        } else if (name == "KHR_materials_ior") {
          m.ior = float(number_or(value, "ior", 1.5));
          if (!(m.ior >= 1.0f && m.ior < 10.0f)) fail(what + ": KHR_materials_ior ior " + std::to_string(m.ior) + " is out of range [1, 10)");
        } else if (name == "KHR_materials_specular") {
          m.specular = float(number_or(value, "specularFactor", 1.0));
          if (value.Has("specularColorFactor")) {
            const auto& c = value.Get("specularColorFactor");
            if (c.IsArray() && c.ArrayLen() == 3)
              m.specular_color = Vec3(float(c.Get(0).GetNumberAsDouble()), float(c.Get(1).GetNumberAsDouble()),
                                      float(c.Get(2).GetNumberAsDouble()));
          }
          if (value.Has("specularTexture") || value.Has("specularColorTexture"))
            fail(what + ": KHR_materials_specular textures are not supported");
        }
      }
      if (m.transmission > 0 && m.roughness > 0.0f) {
        log_warn("rough transmission is rendered as smooth glass", {{"file", path_}, {"material", gm.name}});
      }
      scene_.materials.push_back(m);
    }
  }

  static Mat4 node_matrix(const tinygltf::Node& n) {
    Mat4 m;
    if (n.matrix.size() == 16) {
      for (int i = 0; i < 16; ++i) m.m[i] = float(n.matrix[i]);
      return m;
    }
    Mat4 t, r, s;
    if (n.translation.size() == 3)
      for (int i = 0; i < 3; ++i) t.at(i, 3) = float(n.translation[i]);
    if (n.rotation.size() == 4) {
      double x = n.rotation[0], y = n.rotation[1], z = n.rotation[2], w = n.rotation[3];
      double len = std::sqrt(x * x + y * y + z * z + w * w);
      if (len > 0) { x /= len; y /= len; z /= len; w /= len; }
      r.at(0, 0) = float(1 - 2 * (y * y + z * z)); r.at(0, 1) = float(2 * (x * y - z * w)); r.at(0, 2) = float(2 * (x * z + y * w));
      r.at(1, 0) = float(2 * (x * y + z * w)); r.at(1, 1) = float(1 - 2 * (x * x + z * z)); r.at(1, 2) = float(2 * (y * z - x * w));
      r.at(2, 0) = float(2 * (x * z - y * w)); r.at(2, 1) = float(2 * (y * z + x * w)); r.at(2, 2) = float(1 - 2 * (x * x + y * y));
    }
    if (n.scale.size() == 3)
      for (int i = 0; i < 3; ++i) s.at(i, i) = float(n.scale[i]);
    return t * r * s;
  }

  void visit(int node_index, const Mat4& parent, int depth) {
    if (node_index < 0 || node_index >= int(model_.nodes.size()))
      fail("node " + std::to_string(node_index) + " does not exist");
    if (depth > 256) fail("node hierarchy deeper than 256 levels (a cycle?) at node " + std::to_string(node_index));
    if (!on_path_.insert(node_index).second) fail("node " + std::to_string(node_index) + " is its own ancestor (cycle)");
    const auto& node = model_.nodes[node_index];
    Mat4 world = parent * node_matrix(node);
    if (node.mesh >= 0) {
      if (node.mesh >= int(model_.meshes.size()))
        fail("node " + std::to_string(node_index) + " names mesh " + std::to_string(node.mesh) + " which does not exist");
      int proto = prototype(node.mesh);
      if (proto >= 0) {
        Instance inst;
        inst.mesh = proto;
        inst.to_world = world;
        inst.normal_to_world = world.normal_matrix();
        scene_.instances.push_back(inst);
      }
    }
    if (node.camera >= 0) add_camera(node, node.camera, world);
    for (int child : node.children) visit(child, world, depth + 1);
    on_path_.erase(node_index);
  }

  void add_camera(const tinygltf::Node& node, int camera_index, const Mat4& world) {
    if (camera_index >= int(model_.cameras.size())) fail("camera " + std::to_string(camera_index) + " does not exist");
    const auto& gc = model_.cameras[camera_index];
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
    if (!(c.yfov > 0 && c.yfov < kPi)) fail("camera '" + c.name + "' has yfov " + std::to_string(c.yfov) + " outside (0, pi)");
    scene_.cameras.push_back(c);
  }

  int prototype(int mesh_index) {
    if (prototype_of_mesh_[mesh_index] != -2) return prototype_of_mesh_[mesh_index];
    const auto& gm = model_.meshes[mesh_index];
    MeshPrototype proto;
    proto.name = gm.name;
    for (size_t p = 0; p < gm.primitives.size(); ++p) {
      const auto& gp = gm.primitives[p];
      std::string what = "mesh " + std::to_string(mesh_index) + " '" + gm.name + "' primitive " + std::to_string(p);
      int mode = gp.mode < 0 ? TINYGLTF_MODE_TRIANGLES : gp.mode;
      if (mode != TINYGLTF_MODE_TRIANGLES && mode != TINYGLTF_MODE_TRIANGLE_STRIP && mode != TINYGLTF_MODE_TRIANGLE_FAN) {
        ++skipped_;
        continue;
      }
      auto pos_it = gp.attributes.find("POSITION");
      if (pos_it == gp.attributes.end()) fail(what + ": no POSITION attribute");
      Primitive prim;
      auto pos = read_floats(pos_it->second, 3, what + " POSITION");
      size_t nv = pos.size() / 3;
      prim.positions.resize(nv);
      for (size_t i = 0; i < nv; ++i) {
        prim.positions[i] = Vec3(pos[3 * i], pos[3 * i + 1], pos[3 * i + 2]);
        if (!is_finite(prim.positions[i])) fail(what + ": POSITION " + std::to_string(i) + " is not finite");
      }
      if (auto it = gp.attributes.find("NORMAL"); it != gp.attributes.end()) {
        auto n = read_floats(it->second, 3, what + " NORMAL");
        if (n.size() / 3 != nv) fail(what + ": NORMAL count differs from POSITION count");
        prim.normals.resize(nv);
        for (size_t i = 0; i < nv; ++i) prim.normals[i] = Vec3(n[3 * i], n[3 * i + 1], n[3 * i + 2]);
      }
      if (auto it = gp.attributes.find("TEXCOORD_0"); it != gp.attributes.end()) {
        auto t = read_floats(it->second, 2, what + " TEXCOORD_0");
        if (t.size() / 2 != nv) fail(what + ": TEXCOORD_0 count differs from POSITION count");
        prim.uvs.resize(nv);
        for (size_t i = 0; i < nv; ++i) prim.uvs[i] = Vec2{t[2 * i], t[2 * i + 1]};
      }
      std::vector<uint32_t> idx;
      if (gp.indices >= 0) {
        idx = read_indices(gp.indices, what + " indices");
      } else {
        idx.resize(nv);
        for (size_t i = 0; i < nv; ++i) idx[i] = uint32_t(i);
      }
      for (size_t i = 0; i < idx.size(); ++i)
        if (idx[i] >= nv)
          fail(what + ": index " + std::to_string(idx[i]) + " at position " + std::to_string(i) + " is past the vertex count " +
               std::to_string(nv));
      prim.indices = to_triangle_list(idx, mode);
      if (prim.indices.empty()) continue;
      // -1 is tinygltf's "absent"; any other negative index is out of the schema's range (>= 0).
      if (gp.material >= int(model_.materials.size()) || gp.material < -1)
        fail(what + ": meshes[" + std::to_string(mesh_index) + "].primitives[" + std::to_string(p) +
             "].material = " + std::to_string(gp.material) + " is not one of the file's " +
             std::to_string(model_.materials.size()) + " materials");
      prim.material = gp.material;
      if (scene_.material(prim.material).normal_texture.texture >= 0 && !prim.uvs.empty()) compute_tangents(prim);
      proto.primitives.push_back(std::move(prim));
    }
    int result = -1;
    if (!proto.primitives.empty()) {
      scene_.meshes.push_back(std::move(proto));
      result = int(scene_.meshes.size()) - 1;
    }
    prototype_of_mesh_[mesh_index] = result;
    return result;
  }

  static std::vector<uint32_t> to_triangle_list(const std::vector<uint32_t>& idx, int mode) {
    std::vector<uint32_t> out;
    if (mode == TINYGLTF_MODE_TRIANGLES) {
      out.assign(idx.begin(), idx.begin() + (idx.size() / 3) * 3);
    } else if (mode == TINYGLTF_MODE_TRIANGLE_STRIP) {
      for (size_t i = 2; i < idx.size(); ++i) {
        if (i % 2 == 0) out.insert(out.end(), {idx[i - 2], idx[i - 1], idx[i]});
        else out.insert(out.end(), {idx[i - 1], idx[i - 2], idx[i]});
      }
    } else {
      for (size_t i = 2; i < idx.size(); ++i) out.insert(out.end(), {idx[0], idx[i - 1], idx[i]});
    }
    return out;
  }

  // Per-vertex tangents from UV derivatives (glTF asks for MikkTSpace when TANGENT is absent; this is
  // the same construction without MikkTSpace's splitting rules).
  static void compute_tangents(Primitive& prim) {
    size_t nv = prim.positions.size();
    std::vector<Vec3> tan(nv), bit(nv);
    for (size_t t = 0; t + 2 < prim.indices.size(); t += 3) {
      uint32_t a = prim.indices[t], b = prim.indices[t + 1], c = prim.indices[t + 2];
      Vec3 e1 = prim.positions[b] - prim.positions[a], e2 = prim.positions[c] - prim.positions[a];
      float du1 = prim.uvs[b].x - prim.uvs[a].x, dv1 = prim.uvs[b].y - prim.uvs[a].y;
      float du2 = prim.uvs[c].x - prim.uvs[a].x, dv2 = prim.uvs[c].y - prim.uvs[a].y;
      float det = du1 * dv2 - du2 * dv1;
      if (std::abs(det) < 1e-20f) continue;
      float r = 1.0f / det;
      // glTF uv has v pointing down the image; the tangent frame's bitangent follows +v of the texture.
      Vec3 tt = (e1 * dv2 - e2 * dv1) * r, bb = (e2 * du1 - e1 * du2) * r;
      for (uint32_t v : {a, b, c}) { tan[v] += tt; bit[v] += bb; }
    }
    prim.tangents.resize(nv);
    prim.tangent_signs.resize(nv);
    for (size_t v = 0; v < nv; ++v) {
      Vec3 n = prim.normals.empty() ? Vec3(0, 0, 1) : prim.normals[v];
      Vec3 t = normalize(tan[v] - n * dot(n, tan[v]));
      prim.tangents[v] = t;
      // glTF normal maps: green = +v of the uv (up in the texture is -v), so flip the handedness.
      prim.tangent_signs[v] = dot(cross(n, t), bit[v]) < 0 ? 1.0f : -1.0f;
    }
  }

  std::string path_;
  const tinygltf::Model& model_;
  Scene& scene_;
  std::vector<int> prototype_of_mesh_;
  std::set<int> on_path_;
  std::map<std::pair<int, bool>, int> texture_cache_;
};

std::vector<std::string> referenced_files(const std::string& path, const tinygltf::Model& model) {
  std::vector<std::string> files{path};
  fs::path dir = fs::path(path).parent_path();
  auto add = [&](const std::string& uri) {
    if (uri.empty() || uri.rfind("data:", 0) == 0) return;
    fs::path p = dir / uri;
    if (fs::exists(p)) files.push_back(p.string());
  };
  for (const auto& b : model.buffers) add(b.uri);
  for (const auto& i : model.images) add(i.uri);
  return files;
}

// tinygltf's decoder (stb_image) with the image's file name added to its error.
bool decode_image_naming_it(tinygltf::Image* image, const int index, std::string* err, std::string* warn, int req_w,
                            int req_h, const unsigned char* bytes, int size, void* user) {
  // A header that claims a huge image must not make the decoder allocate it.
  constexpr int64_t kMaxTextureTexels = int64_t(1) << 28;  // e.g. 16384 x 16384
  const std::string name = "image " + std::to_string(index) + (image->uri.empty() ? "" : " '" + image->uri + "'");
  auto refuse = [&](const std::string& why) {
    if (err) *err += name + ": " + why + "\n";
    return false;
  };
  auto too_large = [&](uint64_t w, uint64_t h) {
    return refuse(std::to_string(w) + " x " + std::to_string(h) + " texels is larger than the limit of 2^28 texels");
  };
  if (size >= 24 && std::memcmp(bytes, "\x89PNG\r\n\x1a\n", 8) == 0) {
    // PNG: the size is in the IHDR chunk; read it here so that a refusal can say what the header claims
    // (stb_image's own size check ends in a generic "unknown image type").
    auto be32 = [&](int at) {
      return uint32_t(bytes[at]) << 24 | uint32_t(bytes[at + 1]) << 16 | uint32_t(bytes[at + 2]) << 8 | bytes[at + 3];
    };
    if (uint64_t(be32(16)) * be32(20) > uint64_t(kMaxTextureTexels)) return too_large(be32(16), be32(20));
  }
  int w = 0, h = 0, channels = 0;
  if (size > 0 && !stbi_info_from_memory(bytes, size, &w, &h, &channels))
    return refuse(std::string("cannot decode (") + (stbi_failure_reason() ? stbi_failure_reason() : "unknown format") + ")");
  if (int64_t(w) * int64_t(h) > kMaxTextureTexels) return too_large(uint64_t(w), uint64_t(h));
  std::string local_err;
  bool ok = tinygltf::LoadImageData(image, index, &local_err, warn, req_w, req_h, bytes, size, user);
  if (!ok && err) {
    while (!local_err.empty() && local_err.back() == '\n') local_err.pop_back();
    *err += "image " + std::to_string(index) + (image->uri.empty() ? "" : " '" + image->uri + "'") + ": " + local_err + "\n";
  }
  return ok;
}

}  // namespace

// Checks the URIs of buffers and images before tinygltf opens anything.
void check_uris(const std::string& path, const std::string& json_text, const SceneLoadOptions& options) {
  nlohmann::json j = nlohmann::json::parse(json_text, nullptr, false);
  if (j.is_discarded() || !j.is_object()) return;  // tinygltf reports the syntax error
  for (const char* key : {"buffers", "images"}) {
    if (!j.contains(key) || !j[key].is_array()) continue;
    for (size_t i = 0; i < j[key].size(); ++i) {
      const auto& e = j[key][i];
      if (!e.is_object() || !e.contains("uri") || !e["uri"].is_string()) continue;
      std::string uri = e["uri"].get<std::string>();
      std::string what = std::string(key) + "[" + std::to_string(i) + "].uri";
      if (uri.rfind("data:", 0) == 0) {
        if (uri.size() > options.max_data_uri_bytes * 4 / 3 + 64)
          throw std::runtime_error(path + ": " + what + ": data URI larger than the limit of " +
                                   std::to_string(options.max_data_uri_bytes) + " bytes");
        continue;
      }
      if (!options.confine_to_folder) continue;
      bool bad = uri.empty() || uri[0] == '/' || uri.find(':') != std::string::npos || uri.find('\\') != std::string::npos;
      for (size_t s = 0; !bad && s <= uri.size();) {
        size_t e2 = uri.find('/', s);
        if (e2 == std::string::npos) e2 = uri.size();
        std::string part = uri.substr(s, e2 - s);
        if (part == ".." || part.find("%2e%2e") != std::string::npos || part.find("%2E%2E") != std::string::npos) bad = true;
        s = e2 + 1;
      }
      if (bad) throw std::runtime_error(path + ": " + what + " '" + uri + "' refers outside the scene's bundle (refused)");
    }
  }
}

std::unique_ptr<Scene> load_gltf_scene(const std::string& path, SceneLoadStats* stats, const SceneLoadOptions& options) {
  if (!fs::exists(path)) throw std::runtime_error(path + ": scene file not found");
  if (fs::is_directory(path)) throw std::runtime_error(path + ": is a directory, not a scene file");
  std::string ext = fs::path(path).extension().string();
  for (auto& c : ext) c = char(std::tolower(c));
  if (ext != ".gltf" && ext != ".glb") throw std::runtime_error(path + ": not a .gltf or .glb file");

  {
    // The JSON part (all of a .gltf, the first chunk of a .glb) is checked before tinygltf reads files.
    std::ifstream in(path, std::ios::binary);
    std::string head((std::istreambuf_iterator<char>(in)), {});
    if (ext == ".glb") {
      if (head.size() >= 20 && head.compare(0, 4, "glTF") == 0) {
        uint32_t len;
        std::memcpy(&len, head.data() + 12, 4);
        head = head.size() >= 20 + size_t(len) ? head.substr(20, len) : std::string();
      } else {
        head.clear();
      }
    }
    check_uris(path, head, options);
  }
  tinygltf::TinyGLTF loader;
  loader.SetImageLoader(decode_image_naming_it, nullptr);
  tinygltf::Model model;
  std::string err, warn;
  bool ok = false;
  try {
    ok = ext == ".glb" ? loader.LoadBinaryFromFile(&model, &err, &warn, path)
                       : loader.LoadASCIIFromFile(&model, &err, &warn, path);
  } catch (const std::exception& e) {
    // tinygltf itself throws on some malformed files (found by fuzzing: a .glb whose JSON leaves
    // `buffers` empty reaches a vector::at), so its exceptions become this file's error too.
    ok = false;
    err = std::string("malformed file (tinygltf: ") + e.what() + ")";
  }
  if (!ok) {
    while (!err.empty() && (err.back() == '\n' || err.back() == ' ')) err.pop_back();
    throw std::runtime_error(path + ": cannot load glTF: " + (err.empty() ? std::string("unknown error") : err));
  }
  if (!warn.empty()) {
    while (!warn.empty() && warn.back() == '\n') warn.pop_back();
    log_warn("glTF loader warning", {{"file", path}, {"detail", warn}});
  }

  auto scene = std::make_unique<Scene>();
  scene->source_path = path;
  Loader l(path, model, *scene);
  l.load();
  scene->commit();
  scene->digest = sha256_files(referenced_files(path, model));
  if (stats) {
    stats->skipped_primitives = l.skipped_;
    stats->instances = scene->instances.size();
    stats->prototypes = scene->meshes.size();
  }
  return scene;
}

}  // namespace envgrid
