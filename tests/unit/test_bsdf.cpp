// Every BSDF lobe: sample() against pdf() by chi-square, sample weights equal eval()/pdf(), reciprocity,
// energy never created.
#include <gtest/gtest.h>

#include <cmath>

#include "common/material/bsdf.h"
#include "common/sampling/rng.h"
#include "tests/unit/stats.h"

using namespace envgrid;
using envgrid::test::chi_square;
using envgrid::test::mean_of;

namespace {

const Vec3 kNormal(0, 0, 1);

Vec3 dir_from(double cos_theta, double phi) {
  double s = std::sqrt(std::max(0.0, 1 - cos_theta * cos_theta));
  return Vec3(float(s * std::cos(phi)), float(s * std::sin(phi)), float(cos_theta));
}

void chi_square_bsdf(const BsdfParams& p, float wo_theta_deg, const char* label) {
  Bsdf bsdf(p, kNormal, kNormal, true);
  Vec3 wo = dir_from(std::cos(wo_theta_deg * M_PI / 180), 0.3);
  const int n_theta = 16, n_phi = 32, sub = 8, n = 500000;
  std::vector<double> obs(n_theta * n_phi, 0), exp(n_theta * n_phi, 0);
  // Expected: integrate pdf over each bin (uniform in cos theta and phi over the upper hemisphere).
  for (int a = 0; a < n_theta; ++a)
    for (int b = 0; b < n_phi; ++b) {
      double s = 0;
      for (int i = 0; i < sub; ++i)
        for (int k = 0; k < sub; ++k) {
          double ct = (a + (i + 0.5) / sub) / n_theta, phi = 2 * M_PI * (b + (k + 0.5) / sub) / n_phi;
          s += bsdf.pdf(wo, dir_from(ct, phi));
        }
      exp[a * n_phi + b] = n * s / (sub * sub) * (1.0 / n_theta) * (2 * M_PI / n_phi);
    }
  PixelRng rng(9, 1, 2, 3);
  std::vector<double> weights;
  for (int s = 0; s < n; ++s) {
    BsdfSample bs;
    float u0 = rng.next_float(), u1 = rng.next_float(), u2 = rng.next_float();
    if (!bsdf.sample(wo, u0, u1, u2, bs)) {
      weights.push_back(0);
      continue;
    }
    ASSERT_FALSE(bs.delta);
    ASSERT_GT(bs.wi.z, 0) << label;
    // The sample's pdf and weight are exactly what pdf() and eval() say.
    float pdf = bsdf.pdf(wo, bs.wi);
    ASSERT_NEAR(bs.pdf, pdf, 1e-4f * pdf) << label;
    Vec3 f = bsdf.eval(wo, bs.wi);
    ASSERT_NEAR(bs.weight.x, f.x / pdf, 1e-3f * (1 + f.x / pdf)) << label;
    weights.push_back(bs.weight.y);
    double ct = bs.wi.z, phi = std::atan2(double(bs.wi.y), double(bs.wi.x));
    if (phi < 0) phi += 2 * M_PI;
    int a = std::min(n_theta - 1, int(ct * n_theta)), b = std::min(n_phi - 1, int(phi / (2 * M_PI) * n_phi));
    obs[a * n_phi + b] += 1;
  }
  auto r = chi_square(obs, exp);
  EXPECT_EQ(r.outside_mass, 0) << label;
  EXPECT_GT(r.p_value, 1e-3) << label << " " << r.summary();
  // Energy: the albedo estimate (mean weight) never exceeds 1 beyond its noise.
  auto m = mean_of(weights);
  EXPECT_LT(m.mean, 1.0 + 4 * m.standard_error + 1e-6) << label << " albedo " << m.mean;
}

}  // namespace

TEST(Bsdf, ChiSquareLambert) {
  BsdfParams p;
  p.specular = 0;
  p.metallic = 0;
  chi_square_bsdf(p, 30, "lambert");
}

TEST(Bsdf, ChiSquareDielectricGgxOverDiffuse) {
  BsdfParams p;
  p.base_color = {0.5f, 0.6f, 0.7f};
  p.metallic = 0;
  p.roughness = 0.5f;
  chi_square_bsdf(p, 60, "dielectric rough 0.5");
}

TEST(Bsdf, ChiSquareMetalRough) {
  BsdfParams p;
  p.base_color = {0.9f, 0.7f, 0.4f};
  p.metallic = 1;
  p.roughness = 0.4f;
  chi_square_bsdf(p, 45, "metal rough 0.4");
  p.roughness = 0.9f;
  chi_square_bsdf(p, 10, "metal rough 0.9");
}

