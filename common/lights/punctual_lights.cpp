#include "common/lights/punctual_lights.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace envgrid {

namespace {
constexpr float kLumensPerWatt = 683.0f;  // the glTF importer's PBR_WATTS_TO_LUMENS
}

Lamp make_point_lamp(Vec3 position, Vec3 color, float candela) {
  Lamp l;
  l.type = LampType::point;
  l.position = position;
  l.intensity = color * (candela / kLumensPerWatt);
  return l;
}

Lamp make_spot_lamp(Vec3 position, Vec3 direction, Vec3 color, float candela, float inner_angle, float outer_angle) {
  Lamp l = make_point_lamp(position, color, candela);
  l.type = LampType::spot;
  l.direction = normalize(direction);
  l.cos_outer = std::cos(outer_angle);
  const float blend = outer_angle > 0 ? std::clamp(1.0f - inner_angle / outer_angle, 0.0f, 1.0f) : 0.0f;
  const float band = (1.0f - l.cos_outer) * blend;
  l.inv_smooth_band = band > 0 ? 1.0f / band : std::numeric_limits<float>::infinity();
  return l;
}

Lamp make_directional_lamp(Vec3 direction, Vec3 color, float lux) {
  Lamp l;
  l.type = LampType::directional;
  l.direction = normalize(direction);
  l.intensity = color * (lux / kLumensPerWatt);
  return l;
}

float spot_attenuation(const Lamp& lamp, Vec3 to_point) {
  const float c = dot(to_point, lamp.direction);
  if (!(c > lamp.cos_outer)) return 0;
  if (std::isinf(lamp.inv_smooth_band)) return 1;
  const float f = std::min(1.0f, (c - lamp.cos_outer) * lamp.inv_smooth_band);
  return f * f * (3 - 2 * f);
}

void LampSet::build(std::vector<Lamp> lamps, float scene_radius) {
  lamps_ = std::move(lamps);
  pick_probability_.assign(lamps_.size(), 0.0f);
  if (lamps_.empty()) return;
  // Power per lamp (Blender's convention: a spot counts as the point light it masks), quantised to
  // integer counts summing to at most 2^24; a lamp with any power keeps a count of at least 1.
  std::vector<double> power(lamps_.size());
  double total = 0;
  const double area = kPi * double(std::max(scene_radius, 1e-6f)) * double(std::max(scene_radius, 1e-6f));
  for (size_t i = 0; i < lamps_.size(); ++i) {
    const double lum = std::max(0.0, double(luminance(lamps_[i].intensity)));
    power[i] = lamps_[i].type == LampType::directional ? lum * area : lum * 4.0 * kPi;
    if (!std::isfinite(power[i])) power[i] = 0;
    total += power[i];
  }
  std::vector<uint32_t> counts(lamps_.size(), 0);
  if (total > 0) {
    for (size_t i = 0; i < lamps_.size(); ++i)
      if (power[i] > 0) counts[i] = std::max<uint32_t>(1, uint32_t(std::floor(power[i] / total * double(1 << 24))));
  }
  picker_ = AliasTable(counts);
  for (size_t i = 0; i < lamps_.size(); ++i)
    pick_probability_[i] = picker_.total() > 0 ? float(double(counts[i]) / double(picker_.total())) : 0.0f;
}

bool LampSet::sample(Vec3 p, uint64_t bits, LampSample& out) const {
  AliasDraw draw;
  if (!picker_.sample(bits, draw)) return false;
  const Lamp& lamp = lamps_[draw.index];
  out.pick_probability = float(double(draw.count) / double(picker_.total()));
  if (lamp.type == LampType::directional) {
    out.direction = -lamp.direction;
    out.distance = std::numeric_limits<float>::infinity();
    out.irradiance = lamp.intensity;
    return true;
  }
  const Vec3 to_lamp = lamp.position - p;
  const float d2 = dot(to_lamp, to_lamp);
  if (!(d2 > 0)) return false;
  out.distance = std::sqrt(d2);
  out.direction = to_lamp / out.distance;
  float atten = 1;
  if (lamp.type == LampType::spot) {
    atten = spot_attenuation(lamp, -out.direction);
    if (atten <= 0) return false;
  }
  out.irradiance = lamp.intensity * (atten / d2);
  return true;
}

}  // namespace envgrid
