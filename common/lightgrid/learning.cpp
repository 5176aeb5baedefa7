#include "common/lightgrid/learning.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <numeric>
#include <stdexcept>

#include "common/lightcache/path_records.h"
#include "common/render/path_tracer.h"
#include "common/render/renderer.h"
#include "common/sampling/rng.h"
#include "common/util/parallel.h"
#include "common/util/prefetch.h"

namespace envgrid {

const char* contribution_name(LearnContribution c) {
  switch (c) {
    case LearnContribution::radiance: return "radiance";
    case LearnContribution::cosine: return "cosine";
    default: return "bsdf";
  }
}

LearnContribution parse_contribution(const std::string& name) {
  if (name == "radiance") return LearnContribution::radiance;
  if (name == "cosine") return LearnContribution::cosine;
  if (name == "bsdf") return LearnContribution::bsdf;
  throw std::invalid_argument("learning contribution '" + name + "' is not one of radiance, cosine, bsdf");
}

namespace {

constexpr uint64_t kLearnSalt = 0x4c6561726e47726bULL;  // keeps learning paths apart from render paths

struct Accumulator {
  uint64_t* values = nullptr;  // cells x tiles fixed point
  uint64_t* hits = nullptr;    // per cell: learning samples that added something (unoccluded, lit)
  uint64_t* odd = nullptr;     // the odd rounds' values too (nullptr: not an odd round, or not tracked)
  uint64_t cap = 0;
  std::atomic<uint64_t> saturated{0};
  void add(size_t cell, size_t index, double value_fixed) {
    uint64_t v;
    if (value_fixed >= double(cap)) {
      v = cap;
      saturated.fetch_add(1, std::memory_order_relaxed);
    } else {
      v = uint64_t(value_fixed);
    }
    if (v) {
      std::atomic_ref<uint64_t>(values[index]).fetch_add(v, std::memory_order_relaxed);
      std::atomic_ref<uint64_t>(hits[cell]).fetch_add(1, std::memory_order_relaxed);
      if (odd) std::atomic_ref<uint64_t>(odd[index]).fetch_add(v, std::memory_order_relaxed);
    }
  }
};

struct PathCounters {
  uint64_t vertices = 0, shadow = 0, rays = 0;
};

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

// A learning vertex's BSDF sample that escaped to the sky in `direction`: a second sample of the tile
// integral its light sample estimates, both weighted by the balance heuristic (p_mix: the light
// sample's pdf of this direction) so that together they count it once. Indoors it is what reaches the
// windows' tiles most often (the light sample's classic half aims at a sun the vertex rarely sees).
void learn_escape(const EnvironmentMap& env, const EnvTiles& tiles, int cell, double weight, float bsdf_pdf,
                  double p_mix, Vec3 direction, double inv_energy, Accumulator& acc) {
  int tx, ty;
  env.texel_of(direction, tx, ty);
  const int tile = tiles.tile_of_texel(tx, ty);
  const double le = luminance(env.texel(tx, ty));
  if (tiles.sum(tile) > 0 && le > 0 && bsdf_pdf > 0)
    acc.add(size_t(cell), size_t(cell) * tiles.count() + tile,
            le * weight * (bsdf_pdf / (bsdf_pdf + p_mix)) * inv_energy * kLearnFixedPointScale);
}

// What one thread of the prepass writes to the light cache (nullptr when gi = brute).
struct CacheOutput {
  const CacheGeometry* geometry;
  const CacheFixedPoint* fixed;
  CacheRecordMap* map;
};

// The pixel of learning path i is (i mod pixels) x stride mod pixels, the stride coprime to the pixel
// count and near pixels / golden ratio: consecutive paths spread over the whole image, so every round,
// and any budget below one path per pixel, samples the whole frame. In pixel order a round of a small
// budget was a band of rows: rounds compared bands, and a stop after two left the rest unlearned.
uint64_t learning_pixel_stride(uint64_t pixels) {
  uint64_t stride = std::max<uint64_t>(1, uint64_t(double(pixels) * 0.6180339887498949));
  while (std::gcd(stride, pixels) != 1) ++stride;
  return stride;
}

void learn_path(const Scene& scene, const Camera& camera, int width, int height, const EnvironmentMap& env,
                const ClassicEnvSampler& classic, const EnvTiles& tiles, const CellMapper& cells,
                const LearnSettings& s, double inv_energy, uint64_t pixel_stride, uint64_t path_index, Accumulator& acc,
                PathCounters& pc, const CacheOutput* cache) {
  constexpr float kInf = std::numeric_limits<float>::infinity();
  const uint64_t pixels = uint64_t(width) * uint64_t(height);
  const uint64_t pixel = uint64_t((static_cast<unsigned __int128>(path_index % pixels) * pixel_stride) % pixels);
  PixelRng rng(s.seed ^ kLearnSalt, uint32_t(pixel % width), uint32_t(pixel / width), uint32_t(path_index / pixels));
  Vec3 origin, direction;
  float jx = rng.next_float(), jy = rng.next_float();
  camera_ray(camera, width, height, float(pixel % width) + jx, float(pixel / width) + jy, origin, direction);
  Vec3 throughput(1);
  const int tile_count = tiles.count();
  // Learning uses vertices 0..max_depth. The cache's records at vertices 0..2 each see max_depth bounces
  // (path_records.h), so with the cache the path scatters twice more and finds light once more.
  const bool caching = cache != nullptr && s.max_depth >= 1;
  const int last_scatter = caching ? s.max_depth + kCachedPathVertices - 2 : s.max_depth;
  const int last_hit = caching ? last_scatter + 1 : last_scatter;
  PathRecords records(s.max_depth);
  // The MIS weight of an environment hit needs the previous vertex's BSDF pdf and its NEE mixture pdf.
  bool previous_delta = true;
  float previous_bsdf_pdf = 0;
  Vec3 previous_normal;
  // What the grid learns from the previous vertex's BSDF sample if it escapes: its cell (-1: that vertex
  // does not learn) and the sample's learn_weight.
  int previous_cell = -1;
  double previous_weight = 0;
  auto mixture_pdf = [&](Vec3 d, Vec3 normal) {
    return s.classic_fraction * double(classic.pdf_direction(d)) +
           (1 - s.classic_fraction) * std::max(0.0, double(dot(d, normal))) * kInvPi;
  };
  for (int bounce = 0; bounce <= last_hit; ++bounce) {
    RayHit hit;
    ++pc.rays;
    if (!scene.intersect(origin, direction, kInf, hit)) {
      if (previous_cell >= 0 && !previous_delta)
        learn_escape(env, tiles, previous_cell, previous_weight, previous_bsdf_pdf,
                     mixture_pdf(direction, previous_normal), direction, inv_energy, acc);
      if (records.count() > 0) {
        const float w =
            previous_delta ? 1.0f : power_heuristic(previous_bsdf_pdf, float(mixture_pdf(direction, previous_normal)));
        records.add_found(bounce, env.eval(direction) * w);
      }
      break;
    }
    const SurfaceHit surface = scene.surface(hit, direction);
    ShadingPoint sp = shade(scene, surface, direction);
    if (records.count() > 0 && !is_black(sp.emission)) records.add_found(bounce, sp.emission);
    if (bounce > last_scatter) break;
    const Vec3 wo = -direction;
    Bsdf bsdf(sp.bsdf, sp.shading_normal, sp.geometric_normal, sp.front_face);
    const Vec3 above = offset_ray_origin(sp.position, sp.geometric_normal, scene.ray_offset_near_zero);
    uint64_t bits = rng.next_u64();
    float pick = rng.next_float(), u1 = rng.next_float(), u2 = rng.next_float();
    const bool learning = bounce <= s.max_depth;
    if (caching && bounce < kCachedPathVertices && is_cacheable(sp.bsdf, s.cache)) {
      uint64_t probes = 0;
      records.open(cache->geometry->key_with_side(scene, sp.position, sp.geometric_normal, &probes), bounce);
      pc.shadow += probes;
      pc.rays += probes;
    }
    const int cell = learning ? cells.cell_of(sp.position) : -1;
    if (bsdf.has_non_delta()) {
      if (learning) ++pc.vertices;
      // One sample from the mixture of the classic sampler and a cosine lobe around the shading normal.
      // Its texel's radiance and classic pdf (two cache misses in the map's arrays) are read only once
      // its shadow ray has escaped, which indoors it mostly does not; until then they load into cache.
      Vec3 d;
      bool have = false;
      int tx = 0, ty = 0;
      float classic_pdf = -1;  // known for a classic sample (its draw's own pdf, bit for bit pdf_direction's)
      if (pick < s.classic_fraction) {
        EnvSample es;
        if (classic.sample_direction(bits, u1, u2, es)) {
          d = es.direction;
          const size_t texel = size_t(es.texel - &env.texel(0, 0));
          tx = int(texel % size_t(env.width()));
          ty = int(texel / size_t(env.width()));
          classic_pdf = es.pdf;
          have = true;
        }
      } else {
        float r = std::sqrt(u1), phi = 2 * kPi * u2;
        Frame f = Frame::from_normal(sp.shading_normal);
        d = f.to_world(Vec3(r * std::cos(phi), r * std::sin(phi), std::sqrt(std::max(0.0f, 1 - u1))));
        env.texel_of(d, tx, ty);
        prefetch_line(&env.texel(tx, ty));
        classic.prefetch_texel_pdf(tx, ty);
        have = true;
      }
      // A tile without sampling weight in the map can never be drawn, and the grid keeps it at 0 (its
      // texels quantised to count 0: light below the SAT's resolution of the map's total).
      const int tile = have ? tiles.tile_of_texel(tx, ty) : 0;
      if (have && tiles.sum(tile) > 0) {
        const float cos_s = dot(d, sp.shading_normal);
        double g = 0;
        Vec3 f(0);
        const bool want_cache = records.count() > 0;
        if (learning || want_cache) f = bsdf.eval(wo, d);
        if (learning) g = learn_weight(s.contribution, 1.0f, arriving_cosine(d, sp), luminance(f));
        const bool cache_light = want_cache && !is_black(f);
        if (g > 0 || cache_light) {
          ++pc.shadow;
          ++pc.rays;
          if (!scene.occluded(above, d, kInf)) {
            if (classic_pdf < 0) classic_pdf = classic.texel_pdf(tx, ty);
            // mixture_pdf(d, shading normal), with the classic pdf already at hand.
            const double p_mix = s.classic_fraction * double(classic_pdf) +
                                 (1 - s.classic_fraction) * std::max(0.0, double(cos_s)) * kInvPi;
            const Vec3 le_rgb = env.texel(tx, ty) * env.intensity();  // radiance, as env.eval gives it
            const double le = luminance(env.texel(tx, ty));           // learning's weights: intensity-free
            if (le > 0 && p_mix > 0) {
              if (g > 0) {
                // Balance heuristic against the BSDF sample, which learns from its escapes too.
                const double p_bsdf = bsdf.pdf(wo, d), w = p_mix / (p_mix + p_bsdf);
                acc.add(size_t(cell), size_t(cell) * tile_count + tile,
                        le * g * w / p_mix * inv_energy * kLearnFixedPointScale);
              }
              if (cache_light) {
                const float w = power_heuristic(float(p_mix), bsdf.pdf(wo, d));
                records.add_scattered(bounce, f * le_rgb * float(w / p_mix),
                                      le_rgb * float(arriving_cosine(d, sp) * w / p_mix));
              }
            }
          }
        }
      }
    }
    // Lamps (KHR_lights_punctual) light the cache's records as the render's next-event estimation lights
    // its paths: one lamp by power, a delta light (no MIS), its shadow ray from the same origin. The grid
    // learns the environment only, so lamps change nothing but the records. Their bits are drawn only in
    // scenes with lamps: a scene without keeps its blob bit for bit.
    const uint64_t lamp_bits = scene.lamps.empty() ? 0 : rng.next_u64();
    if (!scene.lamps.empty() && records.count() > 0 && bsdf.has_non_delta()) {
      LampSample lamp;
      if (scene.lamps.sample(sp.position, lamp_bits, lamp)) {
        const Vec3 f = bsdf.eval(wo, lamp.direction);
        const float cosine = arriving_cosine(lamp.direction, sp);
        if (!is_black(f) || cosine > 0) {
          ++pc.shadow;
          ++pc.rays;
          if (lamp_unoccluded(scene, surface, sp, lamp))
            records.add_scattered(bounce, f * lamp.irradiance / lamp.pick_probability,
                                  lamp.irradiance * (cosine / lamp.pick_probability));
        }
      }
    }
    BsdfSample bs;
    float b0 = rng.next_float(), b1 = rng.next_float(), b2 = rng.next_float();
    if (!bsdf.sample(wo, b0, b1, b2, bs)) break;
    throughput *= bs.weight;
    if (records.count() > 0) records.scatter(bounce, bs.weight, bs.delta ? 0.0f : arriving_cosine(bs.wi, sp) / bs.pdf);
    if (!is_finite(throughput) || is_black(throughput)) break;
    previous_delta = bs.delta;
    previous_bsdf_pdf = bs.pdf;
    previous_normal = sp.shading_normal;
    previous_cell = learning && !bs.delta ? cell : -1;
    if (previous_cell >= 0)  // bs.weight is f cos / p_bsdf
      previous_weight = learn_weight(s.contribution, bs.pdf, arriving_cosine(bs.wi, sp), luminance(bs.weight));
    float rr = rng.next_float();
    if (bounce + 1 > 3) {
      // With open records, roulette follows the largest of their throughputs too: a record's value is
      // its own throughput / survive, and a survival chance set by the camera path's throughput alone
      // (small after a dark first bounce) gave rare records 1000x the others (grey_white_room: cells
      // that lit single pixels 1e3x too bright).
      float survive = std::min(1.0f, std::max(max_component(throughput), records.max_throughput()));
      if (rr >= survive) break;
      throughput = throughput / survive;
      records.scale(1.0f / survive);
      previous_weight /= survive;  // the escape is seen only by the paths that survive
    }
    origin = dot(bs.wi, sp.geometric_normal) > 0
                 ? above
                 : offset_ray_origin(sp.position, -sp.geometric_normal, scene.ray_offset_near_zero);
    direction = bs.wi;
  }
  if (caching) records.flush(*cache->map, *cache->fixed);
}

}  // namespace

namespace {

// One cell's pooled values (out: tiles values): its own plus w_c times each of its 8 neighbours', w_c as
// pool_neighbour_cells documents; a cell with nothing of its own gets nothing added. value(i) reads the
// weight at index i (cell x tiles + tile) of whatever sums are pooled.
template <class ValueAt>
void pool_cell(const ValueAt& value, const std::vector<uint64_t>& hits, GridSize grid, size_t T, int gx, int gy,
               double weight, double full_below_hits, double* out) {
  const size_t cell = size_t(gy) * grid.x + gx;
  double own = 0;
  for (size_t t = 0; t < T; ++t) {
    out[t] = double(value(cell * T + t));
    own += out[t];
  }
  if (!(own > 0) || weight <= 0) return;
  // A cell that learned from many samples needs its neighbours less (and is blurred less).
  const double w = weight * std::min(1.0, full_below_hits / std::max(1.0, double(hits[cell])));
  for (int dy = -1; dy <= 1; ++dy)
    for (int dx = -1; dx <= 1; ++dx) {
      const int ny = gy + dy, nx = (gx + dx + grid.x) % grid.x;
      if ((dx == 0 && dy == 0) || ny < 0 || ny >= grid.y || (nx == gx && dy == 0)) continue;
      const size_t in = (size_t(ny) * grid.x + nx) * T;
      for (size_t t = 0; t < T; ++t) out[t] += w * double(value(in + t));
    }
}

}  // namespace

std::vector<double> pool_neighbour_cells(const std::vector<double>& weights, const std::vector<uint64_t>& hits,
                                         GridSize grid, int tiles, double weight, double full_below_hits) {
  std::vector<double> out(weights.size());
  const size_t T = size_t(tiles);
  const auto value = [&](size_t i) { return weights[i]; };
  for (int gy = 0; gy < grid.y; ++gy)
    for (int gx = 0; gx < grid.x; ++gx)
      pool_cell(value, hits, grid, T, gx, gy, weight, full_below_hits, &out[(size_t(gy) * grid.x + gx) * T]);
  return out;
}

namespace {

// The tiles where each cell's learned sums are non-zero, ascending. Learning adds to a cell's hits with
// every value it adds (and a part's parser refuses values without hits), so a cell without hits has
// none: pooling and the stopping rule visit only these, a few per cell indoors, instead of every one of
// the grid's 2.5 million mostly empty sums in every round.
struct CellSupport {
  std::vector<size_t> begin;    // cells + 1 offsets into tiles
  std::vector<uint32_t> tiles;  // each cell's non-zero tiles
};

CellSupport support_of(const ZeroedArray<uint64_t>& values, const std::vector<uint64_t>& hits, size_t T) {
  CellSupport s;
  s.begin.assign(hits.size() + 1, 0);
  for (size_t c = 0; c < hits.size(); ++c) {
    if (hits[c] != 0) {
      const uint64_t* v = &values[c * T];
      for (size_t t = 0; t < T; ++t)
        if (v[t] != 0) s.tiles.push_back(uint32_t(t));
    }
    s.begin[c + 1] = s.tiles.size();
  }
  return s;
}

// pool_cell for learning's sums, visiting only the tiles of CellSupport. row() holds T values, zero
// where touched() does not list a tile; the additions are pool_cell's in the same order, less those of
// zero, so every value is the same bits.
class SparsePooledRow {
 public:
  explicit SparsePooledRow(size_t tiles) : row_(tiles, 0.0), mask_((tiles + 63) / 64, 0) {}