TEST(Bsdf, ChiSquareHalfMetallic) {
  BsdfParams p;
  p.metallic = 0.5f;
  p.roughness = 0.6f;
  chi_square_bsdf(p, 70, "half metallic");
}

TEST(Bsdf, LambertWithSpecularZeroIsExactlyBaseColorOverPi) {
  BsdfParams p;
  p.base_color = {0.2f, 0.5f, 1.0f};
  p.specular = 0;
  p.metallic = 0;
  p.roughness = 0.3f;
  Bsdf bsdf(p, kNormal, kNormal, true);
  Vec3 wo = dir_from(0.8, 1.0), wi = dir_from(0.4, 2.5);
  Vec3 f = bsdf.eval(wo, wi);
  EXPECT_NEAR(f.x, 0.2f / M_PI * 0.4f, 1e-6);
  EXPECT_NEAR(f.z, 1.0f / M_PI * 0.4f, 1e-6);
  EXPECT_NEAR(bsdf.pdf(wo, wi), 0.4 / M_PI, 1e-6);
}

TEST(Bsdf, ReciprocalInItsDirections) {
  BsdfParams p;
  p.base_color = {0.5f, 0.6f, 0.7f};
  p.metallic = 0.3f;
  p.roughness = 0.45f;
  Bsdf bsdf(p, kNormal, kNormal, true);
  for (int k = 0; k < 50; ++k) {
    Vec3 a = dir_from(0.1 + 0.018 * k, 0.37 * k), b = dir_from(0.95 - 0.017 * k, 1.3 + 0.11 * k);
    // eval includes |cos(wi)|: divide it out before comparing f(a, b) with f(b, a).
    Vec3 fab = bsdf.eval(a, b) / b.z, fba = bsdf.eval(b, a) / a.z;
    EXPECT_NEAR(fab.x, fba.x, 1e-4f * (1 + fab.x));
    EXPECT_NEAR(fab.y, fba.y, 1e-4f * (1 + fab.y));
  }
}

TEST(Bsdf, SmoothGlassReflectsAndRefractsByFresnel) {
  BsdfParams p;
  p.transmission = 1;
  p.roughness = 0;
  p.metallic = 0;
  p.ior = 1.5f;
  Bsdf bsdf(p, kNormal, kNormal, true);
  EXPECT_TRUE(bsdf.is_delta_only());
  Vec3 wo = dir_from(std::cos(0.7), 0.0);
  const float fresnel = Bsdf::dielectric_fresnel(float(std::cos(0.7)), 1.5f);
  PixelRng rng(5, 0, 0, 0);
  int reflected = 0, n = 100000;
  for (int s = 0; s < n; ++s) {
    BsdfSample bs;
    ASSERT_TRUE(bsdf.sample(wo, rng.next_float(), rng.next_float(), rng.next_float(), bs));
    ASSERT_TRUE(bs.delta);
    if (bs.wi.z > 0) {
      ++reflected;
      EXPECT_NEAR(bs.wi.x, -wo.x, 1e-6);
    } else {
      // Snell: sin(theta_t) = sin(theta_i) / 1.5.
      double sin_t = std::sqrt(bs.wi.x * bs.wi.x + bs.wi.y * bs.wi.y);
      EXPECT_NEAR(sin_t, std::sin(0.7) / 1.5, 1e-5);
    }
  }
  double sigma = std::sqrt(n * fresnel * (1 - fresnel));
  EXPECT_NEAR(reflected, n * fresnel, 5 * sigma);
  // Normal incidence from the outside: ((n - 1) / (n + 1))^2 = 0.04.
  EXPECT_NEAR(Bsdf::dielectric_fresnel(1.0f, 1.5f), 0.04f, 1e-6f);
  // From the inside past the critical angle: total internal reflection.
  EXPECT_EQ(Bsdf::dielectric_fresnel(std::cos(1.0f), 1 / 1.5f), 1.0f);
}

TEST(Bsdf, NoReflectionIntoTheLowerHemisphere) {
  BsdfParams p;
  Bsdf bsdf(p, kNormal, kNormal, true);
  Vec3 wo = dir_from(0.5, 0), below = dir_from(-0.5, 1);
  EXPECT_TRUE(is_black(bsdf.eval(wo, below)));
  EXPECT_EQ(bsdf.pdf(wo, below), 0.0f);
}
