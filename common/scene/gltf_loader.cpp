#include "common/scene/gltf_loader.h"

#include <stb/stb_image.h>
#include <tiny_gltf.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <stdexcept>

#include "common/util/log.h"
#include "common/util/sha256.h"

namespace envgrid {
namespace {

namespace fs = std::filesystem;

// KHR_mesh_quantization: attributes as (normalised) integers, which read_floats converts anyway.
const std::set<std::string> kSupportedExtensions = {
    "KHR_texture_transform",      "KHR_mesh_quantization", "KHR_materials_emissive_strength",
    "KHR_materials_transmission", "KHR_materials_ior",     "KHR_materials_specular",
    "KHR_lights_punctual"};

struct LoadError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

class Loader {
 public:
  Loader(const std::string& path, const tinygltf::Model& model, Scene& scene, std::optional<double> time = {})
      : path_(path), model_(model), scene_(scene), time_(time) {}

  [[noreturn]] void fail(const std::string& what) const { throw LoadError(path_ + ": " + what); }

  // glTF indices are >= 0 and tinygltf reads an absent one as -1; any other value outside the file's
  // `count` objects is refused, named by its path in the file. True when the index is present.
  bool present_index(int value, size_t count, const std::string& json_path, const char* kind) const {
    if (value == -1) return false;
    if (value < 0 || size_t(value) >= count)
      fail(json_path + " = " + std::to_string(value) + " is not one of the file's " + std::to_string(count) + " " +
           kind);
    return true;
  }

  // Reads an accessor as `components` floats per element (normalised integers are converted).
  std::vector<float> read_floats(int accessor_index, int components, const std::string& what) const {
    const auto& acc = accessor(accessor_index, what);
    if (tinygltf::GetNumComponentsInType(acc.type) != components)
      fail(what + ": accessor " + std::to_string(accessor_index) + " has " +
           std::to_string(tinygltf::GetNumComponentsInType(acc.type)) + " components, expected " +
           std::to_string(components));
    // A sparse accessor without a bufferView starts from zeros (the spec's rule), then takes its
    // substituted elements.
    std::vector<float> out;
    if (acc.sparse.isSparse && acc.bufferView < 0) {
      if (acc.count >= (size_t(1) << 32)) fail(what + ": accessor " + std::to_string(accessor_index) + " is too large");
      out.assign(acc.count * components, 0.0f);
    } else {
      const ElementRange range = elements(acc, accessor_index, what);
      out.resize(range.count * components);
      for_each_element(range, [&](size_t i, const unsigned char* src) {
        for (int c = 0; c < components; ++c) out[i * components + c] = component_as_float(acc, src, c);
      });
    }
    if (acc.sparse.isSparse) apply_sparse(acc, accessor_index, components, out);
    return out;
  }

  // The substitutions of a sparse accessor (indices strictly increasing and inside the accessor, both
  // arrays inside their buffer views), written over `out`.
  void apply_sparse(const tinygltf::Accessor& acc, int accessor_index, int components, std::vector<float>& out) const {
    const std::string path = "accessors[" + std::to_string(accessor_index) + "].sparse";
    const auto& sp = acc.sparse;
    if (sp.count <= 0 || size_t(sp.count) > acc.count)
      fail(path + ".count = " + std::to_string(sp.count) + " is not in [1, " + std::to_string(acc.count) + "]");
    auto view_bytes = [&](int view_index, int byte_offset, size_t bytes, const std::string& field) {
      if (view_index < 0 || view_index >= int(model_.bufferViews.size()))
        fail(path + "." + field + ".bufferView = " + std::to_string(view_index) + " is not one of the file's " +
             std::to_string(model_.bufferViews.size()) + " bufferViews");
      const unsigned char* at = byte_offset < 0 ? nullptr : view_range(view_index, size_t(byte_offset), bytes);
      if (!at) fail(path + "." + field + " reads past the end of bufferView " + std::to_string(view_index));
      return at;
    };
    const int index_size = tinygltf::GetComponentSizeInBytes(sp.indices.componentType);
    if (sp.indices.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE &&
        sp.indices.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
        sp.indices.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT)
      fail(path + ".indices.componentType = " + std::to_string(sp.indices.componentType) +
           " is not an unsigned integer type");
    const size_t elem_size = size_t(tinygltf::GetComponentSizeInBytes(acc.componentType)) * components;
    const unsigned char* indices =
        view_bytes(sp.indices.bufferView, sp.indices.byteOffset, size_t(sp.count) * index_size, "indices");
    const unsigned char* values =
        view_bytes(sp.values.bufferView, sp.values.byteOffset, size_t(sp.count) * elem_size, "values");
    int64_t previous = -1;
    for (int k = 0; k < sp.count; ++k) {
      uint32_t i = 0;
      if (index_size == 1) i = indices[k];
      else if (index_size == 2) {
        uint16_t v;
        std::memcpy(&v, indices + 2 * k, 2);
        i = v;
      } else std::memcpy(&i, indices + 4 * size_t(k), 4);
      if (int64_t(i) <= previous || i >= acc.count)
        fail(path + ".indices[" + std::to_string(k) + "] = " + std::to_string(i) +
             " is not increasing inside the accessor's " + std::to_string(acc.count) + " elements");
      previous = i;
      for (int c = 0; c < components; ++c)
        out[size_t(i) * components + c] = component_as_float(acc, values + k * elem_size, c);
    }
  }