  template <class ValueAt>
  void pool(const ValueAt& value, const std::vector<uint64_t>& hits, const CellSupport& support, GridSize grid,
            size_t T, int gx, int gy, double weight, double full_below_hits) {
    clear();
    const size_t cell = size_t(gy) * grid.x + gx;
    double own = 0;
    for (size_t i = support.begin[cell]; i < support.begin[cell + 1]; ++i) {
      const uint32_t t = support.tiles[i];
      row_[t] = double(value(cell * T + t));
      own += row_[t];
      mark(t);
    }
    if (own > 0 && weight > 0) {
      const double w = weight * std::min(1.0, full_below_hits / std::max(1.0, double(hits[cell])));
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int ny = gy + dy, nx = (gx + dx + grid.x) % grid.x;
          if ((dx == 0 && dy == 0) || ny < 0 || ny >= grid.y || (nx == gx && dy == 0)) continue;
          const size_t neighbour = size_t(ny) * grid.x + nx;
          for (size_t i = support.begin[neighbour]; i < support.begin[neighbour + 1]; ++i) {
            const uint32_t t = support.tiles[i];
            row_[t] += w * double(value(neighbour * T + t));
            mark(t);
          }
        }
    }
    for (size_t k = 0; k < mask_.size(); ++k) {
      for (uint64_t bits = mask_[k]; bits != 0; bits &= bits - 1)
        touched_.push_back(uint32_t(k * 64 + size_t(__builtin_ctzll(bits))));
      mask_[k] = 0;
    }
  }
  const double* row() const { return row_.data(); }
  const std::vector<uint32_t>& touched() const { return touched_; }

