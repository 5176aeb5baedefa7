// The glTF BRDF (specification appendix B) at one shading point: Lambert diffuse under a Schlick-Fresnel
// GGX layer (separable Smith shadowing), metal as GGX with a coloured Schlick Fresnel, mixed by metallic;
// KHR_materials_transmission as a smooth Fresnel dielectric mixed in by the transmission factor.
// eval / pdf / sample mirror each other: sample() returns the same value eval() / pdf() give.
// Directions point away from the surface; all vectors are in world space.
#pragma once
#include "common/math/vec.h"

namespace envgrid {

struct BsdfSample {
  Vec3 wi;
  Vec3 weight;    // f * |cos| / pdf
  float pdf = 0;  // solid-angle pdf; for a delta lobe, the lobe's discrete probability
  bool delta = false;
};

struct BsdfParams {
  Vec3 base_color{1, 1, 1};
  float metallic = 0;
  float roughness = 1;
  float specular = 1;
  Vec3 specular_color{1, 1, 1};
  float transmission = 0;
  float ior = 1.5f;
};

class Bsdf {
 public:
  // shading_normal and geometric_normal must face the side of wo (the caller flips them).
  Bsdf() = default;  // an unset slot (the path tracer keeps a vertex's BSDF across iterations), assigned before use
  Bsdf(const BsdfParams& p, Vec3 shading_normal, Vec3 geometric_normal, bool front_face);

  // f(wo, wi) * |cos(n_s, wi)| for the non-delta lobes.
  Vec3 eval(Vec3 wo, Vec3 wi) const;
  float pdf(Vec3 wo, Vec3 wi) const;
  // u0 picks a lobe, (u1, u2) the direction. Returns false when no direction was produced.
  bool sample(Vec3 wo, float u0, float u1, float u2, BsdfSample& out) const;
  // True when every lobe is a delta (no point in light sampling).
  bool is_delta_only() const { return transmission_ >= 1.0f; }
  bool has_non_delta() const { return transmission_ < 1.0f; }

  // Building blocks, exposed for tests.
  static float ggx_d(float n_dot_h, float alpha);
  static float smith_g1(float n_dot_x, float alpha);
  static float dielectric_fresnel(float cos_i, float eta);

 private:
  Vec3 eval_local(Vec3 wo, Vec3 wi) const;
  float pdf_local(Vec3 wo, Vec3 wi) const;
  float specular_probability(Vec3 wo) const;
  bool sample_glass(Vec3 wo_local, float u, BsdfSample& out) const;

  Frame frame_;
  Vec3 ng_;
  Vec3 base_color_;
  float metallic_, alpha_, specular_;
  Vec3 specular_color_;
  float transmission_, eta_;  // eta = n_inside / n_outside seen from wo's side
  float f0_ior_;              // ((ior - 1) / (ior + 1))^2
};

}  // namespace envgrid
