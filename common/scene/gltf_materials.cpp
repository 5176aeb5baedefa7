// The glTF loader's materials and their textures (KHR_texture_transform, samplers, the extensions of
// material.h), and the image decoder tinygltf calls, with its size limit.
#include <stb/stb_image.h>

#include <cmath>
#include <cstring>

#include "common/scene/gltf_internal.h"
#include "common/util/log.h"

namespace envgrid::gltf {
namespace {

double number_or(const tinygltf::Value& obj, const char* key, double fallback) {
  if (!obj.IsObject() || !obj.Has(key)) return fallback;
  const auto& v = obj.Get(key);
  return v.IsNumber() ? v.GetNumberAsDouble() : fallback;
}

}  // namespace

// One decoded Texture per (glTF texture, colour space); created on first use by a material.
// A texture reference with its uv set and KHR_texture_transform (whose texCoord, when given, overrides
// the reference's, as the extension says).
template <class Info>
TextureSlot Loader::texture_slot(const Info& info, bool srgb, const std::string& what, const std::string& json_path) {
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

int Loader::texture_slot_index(int index, int texcoord, bool srgb, const std::string& what,
                               const std::string& json_path) {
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

void Loader::load_textures() { scene_.textures.reserve(model_.textures.size() * 2); }

void Loader::load_materials() {
  for (size_t i = 0; i < model_.materials.size(); ++i) {
    const auto& gm = model_.materials[i];
    std::string what = "material " + std::to_string(i) + " '" + gm.name + "'";
    const std::string json_path = "materials[" + std::to_string(i) + "]";
    Material m;
    m.name = gm.name;
    const auto& pbr = gm.pbrMetallicRoughness;
    if (pbr.baseColorFactor.size() == 4) {
      m.base_color = Vec3(float(pbr.baseColorFactor[0]), float(pbr.baseColorFactor[1]), float(pbr.baseColorFactor[2]));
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
    present_index(gm.occlusionTexture.index, model_.textures.size(), json_path + ".occlusionTexture.index", "textures");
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

}  // namespace envgrid::gltf
