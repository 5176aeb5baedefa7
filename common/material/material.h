// glTF 2.0 metallic-roughness material, with exactly the extensions the shared scenes use:
// KHR_materials_emissive_strength, KHR_materials_transmission + KHR_materials_ior (a dielectric),
// KHR_materials_specular (specularFactor 0 = pure Lambert, used by the reference scenes), and on every
// texture reference KHR_texture_transform (Blender writes one for each Mapping node) and TEXCOORD_1.
#pragma once
#include <cmath>
#include <string>

#include "common/math/vec.h"

namespace envgrid {

enum class AlphaMode { opaque, mask, blend };

// A texture reference: which texture, which uv set, and the KHR_texture_transform of its uvs as a 2 x 3
// affine map, uv' = T(offset) R(rotation) S(scale) uv with the extension's R = [cos r, sin r; -sin r, cos r].
struct TextureSlot {
  int texture = -1;                         // index into Scene::textures, -1 = none
  int texcoord = 0;                         // 0 = TEXCOORD_0, 1 = TEXCOORD_1
  float transform[6] = {1, 0, 0, 0, 1, 0};  // u' = t0 u + t1 v + t2, v' = t3 u + t4 v + t5

  static TextureSlot with_transform(int texture, int texcoord, const float offset[2], float rotation,
                                    const float scale[2]) {
    TextureSlot s;
    s.texture = texture;
    s.texcoord = texcoord;
    const float c = std::cos(rotation), n = std::sin(rotation);
    const float m[6] = {c * scale[0], n * scale[1], offset[0], -n * scale[0], c * scale[1], offset[1]};
    for (int i = 0; i < 6; ++i) s.transform[i] = m[i];
    return s;
  }
  Vec2 apply(Vec2 uv) const {
    return {transform[0] * uv.x + transform[1] * uv.y + transform[2],
            transform[3] * uv.x + transform[4] * uv.y + transform[5]};
  }
  // The uvs this slot samples at, from the hit's two sets.
  Vec2 uv(Vec2 uv0, Vec2 uv1) const { return apply(texcoord == 1 ? uv1 : uv0); }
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
