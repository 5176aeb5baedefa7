// One learning path, in steps: hit, environment sample, lamp sample, scatter, roulette (learning_path.h).
#include "common/lightgrid/learning_path.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include "common/lightcache/path_records.h"
#include "common/render/path_tracer.h"
#include "common/render/renderer.h"
#include "common/sampling/rng.h"
#include "common/util/prefetch.h"

namespace envgrid {

uint64_t learning_pixel_stride(uint64_t pixels) {
  uint64_t stride = std::max<uint64_t>(1, uint64_t(double(pixels) * 0.6180339887498949));
  while (std::gcd(stride, pixels) != 1) ++stride;
  return stride;
}

namespace {

constexpr uint64_t kLearnSalt = 0x4c6561726e47726bULL;  // keeps learning paths apart from render paths
constexpr float kInf = std::numeric_limits<float>::infinity();

// The cosine of a direction arriving at a cached vertex (above the geometric surface; cached vertices
// are opaque, is_cacheable).
float arriving_cosine(Vec3 wi, const ShadingPoint& sp) {
  return dot(wi, sp.geometric_normal) > 0 ? std::max(0.0f, dot(wi, sp.shading_normal)) : 0.0f;
}

// A learning sample's weight g / pdf in the contribution's units (the radiance aside): 1, the arriving
// cosine, or the BSDF's f cos, each over the pdf it was drawn with. f_cos_over_pdf is f cos / pdf.
double learn_weight(LearnContribution c, float pdf, float cosine, double f_cos_over_pdf) {
  switch (c) {
    case LearnContribution::radiance: return 1.0 / pdf;
    case LearnContribution::cosine: return cosine / pdf;
    case LearnContribution::bsdf: return f_cos_over_pdf;
  }
  return 0;
}

// The pixel a learning path starts from (learning_pixel_stride).
uint64_t path_pixel(const LearnFrame& f, uint64_t path_index) {
  return learning_path_pixel(path_index, uint64_t(f.in.width) * uint64_t(f.in.height), f.pixel_stride);
}

// A scattering vertex of a learning path.
struct LearnVertex {
  PathVertex v;
  Vec3 above;  // the ray origin above its surface
  int bounce = 0;
  bool learning;          // bounce <= max_depth: the grid learns from it
  int cell;               // its grid cell, -1 when not learning
  int light_samples = 1;  // the environment samples it draws (learn_light_samples; 1 when not learning)
};

// The random numbers of a vertex's environment sample: drawn at every scattering vertex, used or not.
struct LightDraw {
  uint64_t bits;
  float pick, u1, u2;
};

// A vertex's environment sample direction, with its texel.
struct EnvDirection {
  Vec3 d;
  int tx = 0, ty = 0;
  float classic_pdf = -1;  // known for a classic sample (its draw's own pdf, bit for bit pdf_direction's)
};

class LearningPath {
 public:
  LearningPath(const LearnFrame& frame, uint64_t path_index, const LearnPathOutput& out, float* radiance);
  void trace();

 private:
  // The light sample's pdf of a direction: the mixture of the classic sampler and a cosine lobe around
  // the shading normal (cosine: the direction's with that normal).
  double mixture_pdf(float classic_pdf, float cosine) const {
    return s_.classic_fraction * double(classic_pdf) +
           (1 - s_.classic_fraction) * std::max(0.0, double(cosine)) * kInvPi;
  }
  double mixture_pdf(Vec3 d, Vec3 normal) const { return mixture_pdf(in_.classic.pdf_direction(d), dot(d, normal)); }
  void escape(int bounce);
  void learn_escape();
  LearnVertex arrive(const RayHit& hit, int bounce);
  LightDraw draw_light();
  void open_record(const LearnVertex& lv);
  void count_cache_read(const LearnVertex& lv);
  bool draw_direction(const PathVertex& v, const LightDraw& draw, EnvDirection& e) const;
  void sample_environment(const LearnVertex& lv, const LightDraw& draw);
  static LightDraw extra_light_draw(const LightDraw& first, int k);
  void light_sample(const LearnVertex& lv, const LightDraw& draw, int count, bool feeds_records);
  void light_by_lamp(const LearnVertex& lv, uint64_t lamp_bits);
  // The pixel's estimate counts light sampled at vertices 0..max_depth and light found by bounces
  // 1..max_depth + 1, as a render path does (path_tracer.h).
  bool pixel_samples_light_at(int bounce) const { return radiance_out_ && bounce <= s_.max_depth; }
  bool pixel_finds_light_at(int bounce) const { return radiance_out_ && bounce <= s_.max_depth + 1; }
  bool scatter(const LearnVertex& lv);
  bool roulette(int bounce);

