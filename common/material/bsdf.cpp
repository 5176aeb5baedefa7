#include "common/material/bsdf.h"

#include <algorithm>
#include <cmath>

namespace envgrid {
namespace {
constexpr float kMinAlpha = 1e-3f;  // roughness 0 becomes a very sharp (but not delta) GGX lobe

float pow5(float x) {
  float x2 = x * x;
  return x2 * x2 * x;
}

Vec3 sample_cosine_hemisphere(float u1, float u2) {
  float r = std::sqrt(u1), phi = 2 * kPi * u2;
  return {r * std::cos(phi), r * std::sin(phi), std::sqrt(std::max(0.0f, 1 - u1))};
}

// Visible-normal sampling of GGX (Heitz 2018), isotropic, local frame with n = +z.
Vec3 sample_ggx_vndf(Vec3 wo, float alpha, float u1, float u2) {
  Vec3 vh = normalize(Vec3(alpha * wo.x, alpha * wo.y, wo.z));
  float lensq = vh.x * vh.x + vh.y * vh.y;
  Vec3 t1 = lensq > 0 ? Vec3(-vh.y, vh.x, 0) / std::sqrt(lensq) : Vec3(1, 0, 0);
  Vec3 t2 = cross(vh, t1);
  float r = std::sqrt(u1), phi = 2 * kPi * u2;
  float p1 = r * std::cos(phi), p2 = r * std::sin(phi);
  float s = 0.5f * (1 + vh.z);
  p2 = (1 - s) * std::sqrt(std::max(0.0f, 1 - p1 * p1)) + s * p2;
  Vec3 nh = t1 * p1 + t2 * p2 + vh * std::sqrt(std::max(0.0f, 1 - p1 * p1 - p2 * p2));
  return normalize(Vec3(alpha * nh.x, alpha * nh.y, std::max(1e-7f, nh.z)));
}

Vec3 reflect(Vec3 v, Vec3 n) { return n * (2 * dot(v, n)) - v; }
}  // namespace

float Bsdf::ggx_d(float n_dot_h, float alpha) {
  if (n_dot_h <= 0) return 0;
  float a2 = alpha * alpha;
  float d = n_dot_h * n_dot_h * (a2 - 1) + 1;
  return a2 / (kPi * d * d);
}

float Bsdf::smith_g1(float n_dot_x, float alpha) {
  float c = std::abs(n_dot_x);
  float a2 = alpha * alpha;
  return 2 * c / (c + std::sqrt(a2 + (1 - a2) * c * c));
}

float Bsdf::dielectric_fresnel(float cos_i, float eta) {
  cos_i = std::clamp(cos_i, 0.0f, 1.0f);
  float sin2_t = (1 - cos_i * cos_i) / (eta * eta);
  if (sin2_t >= 1) return 1;  // total internal reflection
  float cos_t = std::sqrt(1 - sin2_t);
  float rs = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
  float rp = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
  return 0.5f * (rs * rs + rp * rp);
}

Bsdf::Bsdf(const BsdfParams& p, Vec3 shading_normal, Vec3 geometric_normal, bool front_face)
    : frame_(Frame::from_normal(shading_normal)),
      ng_(geometric_normal),
      base_color_(p.base_color),
      metallic_(std::clamp(p.metallic, 0.0f, 1.0f)),
      alpha_(std::max(kMinAlpha, std::clamp(p.roughness, 0.0f, 1.0f) * std::clamp(p.roughness, 0.0f, 1.0f))),
      specular_(std::clamp(p.specular, 0.0f, 1.0f)),
      specular_color_(p.specular_color),
      transmission_(std::clamp(p.transmission, 0.0f, 1.0f) * (1 - std::clamp(p.metallic, 0.0f, 1.0f))),
      eta_(front_face ? p.ior : 1.0f / p.ior),
      f0_ior_(((p.ior - 1) / (p.ior + 1)) * ((p.ior - 1) / (p.ior + 1))) {}

Vec3 Bsdf::eval_local(Vec3 wo, Vec3 wi) const {
  if (wi.z <= 0) return {};
  Vec3 diffuse = base_color_ * kInvPi;
  // A view below the shading normal (a smooth silhouette): the diffuse lobe still reflects, as Cycles'
  // does; the specular layer, defined for views above its normal only, does not.
  if (wo.z <= 0) return diffuse * ((1 - metallic_) * (1 - transmission_) * wi.z);
  Vec3 result;
  const bool has_layer = specular_ > 0 || metallic_ > 0;
  float v_dot_h = 1, spec = 0;
  if (has_layer) {
    Vec3 h = normalize(wo + wi);
    v_dot_h = std::max(0.0f, dot(wo, h));
    float vis = smith_g1(wi.z, alpha_) * smith_g1(wo.z, alpha_) / (4 * wi.z * wo.z);
    spec = ggx_d(h.z, alpha_) * vis;
  }
  float schlick = pow5(1 - v_dot_h);
  // Dielectric: KHR_materials_specular's fresnel_mix with f0 from the ior.
  Vec3 f0 = vmin(specular_color_ * f0_ior_, Vec3(1));
  Vec3 fr = f0 + (Vec3(1) - f0) * schlick;
  Vec3 dielectric = diffuse * (1 - specular_ * max_component(fr)) + fr * (specular_ * spec);
  Vec3 metal = (base_color_ + (Vec3(1) - base_color_) * schlick) * spec;
  result = dielectric * (1 - metallic_) + metal * metallic_;
  return result * (1 - transmission_) * wi.z;
}

float Bsdf::specular_probability(Vec3 wo) const {
  if (specular_ <= 0 && metallic_ <= 0) return 0;
  if (metallic_ >= 1) return 1;
  float f = 0.04f + 0.96f * pow5(1 - std::clamp(wo.z, 0.0f, 1.0f));
  float w = metallic_ + (1 - metallic_) * specular_ * f;
  return std::clamp(w, 0.1f, 0.9f);
}

float Bsdf::pdf_local(Vec3 wo, Vec3 wi) const {
  if (wo.z <= 0 || wi.z <= 0) return 0;
  float ps = specular_probability(wo);
  float p = (1 - ps) * wi.z * kInvPi;
  if (ps > 0) {
    Vec3 h = normalize(wo + wi);
    float v_dot_h = dot(wo, h);
    if (v_dot_h > 0) {
      float pdf_h = smith_g1(wo.z, alpha_) * v_dot_h * ggx_d(h.z, alpha_) / wo.z;
      p += ps * pdf_h / (4 * v_dot_h);
    }
  }
  return p * (1 - transmission_);
}

Vec3 Bsdf::eval(Vec3 wo, Vec3 wi) const {
  // As Cycles evaluates it: the lobes see the shading normal only, so a light below the facet but above
  // the smooth surface still lights it (its shadow ray, from shadow_ray_origin, decides). Sampling and
  // pdf() keep directions above the facet (what sample() can produce), as Cycles' sampling does.
  return eval_local(frame_.to_local(wo), frame_.to_local(wi));
}

float Bsdf::pdf(Vec3 wo, Vec3 wi) const {
  if (dot(wi, ng_) <= 0) return 0;
  return pdf_local(frame_.to_local(wo), frame_.to_local(wi));
}

bool Bsdf::sample_glass(Vec3 wo, float u, BsdfSample& out) const {
  // Smooth dielectric in the shading frame; wo.z > 0 is outside as seen from wo.
  float f = dielectric_fresnel(wo.z, eta_);
  Vec3 wi_local;
  Vec3 weight;
  float prob;
  if (u < f) {
    wi_local = Vec3(-wo.x, -wo.y, wo.z);
    weight = Vec3(1);
    prob = f;
  } else {
    float cos_i = wo.z;
    float sin2_t = (1 - cos_i * cos_i) / (eta_ * eta_);
    float cos_t = std::sqrt(std::max(0.0f, 1 - sin2_t));
    wi_local = normalize(Vec3(-wo.x / eta_, -wo.y / eta_, -cos_t));
    weight = base_color_;
    prob = 1 - f;
  }
  out.wi = frame_.to_world(wi_local);
  out.weight = weight;
  out.pdf = prob * transmission_;
  out.delta = true;
  return true;
}

bool Bsdf::sample(Vec3 wo_world, float u0, float u1, float u2, BsdfSample& out) const {
  Vec3 wo = frame_.to_local(wo_world);
  if (wo.z <= 0) return false;
  if (u0 < transmission_) return sample_glass(wo, u1, out);
  // Re-use u0 for the lobe choice inside the opaque part.
  float u_lobe = transmission_ > 0 ? (u0 - transmission_) / (1 - transmission_) : u0;
  float ps = specular_probability(wo);
  Vec3 wi;
  if (u_lobe < ps) {
    Vec3 h = sample_ggx_vndf(wo, alpha_, u1, u2);
    wi = reflect(wo, h);
  } else {
    wi = sample_cosine_hemisphere(u1, u2);
  }
  if (wi.z <= 0) return false;
  out.wi = frame_.to_world(wi);
  if (dot(out.wi, ng_) <= 0) return false;
  out.pdf = pdf_local(wo, wi);
  if (!(out.pdf > 0)) return false;
  // pdf includes the (1 - transmission) lobe-choice factor, as does eval: the weight is exact.
  out.weight = eval_local(wo, wi) / out.pdf;
  out.delta = false;
  return true;
}

}  // namespace envgrid