 private:
  void clear() {
    for (uint32_t t : touched_) row_[t] = 0;
    touched_.clear();
  }
  void mark(uint32_t t) { mask_[t >> 6] |= uint64_t(1) << (t & 63); }
  std::vector<double> row_;
  std::vector<uint64_t> mask_;
  std::vector<uint32_t> touched_;
};

}  // namespace

namespace {

void check_settings(const LearnSettings& s, int tile_count) {
  if (s.grid.x <= 0 || s.grid.y <= 0 || s.grid.x > 4096 || s.grid.y > 4096)
    throw std::invalid_argument("grid: " + std::to_string(s.grid.x) + "x" + std::to_string(s.grid.y) +
                                " is out of range");
  if (tile_count <= 0 || size_t(s.grid.cells()) * size_t(tile_count) > (size_t(1) << 28))
    throw std::invalid_argument("grid x tiles: too many cells x tiles (" + std::to_string(s.grid.cells()) + " x " +
                                std::to_string(tile_count) + ")");
  if (!(s.classic_fraction >= 0 && s.classic_fraction <= 1))
    throw std::invalid_argument("learning classic fraction (--learn-classic-fraction) must be in [0, 1], got " +
                                std::to_string(s.classic_fraction));
  if (!(s.neighbour_weight >= 0 && s.neighbour_weight <= 1))
    throw std::invalid_argument("neighbour weight must be in [0, 1], got " + std::to_string(s.neighbour_weight));
  if (s.gi == GiMode::lightcache && !(s.cache.sample_size > 0 && s.cache.sample_size <= 1))
    throw std::invalid_argument("light-cache sample size (--lc-sample-size) must be in (0, 1], got " +
                                std::to_string(s.cache.sample_size));
  if (!(s.stop_change >= 0 && s.stop_change <= 1))
    throw std::invalid_argument("learning stop change (--learn-stop) must be in [0, 1], got " +
                                std::to_string(s.stop_change));
  if (!(s.classic_below_gain >= 0 && s.classic_below_gain <= 100))
    throw std::invalid_argument("classic-cell gain (--classic-below-gain) must be in [0, 100], got " +
                                std::to_string(s.classic_below_gain));
  if (!(s.defensive_mix >= 0 && s.defensive_mix <= 1))
    throw std::invalid_argument("defensive mix (--learn-mix) must be in [0, 1], got " +
                                std::to_string(s.defensive_mix));
}

}  // namespace