  const LearnFrame& f_;
  const LearnInputs& in_;
  const LearnSettings& s_;
  const LearnPathOutput& out_;
  const uint64_t pixel_;
  PixelRng rng_;
  // Learning uses vertices 0..max_depth. The cache's records at vertices 0..2 each see max_depth bounces
  // (path_records.h), so with the cache the path scatters twice more and finds light once more.
  const bool caching_;
  const int last_scatter_, last_hit_;
  PathRecords records_;
  float* const radiance_out_;
  Vec3 origin_, direction_, throughput_{1}, radiance_{0};
  // The MIS weight of an environment hit needs the previous vertex's BSDF pdf and its NEE mixture pdf.
  bool previous_delta_ = true;
  float previous_bsdf_pdf_ = 0;
  Vec3 previous_normal_;
  // What the grid learns from the previous vertex's BSDF sample if it escapes: its cell (-1: that vertex
  // does not learn) and the sample's learn_weight.
  int previous_cell_ = -1;
  double previous_weight_ = 0;
  int previous_light_samples_ = 1;  // the light samples the previous vertex drew (the escape's balance weight)
  // For count_cache_read: the bounce that found this vertex was rough (the render's previous_rough),
  // and the path was already counted as one the cache would answer.
  bool previous_rough_ = false, cache_read_counted_ = false;
};

LearningPath::LearningPath(const LearnFrame& f, uint64_t path_index, const LearnPathOutput& out, float* radiance)
    : f_(f),
      in_(f.in),
      s_(f.in.settings),
      out_(out),
      pixel_(path_pixel(f, path_index)),
      rng_(f.in.settings.seed ^ kLearnSalt, uint32_t(pixel_ % f.in.width), uint32_t(pixel_ / f.in.width),
           uint32_t(path_index / (uint64_t(f.in.width) * uint64_t(f.in.height)))),
      caching_(out.cache != nullptr && f.in.settings.max_depth >= 1),
      last_scatter_(caching_ ? f.in.settings.max_depth + kCachedPathVertices - 2 : f.in.settings.max_depth),
      // The last vertex's continuation is traced: its pixel's light found there, the grid's escape.
      last_hit_(last_scatter_ + 1),
      records_(f.in.settings.max_depth),
      radiance_out_(radiance) {
  float jx = rng_.next_float(), jy = rng_.next_float();
  camera_ray(f.in.camera, f.in.width, f.in.height, float(pixel_ % f.in.width) + jx, float(pixel_ / f.in.width) + jy,
             origin_, direction_);
}

void LearningPath::trace() {
  for (int bounce = 0; bounce <= last_hit_; ++bounce) {
    RayHit hit;
    ++out_.counters.rays;
    if (!in_.scene.intersect(origin_, direction_, kInf, hit)) {
      escape(bounce);
      break;
    }
    const LearnVertex lv = arrive(hit, bounce);
    if (bounce > last_scatter_) break;
    const LightDraw draw = draw_light();
    if (caching_) count_cache_read(lv);
    open_record(lv);
    if (lv.v.bsdf.has_non_delta()) sample_environment(lv, draw);
    const uint64_t lamp_bits = draw_lamp_bits(in_.scene, rng_);
    if ((records_.count() > 0 || pixel_samples_light_at(bounce)) && lv.v.bsdf.has_non_delta())
      light_by_lamp(lv, lamp_bits);
    if (!scatter(lv)) break;
  }
  if (caching_) records_.flush(*out_.cache->map, *out_.cache->fixed);
  if (radiance_out_) {
    if (!is_finite(radiance_)) radiance_ = Vec3(0);  // dropped, as the render drops a non-finite path
    radiance_out_[0] = radiance_.x;
    radiance_out_[1] = radiance_.y;
    radiance_out_[2] = radiance_.z;
  }
}

// The path left the scene: its previous vertex's BSDF sample learns its escape, and the records find the sky.
void LearningPath::escape(int bounce) {
  if (previous_cell_ >= 0 && !previous_delta_) learn_escape();
  const bool pixel = pixel_finds_light_at(bounce);
  if (records_.count() > 0 || pixel) {
    const float w =
        previous_delta_ ? 1.0f : power_heuristic(previous_bsdf_pdf_, float(mixture_pdf(direction_, previous_normal_)));
    const Vec3 found = in_.env.eval(direction_) * w;
    if (records_.count() > 0) records_.add_found(bounce, found);
    if (pixel) radiance_ += throughput_ * found;
  }
}

// A learning vertex's BSDF sample that escaped to the sky: a second sample of the tile integral its
// light sample estimates, both weighted by the balance heuristic (p_mix: the light sample's pdf of this
// direction) so that together they count it once. Indoors it is what reaches the windows' tiles most
// often (the light sample's classic half aims at a sun the vertex rarely sees).
void LearningPath::learn_escape() {
  const double p_mix = mixture_pdf(direction_, previous_normal_);
  int tx, ty;
  in_.env.texel_of(direction_, tx, ty);
  const int tile = in_.tiles.tile_of_texel(tx, ty);
  const double le = luminance(in_.env.texel(tx, ty));
  const float bsdf_pdf = previous_bsdf_pdf_;
  if (in_.tiles.sum(tile) > 0 && le > 0 && bsdf_pdf > 0)
    out_.acc.add(size_t(previous_cell_), size_t(previous_cell_) * in_.tiles.count() + tile,
                 le * previous_weight_ * (bsdf_pdf / (bsdf_pdf + double(previous_light_samples_) * p_mix)) *
                     f_.inv_energy * kLearnFixedPointScale);
}

// The path's vertex at a hit: shaded (its emission found by the records), its BSDF and cell.
LearnVertex LearningPath::arrive(const RayHit& hit, int bounce) {
  LearnVertex lv;
  PathVertex& v = lv.v;
  lv.bounce = bounce;
  v.surface = in_.scene.surface(hit, direction_);
  v.sp = shade(in_.scene, v.surface, direction_);
  if (records_.count() > 0 && !is_black(v.sp.emission)) records_.add_found(bounce, v.sp.emission);
  if (pixel_finds_light_at(bounce)) radiance_ += throughput_ * v.sp.emission;
  lv.learning = bounce <= s_.max_depth;
  lv.light_samples = lv.learning ? learn_light_samples(s_, bounce) : 1;
  lv.cell = -1;
  if (bounce > last_scatter_) return lv;
  v.wo = -direction_;
  v.bsdf = Bsdf(v.sp.bsdf, v.sp.shading_normal, v.sp.geometric_normal, v.sp.front_face);
  lv.above = offset_ray_origin(v.sp.position, v.sp.geometric_normal, in_.scene.ray_offset_near_zero);
  lv.cell = lv.learning ? f_.cells.cell_of(v.sp.position) : -1;
  return lv;
}

LightDraw LearningPath::draw_light() {
  LightDraw draw;
  draw.bits = rng_.next_u64();
  draw.pick = rng_.next_float();
  draw.u1 = rng_.next_float();
  draw.u2 = rng_.next_float();
  return draw;
}

// For `--gi auto`: whether the path's first bounce hit the scene, and whether a render path would stop
// here on the cache: the render's condition (path_tracer.h answered_by_cache) but for the cell's records.
void LearningPath::count_cache_read(const LearnVertex& lv) {
  CacheReadCounts& counts = out_.cache->map->read_counts;
  if (lv.bounce == 1) ++counts.first_bounce_hits;
  if (cache_read_counted_ || lv.bounce < 1 || lv.bounce > kCacheWindows || !previous_rough_ ||
      !is_cacheable(lv.v.sp.bsdf, s_.cache))
    return;
  const float size = out_.cache->geometry->cell_size(lv.v.sp.position);
  if (!beyond_retrace(length(lv.v.sp.position - origin_), size, s_.cache)) return;
  ++counts.reads;
  cache_read_counted_ = true;
}

// With the cache, a record opens at each of the path's first cacheable vertices.
void LearningPath::open_record(const LearnVertex& lv) {
  if (!caching_ || lv.bounce >= kCachedPathVertices || !is_cacheable(lv.v.sp.bsdf, s_.cache)) return;
  uint64_t probes = 0;
  const ShadingPoint& sp = lv.v.sp;
  records_.open(out_.cache->geometry->key_with_side(in_.scene, sp.position, sp.geometric_normal, &probes), lv.bounce);
  out_.counters.shadow += probes;
  out_.counters.rays += probes;
}

// One direction from the mixture of the classic sampler and a cosine lobe around the shading normal.
// Its texel's radiance and classic pdf (two cache misses in the map's arrays) are read only once its
// shadow ray has escaped, which indoors it mostly does not; until then they load into cache.
bool LearningPath::draw_direction(const PathVertex& v, const LightDraw& draw, EnvDirection& e) const {
  if (draw.pick < s_.classic_fraction) {
    EnvSample es;
    if (!in_.classic.sample_direction(draw.bits, draw.u1, draw.u2, es)) return false;
    e.d = es.direction;
    const size_t texel = size_t(es.texel - &in_.env.texel(0, 0));
    e.tx = int(texel % size_t(in_.env.width()));
    e.ty = int(texel / size_t(in_.env.width()));
    e.classic_pdf = es.pdf;
    return true;
  }
  float r = std::sqrt(draw.u1), phi = 2 * kPi * draw.u2;
  Frame frame = Frame::from_normal(v.sp.shading_normal);
  e.d = frame.to_world(Vec3(r * std::cos(phi), r * std::sin(phi), std::sqrt(std::max(0.0f, 1 - draw.u1))));
  in_.env.texel_of(e.d, e.tx, e.ty);
  prefetch_line(&in_.env.texel(e.tx, e.ty));
  in_.classic.prefetch_texel_pdf(e.tx, e.ty);
  return true;
}

// The vertex's environment samples: what the grid learns (balance-weighted against the BSDF sample's
// escape, over all of them) and what the cache's records receive (the first only, power-weighted, as
// the render's NEE).
void LearningPath::sample_environment(const LearnVertex& lv, const LightDraw& draw) {
  if (lv.learning) ++out_.counters.vertices;
  light_sample(lv, draw, lv.light_samples, true);
  for (int k = 1; k < lv.light_samples; ++k) light_sample(lv, extra_light_draw(draw, k), lv.light_samples, false);
}

// The k-th extra environment sample's numbers: a counter-based function of the vertex's first draw, so
// the path's own stream (and with it the cache's records) is the same whatever the count.
LightDraw LearningPath::extra_light_draw(const LightDraw& first, int k) {
  LightDraw d;
  const uint64_t key = mix64(first.bits ^ (uint64_t(k) * 0xd1b54a32d192ed03ULL));
  d.bits = mix64(key + 0x9e3779b97f4a7c15ULL);
  const auto unit = [](uint64_t bits) { return float(bits >> 40) * 0x1.0p-24f; };
  d.pick = unit(mix64(key + 2 * 0x9e3779b97f4a7c15ULL));
  d.u1 = unit(mix64(key + 3 * 0x9e3779b97f4a7c15ULL));
  d.u2 = unit(mix64(key + 4 * 0x9e3779b97f4a7c15ULL));
  return d;
}

// One of a vertex's `count` environment samples. With the balance heuristic over count light samples
// and one BSDF sample, each sample adds f cos L / (count p_mix + p_bsdf) to the grid. The first (the one
// that feeds the records) is also the pixel's light sample, power-weighted as the render's NEE; its
// shadow ray starts where the render's does (shadow_ray_origin), so the pixel's estimate is the render's.
void LearningPath::light_sample(const LearnVertex& lv, const LightDraw& draw, int count, bool feeds_records) {
  const PathVertex& v = lv.v;
  EnvDirection e;
  if (!draw_direction(v, draw, e)) return;
  // A tile without sampling weight in the map can never be drawn, and the grid keeps it at 0 (its
  // texels quantised to count 0: light below the SAT's resolution of the map's total). The cosine
  // half may still draw it: its light counts for the records and the pixel.
  const int tile = in_.tiles.tile_of_texel(e.tx, e.ty);
  const bool tile_learns = in_.tiles.sum(tile) > 0;
  const float cos_s = dot(e.d, v.sp.shading_normal);
  double g = 0;
  Vec3 f(0);
  const bool want_cache = feeds_records && records_.count() > 0;
  const bool want_pixel = feeds_records && pixel_samples_light_at(lv.bounce);
  if (lv.learning || want_cache || want_pixel) f = v.bsdf.eval(v.wo, e.d);
  if (lv.learning && tile_learns) g = learn_weight(s_.contribution, 1.0f, arriving_cosine(e.d, v.sp), luminance(f));
  const bool cache_light = want_cache && !is_black(f), pixel_light = want_pixel && !is_black(f);
  if (!(g > 0 || cache_light || pixel_light)) return;
  ++out_.counters.shadow;
  ++out_.counters.rays;
  const Vec3 from = shadow_ray_origin(v.surface, v.sp.position, v.sp.geometric_normal, v.sp.shading_normal, e.d,
                                      in_.scene.ray_offset_near_zero);
  if (in_.scene.occluded(from, e.d, kInf)) return;
  if (e.classic_pdf < 0) e.classic_pdf = in_.classic.texel_pdf(e.tx, e.ty);
  const double p_mix = mixture_pdf(e.classic_pdf, cos_s);
  const Vec3 le_rgb = in_.env.texel(e.tx, e.ty) * in_.env.intensity();  // radiance, as env.eval gives it
  const double le = luminance(in_.env.texel(e.tx, e.ty));               // learning's weights: intensity-free
  if (!(le > 0 && p_mix > 0)) return;
  const float p_bsdf = v.bsdf.pdf(v.wo, e.d);
  if (g > 0) {
    const double p_light = double(count) * p_mix, w = p_light / (p_light + p_bsdf);
    out_.acc.add(size_t(lv.cell), size_t(lv.cell) * in_.tiles.count() + tile,
                 le * g * w / p_light * f_.inv_energy * kLearnFixedPointScale);
  }
  if (cache_light || pixel_light) {
    const float w = power_heuristic(float(p_mix), p_bsdf);
    const Vec3 light = le_rgb * float(w / p_mix);
    if (cache_light) records_.add_scattered(lv.bounce, f * light, light * arriving_cosine(e.d, v.sp));
    if (pixel_light) radiance_ += throughput_ * f * light;
  }
}

// Lamps light the cache's records and the pixel as the render's next-event estimation lights its paths
// (the same sample_lamp; for the records its shadow ray is wanted for their irradiance too). The grid
// learns the environment only, so lamps change nothing but the records and the pixel.
void LearningPath::light_by_lamp(const LearnVertex& lv, uint64_t lamp_bits) {
  const ShadingPoint& sp = lv.v.sp;
  const bool records = records_.count() > 0, pixel = pixel_samples_light_at(lv.bounce);
  const auto counts = [&](Vec3 f, const LampSample& lamp) {
    return !is_black(f) || (records && arriving_cosine(lamp.direction, sp) > 0);
  };
  uint64_t shadow_rays = 0;
  LampSample lamp;
  Vec3 f;
  const bool lit = sample_lamp(in_.scene, lv.v, lamp_bits, counts, shadow_rays, lamp, f);
  out_.counters.shadow += shadow_rays;
  out_.counters.rays += shadow_rays;
  if (!lit) return;
  if (records)
    records_.add_scattered(lv.bounce, f * lamp.irradiance / lamp.pick_probability,
                           lamp.irradiance * (arriving_cosine(lamp.direction, sp) / lamp.pick_probability));
  if (pixel) radiance_ += throughput_ * f * lamp.irradiance / lamp.pick_probability;
}

// The vertex's BSDF sample continues the path (false: the path ends here).
bool LearningPath::scatter(const LearnVertex& lv) {
  const ShadingPoint& sp = lv.v.sp;
  BsdfSample bs;
  float b0 = rng_.next_float(), b1 = rng_.next_float(), b2 = rng_.next_float();
  if (!lv.v.bsdf.sample(lv.v.wo, b0, b1, b2, bs)) return false;
  throughput_ *= bs.weight;
  if (records_.count() > 0)
    records_.scatter(lv.bounce, bs.weight, bs.delta ? 0.0f : arriving_cosine(bs.wi, sp) / bs.pdf);
  if (!is_finite(throughput_) || is_black(throughput_)) return false;
  previous_delta_ = bs.delta;
  previous_rough_ = bounce_is_rough(sp.bsdf, bs.delta, s_.cache);
  previous_bsdf_pdf_ = bs.pdf;
  previous_normal_ = sp.shading_normal;
  previous_cell_ = lv.learning && !bs.delta ? lv.cell : -1;
  previous_light_samples_ = lv.light_samples;
  if (previous_cell_ >= 0)  // bs.weight is f cos / p_bsdf
    previous_weight_ = learn_weight(s_.contribution, bs.pdf, arriving_cosine(bs.wi, sp), luminance(bs.weight));
  if (!roulette(lv.bounce)) return false;
  origin_ = dot(bs.wi, sp.geometric_normal) > 0
                ? lv.above
                : offset_ray_origin(sp.position, -sp.geometric_normal, in_.scene.ray_offset_near_zero);
  direction_ = bs.wi;
  return true;
}

// The render's Russian roulette after the vertex's bounce. With open records, it follows the largest
// of their throughputs too: a record's value is its own throughput / survive, and a survival chance set
// by the camera path's throughput alone (small after a dark first bounce) gave rare records 1000x the
// others (grey_white_room: cells that lit single pixels 1e3x too bright).
bool LearningPath::roulette(int bounce) {
  float survive;
  if (!survives_roulette(bounce + 1, s_.russian_roulette_from, rng_.next_float(),
                         std::max(max_component(throughput_), records_.max_throughput()), survive))
    return false;
  if (survive < 1.0f) {
    throughput_ = throughput_ / survive;
    records_.scale(1.0f / survive);
    previous_weight_ /= survive;  // the escape is seen only by the paths that survive
  }
  return true;
}

}  // namespace

void learn_path(const LearnFrame& frame, uint64_t path_index, const LearnPathOutput& out, float* radiance) {
  LearningPath(frame, path_index, out, radiance).trace();
}

}  // namespace envgrid
