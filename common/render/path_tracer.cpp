#include "common/render/path_tracer.h"

namespace envgrid {

ShadingPoint shade(const Scene& scene, const SurfaceHit& hit, Vec3 ray_direction) {
  ShadingPoint sp;
  sp.position = hit.position;
  const Material& m = scene.material(hit.material);
  sp.front_face = dot(hit.geometric_normal, ray_direction) < 0;
  sp.geometric_normal = sp.front_face ? hit.geometric_normal : -hit.geometric_normal;
  // Both sides shade alike (as Cycles renders glTF, whatever doubleSided says): normals face the ray.
  sp.shading_normal = hit.shading_normal;
  if (dot(sp.shading_normal, sp.geometric_normal) < 0) sp.shading_normal = -sp.shading_normal;

  Vec3 base = m.base_color * Vec3(hit.color.r, hit.color.g, hit.color.b);  // COLOR_0, white when absent
  if (m.base_color_texture.texture >= 0)
    base = base * scene.textures[m.base_color_texture.texture].sample(m.base_color_texture.uv(hit.uv, hit.uv1)).rgb();
  float metallic = m.metallic, roughness = m.roughness;
  if (m.metallic_roughness_texture.texture >= 0) {
    Rgba t =
        scene.textures[m.metallic_roughness_texture.texture].sample(m.metallic_roughness_texture.uv(hit.uv, hit.uv1));
    roughness *= t.g;
    metallic *= t.b;
  }
  Vec3 emission = m.emissive * m.emissive_strength;
  if (m.emissive_texture.texture >= 0 && !is_black(emission))
    emission =
        emission * scene.textures[m.emissive_texture.texture].sample(m.emissive_texture.uv(hit.uv, hit.uv1)).rgb();
  sp.emission = emission;
  sp.bsdf.base_color = base;
  sp.bsdf.metallic = metallic;
  sp.bsdf.roughness = roughness;
  sp.bsdf.specular = m.specular;
  sp.bsdf.specular_color = m.specular_color;
  sp.bsdf.transmission = m.transmission;
  sp.bsdf.ior = m.ior;
  return sp;
}

}  // namespace envgrid
