// KHR_lights_punctual lamps: point, spot and directional lights, in the units Blender's glTF importer
// gives them in its default ("Standard") lighting mode, so that a lamp is as bright as in Cycles after
// import: a point or spot light of I candela becomes a Blender lamp of I x 4 pi / 683 W, which Cycles
// renders with radiant intensity W / (4 pi) = I / 683 W/sr; a directional light of E lux becomes a sun
// of E / 683 W/m^2. A spot keeps Blender's cone: size 2 x outer angle, blend 1 - inner / outer, and
// Cycles' falloff smoothstep((cos t - cos outer) / ((1 - cos outer) x blend)) (kernel/light/spot.h).
// Lamps are points (radius 0: hard shadows; Blender's importer leaves its default 0.25 m radius, whose
// irradiance away from the lamp is the same) with no range cut-off (Blender ignores `range` too).
//
// Sampled by next-event estimation beside the environment: one lamp per vertex, chosen in proportion to
// its power (integer alias table: the pick probability is exactly count / total).
#pragma once
#include <string>
#include <vector>

#include "common/math/vec.h"
#include "common/sampling/alias_table.h"

namespace envgrid {

enum class LampType { point, spot, directional };

struct Lamp {
  std::string name;
  LampType type = LampType::point;
  Vec3 position;              // point, spot: world space
  Vec3 direction{0, 0, -1};   // spot, directional: where the light goes (the node's -Z), unit
  Vec3 intensity;             // point, spot: W/sr; directional: W/m^2 (irradiance facing the light)
  float cos_outer = -1;       // spot: cosine of the outer half-angle
  float inv_smooth_band = 0;  // spot: 1 / ((1 - cos_outer) x blend); +inf for a hard edge (blend 0)
};

// Lamp values from glTF: candela or lux, linear colour, cone half-angles in radians.
Lamp make_point_lamp(Vec3 position, Vec3 color, float candela);
Lamp make_spot_lamp(Vec3 position, Vec3 direction, Vec3 color, float candela, float inner_angle, float outer_angle);
Lamp make_directional_lamp(Vec3 direction, Vec3 color, float lux);

// The spot cone's attenuation for light leaving towards `to_point` (unit): 0 outside, 1 inside the
// blend band, Cycles' smoothstep in it.
float spot_attenuation(const Lamp& lamp, Vec3 to_point);

// What reaches a point from one lamp: the direction towards the lamp, the distance to it (infinite for
// a directional lamp) and the irradiance it gives a surface facing it (W/m^2: I / d^2, or E).
struct LampSample {
  Vec3 direction;
  float distance = 0;
  Vec3 irradiance;
  float pick_probability = 0;
};

class LampSet {
 public:
  // `scene_radius` sizes a directional lamp's power (irradiance x the scene's cross-section) for picking.
  void build(std::vector<Lamp> lamps, float scene_radius);
  bool empty() const { return lamps_.empty(); }
  const std::vector<Lamp>& lamps() const { return lamps_; }
  float pick_probability(size_t index) const { return pick_probability_[index]; }
  // One lamp drawn by power with `bits`; false when there is none or it sends nothing towards p.
  bool sample(Vec3 p, uint64_t bits, LampSample& out) const;

 private:
  std::vector<Lamp> lamps_;
  AliasTable picker_;
  std::vector<float> pick_probability_;
};

}  // namespace envgrid
