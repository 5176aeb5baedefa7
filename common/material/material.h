// glTF 2.0 metallic-roughness material, with exactly the extensions the shared scenes use:
// KHR_materials_emissive_strength, KHR_materials_transmission + KHR_materials_ior (a dielectric),
// KHR_materials_specular (specularFactor 0 = pure Lambert, used by the reference scenes).
#pragma once
#include <string>

#include "common/math/vec.h"

namespace envgrid {

enum class AlphaMode { opaque, mask, blend };

struct TextureSlot {
  int texture = -1;  // index into Scene::textures, -1 = none
  int texcoord = 0;  // only TEXCOORD_0 is loaded; other sets are rejected at load
};

struct Material {
  std::string name;
  Vec3 base_color{1, 1, 1};
  float base_alpha = 1;
  TextureSlot base_color_texture;
  float metallic = 1, roughness = 1;
  TextureSlot metallic_roughness_texture;  // G = roughness, B = metallic
  TextureSlot normal_texture;
  float normal_scale = 1;
  Vec3 emissive{0, 0, 0};
  TextureSlot emissive_texture;
  float emissive_strength = 1;
  AlphaMode alpha_mode = AlphaMode::opaque;
  float alpha_cutoff = 0.5f;
  bool double_sided = false;
  float transmission = 0;
  float ior = 1.5f;
  float specular = 1;
  Vec3 specular_color{1, 1, 1};
};

}  // namespace envgrid