void LearnPartial::add(const LearnPartial& o) {
  if (o.values.size() != values.size() || o.hits.size() != hits.size())
    throw std::invalid_argument("learning parts of different grid or tile counts cannot be added");
  // Exact: every part's values were capped against the whole learning run, so no sum can wrap.
  // Cells without hits have no values: their rows stay unread (and their pages unmapped).
  const size_t T = hits.empty() ? 0 : values.size() / hits.size();
  for (size_t c = 0; c < hits.size(); ++c)
    if (o.hits[c] != 0)
      for (size_t i = c * T; i < (c + 1) * T; ++i) values[i] += o.values[i];
  for (size_t i = 0; i < hits.size(); ++i) hits[i] += o.hits[i];
  vertices += o.vertices;
  shadow_rays += o.shadow_rays;
  rays += o.rays;
  saturated += o.saturated;
  seconds += o.seconds;
  cache.add(o.cache);
}

namespace {

// Adds the paths [path_begin, path_end) to `into` in place (sums, counters, light-cache records, time),
// and their values to odd_values too when it is not null; into.path_end is the caller's.
void learn_into(LearnPartial& into, uint64_t* odd_values, const Scene& scene, const Camera& camera, int width,
                int height, const EnvironmentMap& env, const ClassicEnvSampler& classic, const EnvTiles& tiles,
                const LearnSettings& s, uint64_t path_begin, uint64_t path_end, int threads,
                const std::function<void(size_t, size_t)>& progress) {
  auto start = std::chrono::steady_clock::now();
  const CellMapper mapper(camera, s.grid);
  // Luminance integral of the map: contributions are stored relative to it.
  const double energy = env.luminance_integral();
  Accumulator acc;
  acc.values = into.values.data();
  acc.hits = into.hits.data();
  acc.odd = odd_values;
  // The cap depends on the whole run's paths, not this part's, so that parts add up without overflow.
  // Two samples a vertex at most: its light sample and its BSDF sample's escape.
  const double max_samples = std::max(1.0, 2.0 * double(s.paths) * double(s.max_depth + 1));
  acc.cap = uint64_t(std::min(18446744073709551615.0 / max_samples, 9.0e18));
  const double inv_energy = energy > 0 ? 1.0 / energy : 0.0;
  const uint64_t pixel_stride = learning_pixel_stride(uint64_t(width) * uint64_t(height));

  threads = resolve_threads(threads);
  constexpr uint64_t kChunk = 2048;
  const uint64_t count = path_end - path_begin, chunks = (count + kChunk - 1) / kChunk;
  std::vector<PathCounters> per_thread(static_cast<size_t>(threads));
  // The light cache: one record map per thread, merged by integer sums (any thread count, same bits).
  const bool caching = s.gi == GiMode::lightcache;
  const CacheGeometry geometry = caching ? cache_geometry(scene, camera, width, height, s) : CacheGeometry();
  const CacheFixedPoint fixed = caching ? cache_fixed_point(scene, env, s) : CacheFixedPoint();
  std::vector<CacheRecordMap> maps(caching ? size_t(threads) : 0);
  std::vector<CacheOutput> outputs;
  for (auto& m : maps) outputs.push_back({&geometry, &fixed, &m});
  parallel_for(
      size_t(chunks), threads,
      [&](size_t c, int thread) {
        const uint64_t end = std::min(path_end, path_begin + (c + 1) * kChunk);
        const CacheOutput* out = caching ? &outputs[size_t(thread)] : nullptr;
        for (uint64_t p = path_begin + c * kChunk; p < end; ++p)
          learn_path(scene, camera, width, height, env, classic, tiles, mapper, s, inv_energy, pixel_stride, p, acc,
                     per_thread[size_t(thread)], out);
      },
      progress);
  for (const auto& m : per_thread) {
    into.vertices += m.vertices;
    into.shadow_rays += m.shadow;
    into.rays += m.rays;
  }
  into.saturated += acc.saturated.load();
  if (caching) {
    LightCacheSums sums;
    for (auto& m : maps) m.drain_into(sums);
    into.cache.add(sums);
  }
  into.seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

}  // namespace

LearnPartial learn_partial(const Scene& scene, const Camera& camera, int width, int height, const EnvironmentMap& env,
                           const ClassicEnvSampler& classic, const EnvTiles& tiles, const LearnSettings& s,
                           uint64_t path_begin, uint64_t path_end, int threads,
                           const std::function<void(size_t, size_t)>& progress) {
  check_settings(s, tiles.count());
  if (path_begin > path_end || path_end > s.paths)
    throw std::invalid_argument("learning paths [" + std::to_string(path_begin) + ", " + std::to_string(path_end) +
                                ") are not inside the " + std::to_string(s.paths) + " paths of the frame");
  LearnPartial out;
  out.path_begin = path_begin;
  out.path_end = path_end;
  out.values = ZeroedArray<uint64_t>(size_t(s.grid.cells()) * size_t(tiles.count()));
  out.hits.assign(size_t(s.grid.cells()), 0);
  learn_into(out, nullptr, scene, camera, width, height, env, classic, tiles, s, path_begin, path_end, threads,
             progress);
  return out;
}

bool learning_may_stop_early(const LearnSettings& s) { return s.gi == GiMode::brute && s.stop_change > 0; }

double learned_change(const LearnPartial& all, LearnedDistributions& previous, const LearnSettings& s, int tiles) {
  const size_t cells = size_t(s.grid.cells()), T = size_t(tiles);
  const bool first = previous.row_of_cell.size() != cells;
  if (first) {
    previous.row_of_cell.assign(cells, -1);
    previous.rows.clear();
  }
  const CellSupport support = support_of(all.values, all.hits, T);
  SparsePooledRow pooled(T);
  double weighted = 0, weight = 0;
  for (int gy = 0; gy < s.grid.y; ++gy)
    for (int gx = 0; gx < s.grid.x; ++gx) {
      const size_t cell = size_t(gy) * s.grid.x + gx;
      if (all.hits[cell] == 0) continue;  // cells that learned nothing stay 0 (pooling adds only to learned cells)
      pooled.pool([&](size_t i) { return all.values[i]; }, all.hits, support, s.grid, T, gx, gy, s.neighbour_weight,
                  s.pool_full_below_hits);
      const double* row = pooled.row();
      double sum = 0;
      for (uint32_t t : pooled.touched()) sum += row[t];
      int32_t& r = previous.row_of_cell[cell];
      if (r < 0) {
        r = int32_t(previous.rows.size() / T);
        previous.rows.resize(previous.rows.size() + T, 0.0);
      }
      // A pooled row's non-zero tiles only grow from round to round (sums and weights are positive), so
      // the tiles it touches now hold every difference from the previous round's distribution.
      double* before = &previous.rows[size_t(r) * T];
      double tv = 0;
      for (uint32_t t : pooled.touched()) {
        const double p = sum > 0 ? row[t] / sum : 0.0;
        tv += std::fabs(p - before[t]);
        before[t] = p;
      }
      weighted += double(all.hits[cell]) * 0.5 * (first ? 2.0 : tv);
      weight += double(all.hits[cell]);
    }
  return weight > 0 ? weighted / weight : 1.0;  // nothing learned yet: no sign of convergence
}

LearnRounds::LearnRounds(const LearnSettings& s, int tile_count) : settings_(s), tiles_(tile_count) {
  check_settings(s, tile_count);
  const size_t cells = size_t(s.grid.cells()), T = size_t(tile_count);
  all_.values = ZeroedArray<uint64_t>(cells * T);
  all_.hits.assign(cells, 0);
  odd_ = ZeroedArray<uint64_t>(cells * T);
  done_ = s.paths == 0;
}

bool LearnRounds::add_round(const LearnPartial& round) {
  if (done_) throw std::logic_error("learning rounds: a round after learning stopped");
  const uint64_t begin = learn_round_begin(settings_.paths, rounds_),
                 end = learn_round_begin(settings_.paths, rounds_ + 1);
  if (round.path_begin != begin || round.path_end != end)
    throw std::invalid_argument("learning round " + std::to_string(rounds_) + " covers paths [" +
                                std::to_string(round.path_begin) + ", " + std::to_string(round.path_end) + "), not [" +
                                std::to_string(begin) + ", " + std::to_string(end) + ")");
  all_.add(round);
  if (rounds_ % 2 == 1)
    for (size_t c = 0; c < round.hits.size(); ++c)
      if (round.hits[c] != 0)
        for (size_t i = c * size_t(tiles_); i < (c + 1) * size_t(tiles_); ++i) odd_[i] += round.values[i];
  return close_round(end);
}

bool LearnRounds::learn_round(const Scene& scene, const Camera& camera, int width, int height,
                              const EnvironmentMap& env, const ClassicEnvSampler& classic, const EnvTiles& tiles,
                              int threads, const std::function<void(size_t, size_t)>& progress) {
  if (done_) throw std::logic_error("learning rounds: a round after learning stopped");
  const uint64_t begin = learn_round_begin(settings_.paths, rounds_),
                 end = learn_round_begin(settings_.paths, rounds_ + 1);
  learn_into(all_, rounds_ % 2 == 1 ? odd_.data() : nullptr, scene, camera, width, height, env, classic, tiles,
             settings_, begin, end, threads, progress);
  return close_round(end);
}

bool LearnRounds::close_round(uint64_t end) {
  all_.path_begin = 0;
  all_.path_end = end;
  ++rounds_;
  const double change = learned_change(all_, previous_, settings_, tiles_);
  const bool budget_spent = end >= settings_.paths;
  const bool converged =
      learning_may_stop_early(settings_) && rounds_ >= kLearnMinRounds && change < settings_.stop_change;
  done_ = budget_spent || converged;
  if (done_) previous_ = {};
  return done_;
}

bool cell_gains_too_little(const double* a, const double* b, const double* classic, int tiles,
                           double classic_below_gain) {
  if (!(classic_below_gain > 0)) return false;
  const size_t T = size_t(tiles);
  double sum_a = 0, sum_b = 0;
  for (size_t t = 0; t < T; ++t) {
    sum_a += a[t];
    sum_b += b[t];
  }
  if (!(sum_a > 0 && sum_b > 0)) return false;  // one half saw nothing: no estimate, keep what was learned
  // The second moment of the cell's tile-level integrand f (normalised) under the classic distribution,
  // sum f^2 / c, estimated without bias by the product of independent halves: 1 when f is the classic
  // distribution, and the most any tile distribution can gain over classic (a perfect one has 1).
  double m_classic = 0;
  for (size_t t = 0; t < T; ++t)
    if (classic[t] > 0) m_classic += (a[t] / sum_a) * (b[t] / sum_b) / classic[t];
  return m_classic < classic_below_gain;
}

std::vector<uint8_t> choose_classic_cells(const std::vector<double>& even, const std::vector<double>& odd,
                                          const std::vector<double>& classic, int cells, int tiles,
                                          double classic_below_gain) {
  std::vector<uint8_t> out(size_t(cells), 0);
  for (size_t c = 0; c < size_t(cells); ++c)
    out[c] = cell_gains_too_little(&even[c * size_t(tiles)], &odd[c * size_t(tiles)], classic.data(), tiles,
                                   classic_below_gain);
  return out;
}

LightGrid finish_learning(const LearnPartial& all, const ZeroedArray<uint64_t>& odd, const EnvTiles& tiles,
                          const LearnSettings& s, LearnStats* stats) {
  auto start = std::chrono::steady_clock::now();
  check_settings(s, tiles.count());
  const size_t cells = size_t(s.grid.cells()), T = size_t(tiles.count());
  if (all.values.size() != cells * T || all.hits.size() != cells || (!odd.empty() && odd.size() != cells * T))
    throw std::invalid_argument("learned sums do not match the grid and tile counts");
  int rounds = 0;
  while (rounds < kLearnRounds && learn_round_begin(s.paths, rounds) < all.path_end) ++rounds;
  if (all.path_begin != 0 || all.path_end == 0 || learn_round_begin(s.paths, rounds) != all.path_end)
    throw std::invalid_argument("learned sums cover paths [" + std::to_string(all.path_begin) + ", " +
                                std::to_string(all.path_end) + "), not whole rounds of the frame's " +
                                std::to_string(s.paths));
  // The learned cells' pooled rows (the others learned nothing: classic_empty), and from the halves
  // (even rounds = all - odd; pooling is linear, so each half pooled with the same weights) each learned
  // cell's choice of classic.
  const CellSupport support = support_of(all.values, all.hits, T);
  std::vector<int32_t> row_of_cell(cells, -1);
  std::vector<double> rows;
  std::vector<double> fallback(T);
  for (size_t t = 0; t < T; ++t) fallback[t] = double(tiles.sum(int(t)));
  double fallback_sum = 0;
  for (double f : fallback) fallback_sum += f;
  std::vector<double> classic(T, 0.0);
  for (size_t t = 0; t < T; ++t) classic[t] = fallback_sum > 0 ? fallback[t] / fallback_sum : 0;
  const bool choose_classic = !odd.empty() && s.classic_below_gain > 0;
  std::vector<uint8_t> classic_chosen(choose_classic ? cells : 0, 0);
  SparsePooledRow pooled(T), even_row(T), odd_row(T);
  const auto all_at = [&](size_t i) { return all.values[i]; };
  const auto even_at = [&](size_t i) { return all.values[i] - odd[i]; };
  const auto odd_at = [&](size_t i) { return odd[i]; };
  for (int gy = 0; gy < s.grid.y; ++gy)
    for (int gx = 0; gx < s.grid.x; ++gx) {
      const size_t cell = size_t(gy) * s.grid.x + gx;
      if (all.hits[cell] == 0) continue;
      pooled.pool(all_at, all.hits, support, s.grid, T, gx, gy, s.neighbour_weight, s.pool_full_below_hits);
      row_of_cell[cell] = int32_t(rows.size() / T);
      rows.resize(rows.size() + T, 0.0);
      double* row = &rows[size_t(row_of_cell[cell]) * T];
      for (uint32_t t : pooled.touched()) row[t] = pooled.row()[t];
      if (!choose_classic) continue;
      even_row.pool(even_at, all.hits, support, s.grid, T, gx, gy, s.neighbour_weight, s.pool_full_below_hits);
      odd_row.pool(odd_at, all.hits, support, s.grid, T, gx, gy, s.neighbour_weight, s.pool_full_below_hits);
      classic_chosen[cell] =
          cell_gains_too_little(even_row.row(), odd_row.row(), classic.data(), int(T), s.classic_below_gain);
    }
  LightGrid grid =
      LightGrid::from_weight_rows(s.grid, int(T), row_of_cell, rows, fallback, s.defensive_mix, classic_chosen);
  if (stats) {
    stats->seconds = all.seconds + std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    stats->vertices = all.vertices;
    stats->shadow_rays = all.shadow_rays;
    stats->rays = all.rays;
    stats->saturated = all.saturated;
    stats->rounds = rounds;
    stats->learned_cells = stats->classic_cells = 0;
    for (uint8_t m : grid.modes()) {
      stats->learned_cells += m != uint8_t(CellMode::classic_empty);
      stats->classic_cells += m == uint8_t(CellMode::classic_chosen);
    }
    std::vector<uint64_t> h;
    for (uint64_t x : all.hits)
      if (x) h.push_back(x);
    std::sort(h.begin(), h.end());
    stats->median_hits = h.empty() ? 0 : h[h.size() / 2];
  }
  return grid;
}

LearnRounds learn_in_rounds(const Scene& scene, const Camera& camera, int width, int height, const EnvironmentMap& env,
                            const ClassicEnvSampler& classic, const EnvTiles& tiles, const LearnSettings& s,
                            int threads, const std::function<void(size_t, size_t)>& progress) {
  LearnRounds rounds(s, tiles.count());
  // Progress counts paths of the whole budget; a stop early jumps to the end.
  const uint64_t budget = std::max<uint64_t>(1, s.paths);
  while (!rounds.done()) {
    const int r = rounds.rounds();
    const uint64_t begin = learn_round_begin(s.paths, r), end = learn_round_begin(s.paths, r + 1);
    std::function<void(size_t, size_t)> round_progress;
    if (progress)
      round_progress = [&](size_t done, size_t total) {
        const double f = total ? double(done) / double(total) : 1.0;
        progress(size_t(double(begin) + f * double(end - begin)), size_t(budget));
      };
    rounds.learn_round(scene, camera, width, height, env, classic, tiles, threads, round_progress);
  }
  if (progress) progress(size_t(budget), size_t(budget));
  return rounds;
}

CacheGeometry cache_geometry(const Scene& scene, const Camera& camera, int width, int height, const LearnSettings& s) {
  return CacheGeometry(camera, width, height, s.cache.sample_size, scene.bounds, s.cache.separate);
}

CacheFixedPoint cache_fixed_point(const Scene& scene, const EnvironmentMap& env, const LearnSettings& s) {
  // The frame's light scale: what the map can deliver (intensity applied) plus pi x the brightest
  // emitter's luminance.
  const double energy = env.luminance_integral() * double(env.intensity());
  double emitter = 0;
  for (const Material& m : scene.materials)
    emitter = std::max(emitter, double(luminance(m.emissive * m.emissive_strength)));
  double unit = energy + kPiD * emitter;
  if (!(unit > 0) || !std::isfinite(unit)) unit = 1;
  return CacheFixedPoint::for_frame(unit, s.paths, kCachedPathVertices);
}

LightCache finish_light_cache(const LearnPartial& all, const Scene& scene, const Camera& camera, int width, int height,
                              const EnvironmentMap& env, const LearnSettings& s) {
  if (all.path_begin != 0 || all.path_end == 0 || all.path_end > s.paths)
    throw std::invalid_argument("light-cache sums cover paths [" + std::to_string(all.path_begin) + ", " +
                                std::to_string(all.path_end) + "), not rounds of the frame's " +
                                std::to_string(s.paths));
  return LightCache(all.cache, cache_geometry(scene, camera, width, height, s), cache_fixed_point(scene, env, s),
                    s.cache);
}

LightGrid learn_light_grid(const Scene& scene, const Camera& camera, int width, int height, const EnvironmentMap& env,
                           const ClassicEnvSampler& classic, const EnvTiles& tiles, const LearnSettings& s, int threads,
                           LearnStats* stats, const std::function<void(size_t, size_t)>& progress) {
  const LearnRounds rounds = learn_in_rounds(scene, camera, width, height, env, classic, tiles, s, threads, progress);
  return finish_learning(rounds.all(), rounds.odd(), tiles, s, stats);
}

}  // namespace envgrid