  std::vector<uint32_t> read_indices(int accessor_index, const std::string& what) const {
    const auto& acc = accessor(accessor_index, what);
    if (acc.sparse.isSparse)
      fail(what + ": accessor " + std::to_string(accessor_index) + " is sparse (indices may not be)");
    if (acc.type != TINYGLTF_TYPE_SCALAR) fail(what + ": index accessor is not SCALAR");
    const ElementRange range = elements(acc, accessor_index, what);
    std::vector<uint32_t> out(range.count);
    for_each_element(range, [&](size_t i, const unsigned char* src) {
      switch (acc.componentType) {
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: out[i] = *src; break;
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
          uint16_t v;
          std::memcpy(&v, src, 2);
          out[i] = v;
          break;
        }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
          uint32_t v;
          std::memcpy(&v, src, 4);
          out[i] = v;
          break;
        }
        default:
          fail(what + ": index component type " + std::to_string(acc.componentType) + " is not an unsigned integer");
      }
    });
    return out;
  }

  void load() {
    for (const auto& ext : model_.extensionsRequired)
      if (!kSupportedExtensions.count(ext)) fail("required extension " + ext + " is not supported");
    // Animation first: a bad channel is refused before any work, and node placement needs it.
    animation_ = read_animation();
    load_textures();
    load_materials();
    prototype_of_mesh_.assign(model_.meshes.size(), -2);
    const int scene_index =
        present_index(model_.defaultScene, model_.scenes.size(), "scene", "scenes") ? model_.defaultScene : 0;
    if (!model_.scenes.empty()) {
      const auto& roots = model_.scenes[scene_index].nodes;
      for (size_t r = 0; r < roots.size(); ++r)
        visit(roots[r], Mat4(), 0, "scenes[" + std::to_string(scene_index) + "].nodes[" + std::to_string(r) + "]");
    }
    if (skipped_ > 0)
      log_warn("skipped non-triangle primitives", {{"file", path_}, {"count", std::to_string(skipped_)}});
  }

  // The animation alone, without loading the scene (load_gltf_animation).
  SceneAnimation animation_only() const { return read_animation(); }

  size_t skipped_ = 0;
  SceneAnimation animation_;
  std::vector<Lamp> lamps_;

 private:
  const tinygltf::Accessor& accessor(int index, const std::string& what) const {
    if (index < 0 || index >= int(model_.accessors.size()))
      fail(what + ": accessor " + std::to_string(index) + " does not exist");
    return model_.accessors[index];
  }

  struct ElementRange {
    const unsigned char* base = nullptr;
    size_t stride = 0, count = 0;
  };

  // Checks that the accessor's elements lie inside its buffer view and buffer, before anything is
  // allocated for them (a header may claim any count).
  ElementRange elements(const tinygltf::Accessor& acc, int index, const std::string& what) const {
    const std::string acc_path = "accessors[" + std::to_string(index) + "]";
    if (acc.componentType < TINYGLTF_COMPONENT_TYPE_BYTE || acc.componentType > TINYGLTF_COMPONENT_TYPE_FLOAT ||
        acc.componentType == TINYGLTF_COMPONENT_TYPE_INT)
      fail(acc_path + ".componentType = " + std::to_string(acc.componentType) + " is not a glTF component type");
    if (acc.count == 0) return {};
    if (acc.bufferView < -1)
      present_index(acc.bufferView, model_.bufferViews.size(), acc_path + ".bufferView", "bufferViews");
    if (acc.bufferView < 0) fail(what + ": accessor " + std::to_string(index) + " has no bufferView");
    if (acc.bufferView >= int(model_.bufferViews.size()))
      fail(what + ": accessor " + std::to_string(index) + " names bufferView " + std::to_string(acc.bufferView) +
           " which does not exist");
    const auto& view = model_.bufferViews[acc.bufferView];
    const int comp_size = tinygltf::GetComponentSizeInBytes(acc.componentType);
    const int ncomp = tinygltf::GetNumComponentsInType(acc.type);
    if (comp_size <= 0 || ncomp <= 0) fail(what + ": accessor " + std::to_string(index) + " has an invalid type");
    const size_t elem_size = size_t(comp_size) * ncomp;
    const size_t stride = view.byteStride ? view.byteStride : elem_size;
    const unsigned char* base = acc.count < (size_t(1) << 32)
                                    ? view_range(acc.bufferView, acc.byteOffset, (acc.count - 1) * stride + elem_size)
                                    : nullptr;
    if (!base)
      fail(what + ": accessor " + std::to_string(index) + " (" + std::to_string(acc.count) +
           " elements) reads past the end of bufferView " + std::to_string(acc.bufferView) + " / buffer " +
           std::to_string(view.buffer) + " (" + std::to_string(model_.buffers[view.buffer].data.size()) + " bytes)");
    return {base, stride, acc.count};
  }

  // Bytes [offset, offset + bytes) of buffer view `view_index` (an index the caller checked), or nullptr
  // when they, or the view itself, run past the end; a view whose buffer is not one of the file's is
  // refused, named.
  const unsigned char* view_range(int view_index, size_t offset, size_t bytes) const {
    const auto& view = model_.bufferViews[size_t(view_index)];
    if (view.buffer < 0 || view.buffer >= int(model_.buffers.size()))
      fail("bufferViews[" + std::to_string(view_index) + "].buffer = " + std::to_string(view.buffer) +
           " is not one of the file's " + std::to_string(model_.buffers.size()) + " buffers");
    const auto& data = model_.buffers[size_t(view.buffer)].data;
    const bool fits = view.byteOffset <= data.size() && view.byteLength <= data.size() - view.byteOffset &&
                      offset <= view.byteLength && bytes <= view.byteLength - offset;
    return fits ? data.data() + view.byteOffset + offset : nullptr;
  }

  template <class F>
  void for_each_element(const ElementRange& range, F&& f) const {
    for (size_t i = 0; i < range.count; ++i) f(i, range.base + i * range.stride);
  }

