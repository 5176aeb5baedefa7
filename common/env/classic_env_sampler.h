// The classic (baseline) environment sampler: the integer SAT drawn over the whole map, so that
// p(direction) = q_texel / Q_map / solid_angle(texel). sample / pdf / eval read the same integers.
#pragma once
#include "common/env/environment_map.h"

namespace envgrid {

class ClassicEnvSampler {
 public:
  explicit ClassicEnvSampler(const EnvironmentMap& map) : map_(&map), whole_{0, 0, map.width(), map.height()} {
    total_ = map.sat().total();
  }

  const EnvironmentMap& map() const { return *map_; }

  // Returns false when the map has no energy (then pdf_direction is 0 everywhere).
  bool sample_direction(uint64_t texel_bits, float u1, float u2, EnvSample& out) const {
    int x, y;
    if (!map_->sat().sample(whole_, texel_bits, x, y)) return false;
    out.direction = map_->direction_in_texel(x, y, u1, u2);
    set_sample_texel(*map_, x, y, out);
    out.pdf = texel_pdf(x, y);
    return true;
  }

  float pdf_direction(Vec3 world_dir) const {
    int x, y;
    map_->texel_of(world_dir, x, y);
    return texel_pdf(x, y);
  }

  Vec3 eval(Vec3 world_dir) const { return map_->eval(world_dir); }

  // The integrator's light interface: the classic sampler does not depend on the shading point.
  struct Context {};
  Context context(Vec3 /*position*/) const { return {}; }
  Context at_vertex(Context c, int /*vertex*/) const { return c; }
  bool sample_direction(Context, uint64_t texel_bits, float u1, float u2, EnvSample& out) const {
    return sample_direction(texel_bits, u1, u2, out);
  }
  float pdf_direction(Context, Vec3 world_dir) const { return pdf_direction(world_dir); }
  // Cache hints: none, its search's first steps stay cached.
  void prefetch_at(Context, uint64_t /*bits*/) const {}
  void prefetch_sample(Context, uint64_t /*bits*/) const {}

  // Starts loading what texel_pdf(x, y) reads.
  void prefetch_texel_pdf(int x, int y) const { map_->sat().prefetch_texel(x, y); }

  float texel_pdf(int x, int y) const {
    if (total_ == 0) return 0.0f;
    return float(double(map_->sat().texel(x, y)) / double(total_) / map_->texel_solid_angle(y));
  }

 private:
  const EnvironmentMap* map_;
  TexelRect whole_;
  uint32_t total_;
};

}  // namespace envgrid