  static float component_as_float(const tinygltf::Accessor& acc, const unsigned char* src, int c) {
    switch (acc.componentType) {
      case TINYGLTF_COMPONENT_TYPE_FLOAT: {
        float v;
        std::memcpy(&v, src + 4 * c, 4);
        return v;
      }
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return acc.normalized ? src[c] / 255.0f : float(src[c]);
      case TINYGLTF_COMPONENT_TYPE_BYTE: {
        int8_t v;
        std::memcpy(&v, src + c, 1);
        return acc.normalized ? std::max(v / 127.0f, -1.0f) : float(v);
      }
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
        uint16_t v;
        std::memcpy(&v, src + 2 * c, 2);
        return acc.normalized ? v / 65535.0f : float(v);
      }
      case TINYGLTF_COMPONENT_TYPE_SHORT: {
        int16_t v;
        std::memcpy(&v, src + 2 * c, 2);
        return acc.normalized ? std::max(v / 32767.0f, -1.0f) : float(v);
      }
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
        uint32_t v;
        std::memcpy(&v, src + 4 * c, 4);
        return float(v);
      }
      default: return 0;
    }
  }

  // One decoded Texture per (glTF texture, colour space); created on first use by a material.
  // A texture reference with its uv set and KHR_texture_transform (whose texCoord, when given, overrides
  // the reference's, as the extension says).
  template <class Info>
  TextureSlot texture_slot(const Info& info, bool srgb, const std::string& what, const std::string& json_path) {
    int texcoord = info.texCoord;
    float offset[2] = {0, 0}, scale[2] = {1, 1}, rotation = 0;
    if (auto it = info.extensions.find("KHR_texture_transform"); it != info.extensions.end()) {
      const tinygltf::Value& t = it->second;
      const std::string tpath = json_path + ".extensions.KHR_texture_transform";
      auto pair = [&](const char* key, float out[2]) {
        if (!t.Has(key)) return;
        const auto& v = t.Get(key);
        if (!v.IsArray() || v.ArrayLen() != 2 || !v.Get(0).IsNumber() || !v.Get(1).IsNumber())
          fail(tpath + "." + key + " is not an array of 2 numbers");
        out[0] = float(v.Get(0).GetNumberAsDouble());
        out[1] = float(v.Get(1).GetNumberAsDouble());
      };
      pair("offset", offset);
      pair("scale", scale);
      if (t.Has("rotation")) {
        if (!t.Get("rotation").IsNumber()) fail(tpath + ".rotation is not a number");
        rotation = float(t.Get("rotation").GetNumberAsDouble());
      }
      if (t.Has("texCoord")) {
        if (!t.Get("texCoord").IsInt()) fail(tpath + ".texCoord is not an integer");
        texcoord = t.Get("texCoord").GetNumberAsInt();
      }
      if (!std::isfinite(offset[0]) || !std::isfinite(offset[1]) || !std::isfinite(scale[0]) ||
          !std::isfinite(scale[1]) || !std::isfinite(rotation))
        fail(tpath + " is not finite");
    }
    const int texture = texture_slot_index(info.index, texcoord, srgb, what, json_path);
    return TextureSlot::with_transform(texture, texcoord, offset, rotation, scale);
  }
  int texture_slot_index(int index, int texcoord, bool srgb, const std::string& what, const std::string& json_path) {
    if (!present_index(index, model_.textures.size(), json_path + ".index", "textures")) return -1;
    if (texcoord < 0) fail(json_path + ".texCoord = " + std::to_string(texcoord) + " is negative");
    if (texcoord > 1)
      fail(what + ": texCoord " + std::to_string(texcoord) + " is not supported (TEXCOORD_0 and TEXCOORD_1 are)");
    auto key = std::make_pair(index, srgb);
    if (auto it = texture_cache_.find(key); it != texture_cache_.end()) return it->second;
    const auto& tex = model_.textures[index];
    const std::string tex_path = "textures[" + std::to_string(index) + "]";
    if (!present_index(tex.source, model_.images.size(), tex_path + ".source", "images"))
      fail(what + ": texture " + std::to_string(index) + " has no image");
    const auto& img = model_.images[tex.source];
    std::string img_name = img.uri.empty() ? "image " + std::to_string(tex.source) : img.uri;
    if (img.image.empty() || img.width <= 0 || img.height <= 0)
      fail(what + ": image '" + img_name + "' could not be loaded or decoded");
    if (img.component < 1 || img.component > 4) fail("image '" + img_name + "' has an unsupported channel count");
    WrapMode ws = WrapMode::repeat, wt = WrapMode::repeat;
    if (present_index(tex.sampler, model_.samplers.size(), tex_path + ".sampler", "samplers")) {
      const std::string sampler_path = "samplers[" + std::to_string(tex.sampler) + "]";
      const auto& sampler = model_.samplers[tex.sampler];
      auto mode = [&](int m, const char* field) {
        if (m == TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE) return WrapMode::clamp;
        if (m == TINYGLTF_TEXTURE_WRAP_MIRRORED_REPEAT) return WrapMode::mirror;
        if (m == TINYGLTF_TEXTURE_WRAP_REPEAT) return WrapMode::repeat;
        fail(sampler_path + "." + field + " = " + std::to_string(m) + " is not 33071, 33648 or 10497");
      };
      ws = mode(sampler.wrapS, "wrapS");
      wt = mode(sampler.wrapT, "wrapT");
      for (const auto& [field, value] :
           {std::pair<const char*, int>{"magFilter", sampler.magFilter}, {"minFilter", sampler.minFilter}}) {
        const bool mag = field[1] == 'a';
        const bool known = value == -1 || value == TINYGLTF_TEXTURE_FILTER_NEAREST ||
                           value == TINYGLTF_TEXTURE_FILTER_LINEAR ||
                           (!mag && value >= TINYGLTF_TEXTURE_FILTER_NEAREST_MIPMAP_NEAREST &&
                            value <= TINYGLTF_TEXTURE_FILTER_LINEAR_MIPMAP_LINEAR);
        if (!known) fail(sampler_path + "." + field + " = " + std::to_string(value) + " is not a glTF filter");
      }
    }
    size_t expected = size_t(img.width) * img.height * img.component * (img.bits == 16 ? 2 : 1);
    if (img.image.size() < expected) fail("image '" + img_name + "' has fewer bytes than its size says");
    if (img.bits == 16)
      scene_.textures.push_back(Texture::from_16bit(img.width, img.height, img.component,
                                                    reinterpret_cast<const uint16_t*>(img.image.data()), srgb, ws, wt,
                                                    img_name));
    else
      scene_.textures.push_back(
          Texture::from_8bit(img.width, img.height, img.component, img.image.data(), srgb, ws, wt, img_name));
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
      const std::string json_path = "materials[" + std::to_string(i) + "]";
      Material m;
      m.name = gm.name;
      const auto& pbr = gm.pbrMetallicRoughness;
      if (pbr.baseColorFactor.size() == 4) {
        m.base_color =
            Vec3(float(pbr.baseColorFactor[0]), float(pbr.baseColorFactor[1]), float(pbr.baseColorFactor[2]));
        m.base_alpha = float(pbr.baseColorFactor[3]);
      }
      m.base_color_texture =
          texture_slot(pbr.baseColorTexture, true, what, json_path + ".pbrMetallicRoughness.baseColorTexture");
      m.metallic = float(pbr.metallicFactor);
      m.roughness = float(pbr.roughnessFactor);
      m.metallic_roughness_texture = texture_slot(pbr.metallicRoughnessTexture, false, what,
                                                  json_path + ".pbrMetallicRoughness.metallicRoughnessTexture");
      m.normal_texture = texture_slot(gm.normalTexture, false, what, json_path + ".normalTexture");
      // Occlusion is not rendered (a path tracer computes it), but its index must still be one of the file's.
      present_index(gm.occlusionTexture.index, model_.textures.size(), json_path + ".occlusionTexture.index",
                    "textures");
      m.normal_scale = float(gm.normalTexture.scale);
      if (gm.emissiveFactor.size() == 3)
        m.emissive = Vec3(float(gm.emissiveFactor[0]), float(gm.emissiveFactor[1]), float(gm.emissiveFactor[2]));
      m.emissive_texture = texture_slot(gm.emissiveTexture, true, what, json_path + ".emissiveTexture");
      if (gm.alphaMode != "OPAQUE" && gm.alphaMode != "MASK" && gm.alphaMode != "BLEND")
        fail(json_path + ".alphaMode = '" + gm.alphaMode + "' is not OPAQUE, MASK or BLEND");
      m.alpha_mode = gm.alphaMode == "MASK"    ? AlphaMode::mask
                     : gm.alphaMode == "BLEND" ? AlphaMode::blend
                                               : AlphaMode::opaque;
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
          if (!(m.ior >= 1.0f && m.ior < 10.0f))
            fail(what + ": KHR_materials_ior ior " + std::to_string(m.ior) + " is out of range [1, 10)");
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

  // The file's animation channels (every one checked; the ones the render does not model skipped
  // with a warning naming them).
  SceneAnimation read_animation() const {
    SceneAnimation anim;
    std::set<std::pair<int, int>> targets_seen;  // (node, property) over all animations
    for (size_t a = 0; a < model_.animations.size(); ++a) {
      const auto& ga = model_.animations[a];
      const std::string apath = "animations[" + std::to_string(a) + "]";
      const std::string aname = apath + (ga.name.empty() ? "" : " '" + ga.name + "'");
      std::set<std::pair<int, int>> targets;  // within this animation
      for (size_t ci = 0; ci < ga.channels.size(); ++ci) {
        const auto& ch = ga.channels[ci];
        const std::string cpath = apath + ".channels[" + std::to_string(ci) + "]";
        const std::string cname = aname + " channels[" + std::to_string(ci) + "]";
        AnimationChannel c;
        c.name = cname;
        if (ch.target_path == "weights" || ch.target_node < 0) {
          log_warn("animation channel not modelled, skipped",
                   {{"file", path_},
                    {"channel", cname},
                    {"reason", ch.target_path == "weights" ? "morph-target weights are not modelled"
                                                           : "no target.node (an animation pointer)"}});
          continue;
        }
        if (ch.target_path == "translation") c.property = AnimatedProperty::translation;
        else if (ch.target_path == "rotation") c.property = AnimatedProperty::rotation;
        else if (ch.target_path == "scale") c.property = AnimatedProperty::scale;
        else
          fail(cname + ": " + cpath + ".target.path = '" + ch.target_path +
               "' is not translation, rotation, scale or weights");
        present_index(ch.target_node, model_.nodes.size(), cname + ": " + cpath + ".target.node", "nodes");
        c.node = ch.target_node;
        if (model_.nodes[c.node].matrix.size() == 16)
          fail(cname + ": targets nodes[" + std::to_string(c.node) +
               "], which has a matrix (glTF animates only nodes given as translation, rotation and scale)");
        if (!targets.insert({c.node, int(c.property)}).second)
          fail(cname + ": animates nodes[" + std::to_string(c.node) + "]." + ch.target_path +
               ", which another channel of the same animation animates (glTF allows one)");
        if (!targets_seen.insert({c.node, int(c.property)}).second)
          log_warn("two animations animate the same node property; the later one wins",
                   {{"file", path_}, {"channel", cname}, {"node", std::to_string(c.node)}, {"path", ch.target_path}});
        if (!present_index(ch.sampler, ga.samplers.size(), cname + ": " + cpath + ".sampler", "samplers"))
          fail(cname + ": " + cpath + ".sampler is required");
        const auto& gs = ga.samplers[ch.sampler];
        const std::string spath = apath + ".samplers[" + std::to_string(ch.sampler) + "]";
        if (gs.interpolation.empty() || gs.interpolation == "LINEAR") c.interpolation = Interpolation::linear;
        else if (gs.interpolation == "STEP") c.interpolation = Interpolation::step;
        else if (gs.interpolation == "CUBICSPLINE") c.interpolation = Interpolation::cubic_spline;
        else
          fail(cname + ": " + spath + ".interpolation = '" + gs.interpolation + "' is not LINEAR, STEP or CUBICSPLINE");
        c.times = read_floats(gs.input, 1, cname + ": " + spath + ".input");
        if (c.times.empty()) fail(cname + ": " + spath + ".input has no keys");
        for (size_t k = 0; k < c.times.size(); ++k) {
          if (!std::isfinite(c.times[k]))
            fail(cname + ": " + spath + ".input key " + std::to_string(k) + " is not a finite time");
          if (k > 0 && !(c.times[k] > c.times[k - 1]))
            fail(cname + ": " + spath + ".input is not strictly increasing (key " + std::to_string(k) + " at " +
                 std::to_string(c.times[k]) + " s after key " + std::to_string(k - 1) + " at " +
                 std::to_string(c.times[k - 1]) + " s)");
        }
        c.values = read_floats(gs.output, c.components(), cname + ": " + spath + ".output");
        const size_t per_key = c.interpolation == Interpolation::cubic_spline ? 3 : 1;
        const size_t elements = c.values.size() / size_t(c.components());
        if (elements != c.times.size() * per_key)
          fail(cname + ": " + spath + ".output has " + std::to_string(elements) + " elements, expected " +
               std::to_string(c.times.size() * per_key) + " (" + std::to_string(c.times.size()) + " keys" +
               (per_key == 3 ? " x 3 for CUBICSPLINE)" : ")"));
        for (size_t k = 0; k < c.values.size(); ++k)
          if (!std::isfinite(c.values[k]))
            fail(cname + ": " + spath + ".output value " + std::to_string(k) + " is not finite");
        anim.channels.push_back(std::move(c));
      }
    }
    return anim;
  }

  // A node's local matrix: its own matrix or TRS, with the animated properties at the load's time.
  Mat4 node_matrix(int node_index, const tinygltf::Node& n) const {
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

  void visit(int node_index, const Mat4& parent, int depth, const std::string& json_path) {
    if (node_index < 0 || node_index >= int(model_.nodes.size()))
      fail(json_path + " = " + std::to_string(node_index) + " is not one of the file's " +
           std::to_string(model_.nodes.size()) + " nodes");
    if (depth > 256) fail("node hierarchy deeper than 256 levels (a cycle?) at node " + std::to_string(node_index));
    if (!on_path_.insert(node_index).second)
      fail("node " + std::to_string(node_index) + " is its own ancestor (cycle)");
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
  void add_lamp(int index, const Mat4& world) {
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

  void add_camera(const tinygltf::Node& node, int camera_index, const Mat4& world) {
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

  int prototype(int mesh_index) {
    if (prototype_of_mesh_[mesh_index] != -2) return prototype_of_mesh_[mesh_index];
    const auto& gm = model_.meshes[mesh_index];
    MeshPrototype proto;
    proto.name = gm.name;
    for (size_t p = 0; p < gm.primitives.size(); ++p) {
      const auto& gp = gm.primitives[p];
      std::string what = "mesh " + std::to_string(mesh_index) + " '" + gm.name + "' primitive " + std::to_string(p);
      const std::string prim_path = "meshes[" + std::to_string(mesh_index) + "].primitives[" + std::to_string(p) + "]";
      if (gp.mode < -1 || gp.mode > TINYGLTF_MODE_TRIANGLE_FAN)
        fail(prim_path + ".mode = " + std::to_string(gp.mode) + " is not a glTF primitive mode (0 to 6)");
      present_index(gp.material, model_.materials.size(), prim_path + ".material", "materials");
      present_index(gp.indices, model_.accessors.size(), prim_path + ".indices", "accessors");
      for (const auto& [name, index] : gp.attributes)
        present_index(index, model_.accessors.size(), prim_path + ".attributes." + name, "accessors");
      int mode = gp.mode < 0 ? TINYGLTF_MODE_TRIANGLES : gp.mode;
      if (mode != TINYGLTF_MODE_TRIANGLES && mode != TINYGLTF_MODE_TRIANGLE_STRIP &&
          mode != TINYGLTF_MODE_TRIANGLE_FAN) {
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
      if (auto it = gp.attributes.find("COLOR_0"); it != gp.attributes.end()) {
        // VEC3 or VEC4, float or normalised unsigned byte / short (read_floats normalises), linear.
        const int components = it->second >= 0 && it->second < int(model_.accessors.size())
                                   ? tinygltf::GetNumComponentsInType(model_.accessors[it->second].type)
                                   : 0;
        if (components != 3 && components != 4) fail(what + ": COLOR_0 is not VEC3 or VEC4");
        auto c = read_floats(it->second, components, what + " COLOR_0");
        if (c.size() / components != nv) fail(what + ": COLOR_0 count differs from POSITION count");
        prim.colors.resize(nv);
        for (size_t i = 0; i < nv; ++i) {
          const float* v = &c[i * components];
          prim.colors[i] = {v[0], v[1], v[2], components == 4 ? v[3] : 1.0f};
          for (int k = 0; k < components; ++k)
            if (!(v[k] >= 0 && v[k] <= 1)) fail(what + ": COLOR_0 " + std::to_string(i) + " is outside [0, 1]");
        }
      }
      if (auto it = gp.attributes.find("TEXCOORD_1"); it != gp.attributes.end()) {
        auto t = read_floats(it->second, 2, what + " TEXCOORD_1");
        if (t.size() / 2 != nv) fail(what + ": TEXCOORD_1 count differs from POSITION count");
        prim.uvs1.resize(nv);
        for (size_t i = 0; i < nv; ++i) prim.uvs1[i] = Vec2{t[2 * i], t[2 * i + 1]};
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
          fail(what + ": index " + std::to_string(idx[i]) + " at position " + std::to_string(i) +
               " is past the vertex count " + std::to_string(nv));
      prim.indices = to_triangle_list(idx, mode);
      if (prim.indices.empty()) continue;
      prim.material = gp.material;  // checked above: -1 (absent: the default material) or one of the file's
      if (const TextureSlot& normal = scene_.material(prim.material).normal_texture;
          normal.texture >= 0 && !prim.uv_set(normal.texcoord).empty())
        compute_tangents(prim, normal);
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
  // From the normal map's uvs as it samples them (its set, through its transform: a rotated map turns
  // its tangent frame with it).
  static void compute_tangents(Primitive& prim, const TextureSlot& normal) {
    size_t nv = prim.positions.size();
    std::vector<Vec2> uvs = prim.uv_set(normal.texcoord);
    for (Vec2& uv : uvs) uv = normal.apply(uv);
    std::vector<Vec3> tan(nv), bit(nv);
    for (size_t t = 0; t + 2 < prim.indices.size(); t += 3) {
      uint32_t a = prim.indices[t], b = prim.indices[t + 1], c = prim.indices[t + 2];
      Vec3 e1 = prim.positions[b] - prim.positions[a], e2 = prim.positions[c] - prim.positions[a];
      float du1 = uvs[b].x - uvs[a].x, dv1 = uvs[b].y - uvs[a].y;
      float du2 = uvs[c].x - uvs[a].x, dv2 = uvs[c].y - uvs[a].y;
      float det = du1 * dv2 - du2 * dv1;
      if (std::abs(det) < 1e-20f) continue;
      float r = 1.0f / det;
      // glTF uv has v pointing down the image; the tangent frame's bitangent follows +v of the texture.
      Vec3 tt = (e1 * dv2 - e2 * dv1) * r, bb = (e2 * du1 - e1 * du2) * r;
      for (uint32_t v : {a, b, c}) {
        tan[v] += tt;
        bit[v] += bb;
      }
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
  std::optional<double> time_;  // unset: the nodes' own transforms (the file's rest pose)
};

std::vector<std::string> referenced_files(const std::string& path, const tinygltf::Model& model) {
  std::vector<std::string> files{path};
  fs::path dir = fs::path(path).parent_path();
  auto add = [&](const std::string& uri) {
    if (uri.empty() || uri.rfind("data:", 0) == 0) return;
    fs::path p = dir / decode_uri_path(uri, path + ": uri");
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
    return refuse(std::string("cannot decode (") + (stbi_failure_reason() ? stbi_failure_reason() : "unknown format") +
                  ")");
  if (int64_t(w) * int64_t(h) > kMaxTextureTexels) return too_large(uint64_t(w), uint64_t(h));
  std::string local_err;
  bool ok = tinygltf::LoadImageData(image, index, &local_err, warn, req_w, req_h, bytes, size, user);
  if (!ok && err) {
    while (!local_err.empty() && local_err.back() == '\n') local_err.pop_back();
    *err += "image " + std::to_string(index) + (image->uri.empty() ? "" : " '" + image->uri + "'") + ": " + local_err +
            "\n";
  }
  return ok;
}

}  // namespace

// RFC 3986 percent-decoding of a URI path: "%20" is a space, "+" stays a plus (glTF URIs are URIs, not
// form fields). Malformed escapes are refused, naming the field.
std::string decode_uri_path(const std::string& uri, const std::string& what) {
  auto hex = [](char c) {
    return c >= '0' && c <= '9'   ? c - '0'
           : c >= 'a' && c <= 'f' ? c - 'a' + 10
           : c >= 'A' && c <= 'F' ? c - 'A' + 10
                                  : -1;
  };
  std::string out;
  for (size_t i = 0; i < uri.size(); ++i) {
    if (uri[i] != '%') {
      out += uri[i];
      continue;
    }
    const int hi = i + 2 < uri.size() ? hex(uri[i + 1]) : -1, lo = i + 2 < uri.size() ? hex(uri[i + 2]) : -1;
    if (hi < 0 || lo < 0)
      throw std::runtime_error(what + " '" + uri + "': malformed percent-encoding at character " + std::to_string(i));
    out += char(hi * 16 + lo);
    i += 2;
  }
  return out;
}

namespace {

// tinygltf 2.7 decodes URIs as form fields ('+' becomes a space, always, with no way to turn it off): a
// decoded path is handed to it with '%' and '+' escaped, so that its decoding gives the path back.
std::string escape_for_tinygltf(const std::string& decoded) {
  std::string out;
  for (char c : decoded) out += c == '%' ? std::string("%25") : c == '+' ? std::string("%2B") : std::string(1, c);
  return out;
}

// The JSON chunk of a .glb file's bytes ("" when they are not a whole .glb header and chunk).
std::string glb_json_chunk(const std::string& bytes) {
  if (bytes.size() < 20 || bytes.compare(0, 4, "glTF") != 0) return "";
  uint32_t length = 0;
  std::memcpy(&length, bytes.data() + 12, 4);
  return bytes.size() >= 20 + size_t(length) ? bytes.substr(20, length) : std::string();
}

// Checks the URIs of buffers and images of the parsed file `j` before tinygltf opens anything
// (confinement is checked on the decoded path, so "%2e%2e" is ".." too) and rewrites each for tinygltf;
// true when one was rewritten. A document that did not parse is left to tinygltf, which names the error.
bool prepare_json(const std::string& path, nlohmann::json& j, const SceneLoadOptions& options) {
  if (j.is_discarded() || !j.is_object()) return false;
  bool rewritten = false;
  for (const char* key : {"buffers", "images"}) {
    if (!j.contains(key) || !j[key].is_array()) continue;
    for (size_t i = 0; i < j[key].size(); ++i) {
      auto& e = j[key][i];
      if (!e.is_object() || !e.contains("uri") || !e["uri"].is_string()) continue;
      std::string uri = e["uri"].get<std::string>();
      std::string what = std::string(key) + "[" + std::to_string(i) + "].uri";
      if (uri.rfind("data:", 0) == 0) {
        if (uri.size() > options.max_data_uri_bytes * 4 / 3 + 64)
          throw std::runtime_error(path + ": " + what + ": data URI larger than the limit of " +
                                   std::to_string(options.max_data_uri_bytes) + " bytes");
        continue;
      }
      const std::string decoded = decode_uri_path(uri, path + ": " + what);
      if (decoded.find('\0') != std::string::npos)
        throw std::runtime_error(path + ": " + what + " '" + uri + "' decodes to a path with a NUL byte (refused)");
      if (options.confine_to_folder) {
        bool bad = decoded.empty() || decoded[0] == '/' || decoded.find(':') != std::string::npos ||
                   decoded.find('\\') != std::string::npos;
        for (size_t s = 0; !bad && s <= decoded.size();) {
          size_t e2 = decoded.find('/', s);
          if (e2 == std::string::npos) e2 = decoded.size();
          if (decoded.compare(s, e2 - s, "..") == 0) bad = true;
          s = e2 + 1;
        }
        if (bad)
          throw std::runtime_error(path + ": " + what + " '" + uri + "' refers outside the scene's bundle (refused)");
      }
      const std::string for_tinygltf = escape_for_tinygltf(decoded);
      if (for_tinygltf != uri) {
        e["uri"] = for_tinygltf;
        rewritten = true;
      }
    }
  }
  return rewritten;
}

// What a renderer that leaves an extension out loses, in a few words (the default: "the extension").
std::string ignored_feature(const std::string& ext) {
  static const std::map<std::string, std::string> kFeatures = {
      {"KHR_materials_clearcoat", "clearcoat"},
      {"KHR_materials_sheen", "sheen"},
      {"KHR_materials_volume", "volume absorption"},
      {"KHR_materials_iridescence", "iridescence"},
      {"KHR_materials_anisotropy", "anisotropy"},
      {"KHR_materials_unlit", "unlit shading"},
      {"KHR_materials_variants", "material variants (the default materials render)"},
      {"KHR_materials_dispersion", "dispersion"},
      {"KHR_materials_diffuse_transmission", "diffuse transmission"},
      {"KHR_materials_pbrSpecularGlossiness", "specular-glossiness materials"},
      {"KHR_xmp_json_ld", "XMP metadata"},
      {"KHR_animation_pointer", "animations"},
  };
  auto it = kFeatures.find(ext);
  return it != kFeatures.end() ? it->second : "the extension";
}

// Every extension the file uses (listed in extensionsUsed or found on any object) that the loader does
// not model, with the number of objects of each top-level kind that carry it:
// "KHR_materials_sheen: sheen ignored on 3 materials".
std::vector<std::string> ignored_extensions(const nlohmann::json& j) {
  if (j.is_discarded() || !j.is_object()) return {};
  std::map<std::string, std::map<std::string, std::set<size_t>>> users;  // extension -> kind -> indices
  std::set<std::string> used;
  if (j.contains("extensionsUsed") && j["extensionsUsed"].is_array())
    for (const auto& e : j["extensionsUsed"])
      if (e.is_string()) used.insert(e.get<std::string>());
  std::function<void(const nlohmann::json&, const std::string&, size_t)> walk =
      [&](const nlohmann::json& v, const std::string& kind, size_t index) {
        if (v.is_object()) {
          for (auto it = v.begin(); it != v.end(); ++it) {
            if (it.key() == "extensions" && it.value().is_object())
              for (auto e = it.value().begin(); e != it.value().end(); ++e) {
                used.insert(e.key());
                users[e.key()][kind].insert(index);
              }
            walk(it.value(), kind, index);
          }
        } else if (v.is_array()) {
          for (const auto& x : v) walk(x, kind, index);
        }
      };
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (it.key() == "extensions" && it.value().is_object()) {
      for (auto e = it.value().begin(); e != it.value().end(); ++e) used.insert(e.key());
    } else if (it.value().is_array()) {
      for (size_t i = 0; i < it.value().size(); ++i) walk(it.value()[i], it.key(), i);
    }
  }
  std::vector<std::string> out;
  for (const std::string& ext : used) {
    if (kSupportedExtensions.count(ext)) continue;
    std::string on;
    for (const auto& [kind, indices] : users[ext]) {
      std::string noun = kind;
      if (indices.size() == 1 && noun.size() > 1 && noun.back() == 's') noun.pop_back();  // "1 material"
      on += (on.empty() ? "" : ", ") + std::to_string(indices.size()) + " " + noun;
    }
    out.push_back(ext + ": " + ignored_feature(ext) + " ignored" + (on.empty() ? "" : " on " + on));
  }
  // Animation channels the loader skips: morph-target weights, and targets without a node.
  size_t skipped_channels = 0;
  if (j.contains("animations") && j["animations"].is_array())
    for (const auto& a : j["animations"])
      if (a.is_object() && a.contains("channels") && a["channels"].is_array())
        for (const auto& c : a["channels"]) {
          if (!c.is_object() || !c.contains("target") || !c["target"].is_object()) continue;
          const auto& t = c["target"];
          if (!t.contains("node") || (t.contains("path") && t["path"] == "weights")) ++skipped_channels;
        }
  if (skipped_channels > 0)
    out.push_back("animations: morph-target weights ignored on " + std::to_string(skipped_channels) + " channel" +
                  (skipped_channels == 1 ? "" : "s"));
  return out;
}

}  // namespace

std::vector<std::string> ignored_gltf_extensions_in_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(path + ": cannot open for reading");
  std::string header(20, '\0');
  in.read(header.data(), 20);
  header.resize(size_t(in.gcount()));
  std::string json;
  if (header.size() == 20 && header.compare(0, 4, "glTF") == 0) {
    uint32_t length = 0;
    std::memcpy(&length, header.data() + 12, 4);
    std::error_code ec;
    const auto size = fs::file_size(path, ec);
    if (ec || length > size - 20) return {};  // a chunk longer than the file: the workers reported it already
    json.resize(length);
    in.read(json.data(), std::streamsize(length));
    if (size_t(in.gcount()) != length) return {};  // truncated: the workers reported it already
  } else {
    json = header + std::string((std::istreambuf_iterator<char>(in)), {});
  }
  return ignored_extensions(nlohmann::json::parse(json, nullptr, false));
}

std::string ignored_summary(const std::vector<std::string>& ignored) {
  std::string out;
  for (const std::string& i : ignored) out += (out.empty() ? "" : "; ") + i;
  return out;
}

namespace {

// Reads and checks a glTF file into tinygltf's model (and its JSON, for the ignored extensions);
// `decode_images` false leaves textures undecoded (for reading the animation only).
void read_gltf_model(const std::string& path, const SceneLoadOptions& options, bool decode_images,
                     tinygltf::Model& model, nlohmann::json& doc) {
  if (!fs::exists(path)) throw std::runtime_error(path + ": scene file not found");
  if (fs::is_directory(path)) throw std::runtime_error(path + ": is a directory, not a scene file");
  std::string ext = fs::path(path).extension().string();
  for (auto& c : ext) c = char(std::tolower(c));
  if (ext != ".gltf" && ext != ".glb") throw std::runtime_error(path + ": not a .gltf or .glb file");

  // The JSON part (all of a .gltf, the first chunk of a .glb) is checked before tinygltf reads files, and
  // handed to it with its URIs rewritten (see prepare_json).
  std::string bytes;
  {
    std::ifstream in(path, std::ios::binary);
    bytes.assign((std::istreambuf_iterator<char>(in)), {});
  }
  const std::string json = ext == ".gltf" ? bytes : glb_json_chunk(bytes);
  // Parsed once: for the URIs here and for the extensions the render leaves out below.
  doc = nlohmann::json::parse(json, nullptr, false);
  if (prepare_json(path, doc, options)) {
    if (ext == ".gltf") {
      bytes = doc.dump();
    } else {
      // The same container with the new JSON chunk (padded with spaces to 4 bytes, as the spec asks).
      std::string chunk = doc.dump();
      while (chunk.size() % 4) chunk += ' ';
      std::string rest = bytes.substr(20 + json.size());
      std::string out = bytes.substr(0, 12);
      const uint32_t total = uint32_t(12 + 8 + chunk.size() + rest.size()), length = uint32_t(chunk.size());
      std::memcpy(&out[8], &total, 4);
      out.append(reinterpret_cast<const char*>(&length), 4);
      out.append(bytes, 16, 4);  // the chunk type (JSON)
      out += chunk;
      out += rest;
      bytes = std::move(out);
    }
  }
  tinygltf::TinyGLTF loader;
  if (decode_images) {
    loader.SetImageLoader(decode_image_naming_it, nullptr);
  } else {
    loader.SetImageLoader([](tinygltf::Image*, const int, std::string*, std::string*, int, int, const unsigned char*,
                             int, void*) { return true; },
                          nullptr);
  }
  std::string err, warn;
  bool ok = false;
  const std::string base_dir = fs::path(path).parent_path().string();
  try {
    ok = ext == ".glb"
             ? loader.LoadBinaryFromMemory(&model, &err, &warn, reinterpret_cast<const unsigned char*>(bytes.data()),
                                           unsigned(bytes.size()), base_dir)
             : loader.LoadASCIIFromString(&model, &err, &warn, bytes.data(), unsigned(bytes.size()), base_dir);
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
}

}  // namespace

SceneAnimation load_gltf_animation(const std::string& path, const SceneLoadOptions& options) {
  tinygltf::Model model;
  nlohmann::json doc;
  read_gltf_model(path, options, false, model, doc);
  Scene unused;
  return Loader(path, model, unused).animation_only();
}

std::unique_ptr<Scene> load_gltf_scene(const std::string& path, SceneLoadStats* stats,
                                       const SceneLoadOptions& options) {
  tinygltf::Model model;
  nlohmann::json doc;
  read_gltf_model(path, options, true, model, doc);
  auto scene = std::make_unique<Scene>();
  scene->source_path = path;
  scene->ignored = ignored_extensions(doc);
  if (!scene->ignored.empty())
    log_warn("glTF extensions the render leaves out", {{"file", path}, {"ignored", ignored_summary(scene->ignored)}});
  Loader l(path, model, *scene, options.time);
  l.load();
  scene->commit();
  if (!l.lamps_.empty()) {
    const float radius = scene->bounds.empty() ? 1.0f : 0.5f * length(scene->bounds.hi - scene->bounds.lo);
    scene->lamps.build(std::move(l.lamps_), radius);
    log_info("lamps", {{"file", path}, {"count", std::to_string(scene->lamps.lamps().size())}});
  }
  scene->digest = sha256_files(referenced_files(path, model));
  scene->animation_channels = l.animation_.channels.size();
  if (options.time) {
    // The frame's pose is part of what was rendered: frames with equal poses have equal digests (and
    // share a learned grid), a static scene keeps its files' digest.
    scene->time = options.time;
    scene->pose_digest = l.animation_.pose_digest(*options.time);
    if (!scene->pose_digest.empty()) {
      const std::string both = scene->digest + ":pose:" + scene->pose_digest;
      scene->digest = sha256_hex(both.data(), both.size());
    }
  } else if (!l.animation_.empty()) {
    log_info("scene is animated; without a frame or time the nodes' own transforms render",
             {{"file", path}, {"channels", std::to_string(l.animation_.channels.size())}});
  }
  if (stats) {
    stats->skipped_primitives = l.skipped_;
    stats->instances = scene->instances.size();
    stats->prototypes = scene->meshes.size();
  }
  return scene;
}

}  // namespace envgrid
