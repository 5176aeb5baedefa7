// Speed against error (docs/method/algorithm.md §7): renders a brute-force reference in two independent halves (or
// reads one), then each configuration (secondary GI brute|lightcache x sampler classic|adaptive) at a
// series of sample counts, timing each; writes a CSV (configuration, seconds, spp, relMSE, prepass
// seconds, relMSE_exposed, mean ratio), a log-log plot (through plot_speed_error.py when matplotlib is
// there) and the effective speedups read off the curves, prepass included. Every relMSE has the
// reference's own noise subtracted (estimated from its halves); the light cache's bias counts as error.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <sstream>

#include "common/env/classic_env_sampler.h"
#include "common/image/image.h"
#include "common/image/image_error.h"
#include "common/lightgrid/adaptive_light.h"
#include "common/render/camera_choice.h"
#include "common/render/path_tracer.h"
#include "common/render/prepass_pixels.h"
#include "common/render/renderer.h"
#include "common/sampling/rng.h"
#include "common/scene/gltf_loader.h"
#include "common/util/sha256.h"

using namespace envgrid;
namespace fs = std::filesystem;

namespace {

// relMSE of docs/method/algorithm.md §7 on the images scaled by `exposure` (1 = scene-referred radiance). The
// reference is itself a Monte Carlo image: with its two independent halves A and B (mean R), E[(I - R)^2]
// = MSE(I) + Var(R), and ((A - B) / 2)^2 is an unbiased estimate of Var(R), so it is subtracted. Without
// that, the reference's own noise pulls every measured speedup towards 1 (at 256 spp against a 1024-spp
// reference it adds a quarter of the classic sampler's error to both).
struct Reference {
  Image mean, half_a, half_b;  // halves empty when the reference came from one file
  bool split() const { return !half_a.rgba.empty(); }
};

// What per-pixel sample counts could gain on this image at most: with v a pixel's relative variance per
// sample (its error channel times its samples), counts proportional to sqrt(v) reach the error of
// uniform sampling with mean(sqrt v)^2 / mean(v) of its samples. From the image's own noisy estimates,
// so it leans high.
std::string allocation_headroom(const Image& img) {
  double v = 0, root = 0;
  const size_t n = img.noise.error.size();
  for (size_t i = 0; i < n; ++i) {
    const double per_sample = double(img.noise.error[i]) * img.noise.samples[i];
    if (!std::isfinite(per_sample)) return "allocation headroom unknown (a pixel has one sample)";
    v += per_sample;
    root += std::sqrt(per_sample);
  }
  if (n == 0 || v <= 0) return "allocation headroom unknown (no error channel)";
  char text[96];
  std::snprintf(text, sizeof text, "per-pixel allocation headroom %.3gx", v / n / ((root / n) * (root / n)));
  return text;
}

// A reference from two independent halves: their mean, and they themselves for the noise.
Reference from_halves(Image a, Image b) {
  Reference r;
  r.half_a = std::move(a);
  r.half_b = std::move(b);
  r.mean = r.half_a;
  for (size_t i = 0; i < r.mean.rgba.size(); ++i) r.mean.rgba[i] = 0.5f * (r.half_a.rgba[i] + r.half_b.rgba[i]);
  return r;
}

ErrorReference error_reference(const Reference& ref) {
  ErrorReference r;
  r.mean = &ref.mean;
  if (ref.split()) {
    r.half_a = &ref.half_a;
    r.half_b = &ref.half_b;
  }
  return r;
}

double rel_mse(const Image& img, const Reference& ref, double exposure = 1.0) {
  const std::vector<double> e = pixel_rel_mse(img, error_reference(ref), exposure);
  double sum = 0;
  for (double x : e) sum += x;
  return e.empty() ? 0.0 : sum / double(e.size());
}

// Where the error is (issue 22's diagnosis): per 16x16 block, the share of the image's error the worst
// 1 % and 5 % of blocks hold.
constexpr int kDiagnosisBlock = 16;

struct Point {
  std::string sampler;  // the configuration, gi+sampler
  double seconds, rel_mse, learn_seconds;
  int spp;
  double rel_mse_exposed = 0;
  double mean_ratio = 0, rays_per_sample = 0;
};

std::vector<std::string> split_list(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  for (std::string item; std::getline(ss, item, ',');)
    if (!item.empty()) out.push_back(item);
  return out;
}

std::vector<int> parse_list(const std::string& s) {
  std::vector<int> out;
  std::stringstream ss(s);
  for (std::string item; std::getline(ss, item, ',');) out.push_back(std::stoi(item));
  return out;
}

// The cells the camera hits see (one primary ray through each pixel centre): how many there are and
// how many lit learning samples each holds, the samples the grid learned the camera hit's light from.
void print_cells_in_view(const Scene& scene, const Camera& camera, int width, int height, const CellMapper& cells,
                         const std::vector<uint64_t>& hits, const char* name) {
  std::vector<uint8_t> in_view(hits.size(), 0);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      Vec3 o, d;
      camera_ray(camera, width, height, float(x) + 0.5f, float(y) + 0.5f, o, d);
      RayHit hit;
      if (scene.intersect(o, d, std::numeric_limits<float>::infinity(), hit))
        in_view[size_t(cells.cell_of(scene.surface(hit, d).position))] = 1;
    }
  std::vector<uint64_t> lit;
  int unlearned = 0;
  for (size_t c = 0; c < hits.size(); ++c) {
    if (!in_view[c]) continue;
    if (hits[c] == 0) ++unlearned;
    lit.push_back(hits[c]);
  }
  std::sort(lit.begin(), lit.end());
  auto at = [&](double q) { return lit.empty() ? 0ull : (unsigned long long)lit[size_t(q * double(lit.size() - 1))]; };
  std::printf(
      "VIEW %s: %zu cells in view, %d of them learned nothing; lit samples per cell in view: median %llu, "
      "10th percentile %llu, 90th %llu\n",
      name, lit.size(), unlearned, at(0.5), at(0.1), at(0.9));
}

// The light the grid under-weights at the camera hits (issue 22's diagnosis): at each pixel centre's
// hit, classic light samples whose shadow rays reach the sky estimate the second moment of that light
// under classic sampling, sum (L cos / p_c)^2, and under the grid's, the same terms times p_c / p_a
// (importance sampling's identity: E_c[g^2 / (p_a p_c)] = E_a[(g / p_a)^2]). Their ratio is what the grid
// buys the camera hit's light sample (MIS with the BSDF aside: < 1 is a gain); the share of the
// classic second moment in directions the cell gives only the defensive share (p_a <= mix p_c: tiles
// it learned nothing of, found mostly by BSDF sampling) is the light it has not learned; and the cells
// whose ratio is above 1 are where it loses.
void print_unlearned_light(const Scene& scene, const Camera& camera, int width, int height,
                           const ClassicEnvSampler& classic, const AdaptiveEnvSampler& grid, double mix,
                           const char* name) {
  constexpr int kSamples = 16;
  std::map<int, std::array<double, 2>> per_cell;  // cell -> classic, grid second moments
  double classic_total = 0, grid_total = 0, unlearned = 0;
  uint64_t reaching = 0, reaching_unlearned = 0, classic_hits = 0, hits_total = 0;
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      Vec3 o, d;
      camera_ray(camera, width, height, float(x) + 0.5f, float(y) + 0.5f, o, d);
      RayHit hit;
      if (!scene.intersect(o, d, std::numeric_limits<float>::infinity(), hit)) continue;
      const ShadingPoint sp = shade(scene, scene.surface(hit, d), d);
      ++hits_total;
      const AdaptiveEnvSampler::Context c = grid.context(sp.position);
      if (c.cell < 0) {
        ++classic_hits;
        continue;
      }
      const Vec3 above = offset_ray_origin(sp.position, sp.geometric_normal, scene.ray_offset_near_zero);
      PixelRng rng(0xd1a9, uint32_t(x), uint32_t(y), 0);
      for (int k = 0; k < kSamples; ++k) {
        EnvSample es;
        const uint64_t bits = rng.next_u64();
        const float u1 = rng.next_float(), u2 = rng.next_float();
        if (!classic.sample_direction(bits, u1, u2, es) || !(es.pdf > 0)) continue;
        const float cosine = dot(es.direction, sp.shading_normal);
        if (!(cosine > 0) || !(dot(es.direction, sp.geometric_normal) > 0)) continue;
        if (scene.occluded(above, es.direction, std::numeric_limits<float>::infinity())) continue;
        const double g = luminance(es.radiance()) * cosine / es.pdf, m2 = g * g / kSamples;
        const double pa = grid.pdf_direction(c, es.direction);
        ++reaching;
        classic_total += m2;
        auto& cell = per_cell[c.cell];
        cell[0] += m2;
        if (pa > 0) {
          grid_total += m2 * es.pdf / pa;
          cell[1] += m2 * es.pdf / pa;
        }
        if (!(pa > mix * es.pdf * 1.001)) {
          ++reaching_unlearned;
          unlearned += m2;
        }
      }
    }
  int worse = 0;
  for (const auto& [cell, m] : per_cell) worse += m[1] > m[0];
  std::printf(
      "LIGHT %s: camera hits in view %llu (%llu in classic cells), %d classic light samples each; of those "
      "that reach the sky (%llu), %.1f %% (%.1f %% of classic's second moment) are in tiles their cell gives "
      "only the defensive share; the grid's second moment against classic's %.3f; cells worse than classic %d "
      "of %zu\n",
      name, (unsigned long long)hits_total, (unsigned long long)classic_hits, kSamples, (unsigned long long)reaching,
      reaching ? 100.0 * double(reaching_unlearned) / double(reaching) : 0.0,
      classic_total > 0 ? 100.0 * unlearned / classic_total : 0.0, classic_total > 0 ? grid_total / classic_total : 0.0,
      worse, per_cell.size());
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"envgrid speed-against-error benchmark: classic vs adaptive environment sampling"};
  std::string scene_path, env_path, out_dir = "bench-out", reference_path, reference_b_path, spp_list = "2,4,8,16,32",
                                    label;
  CameraRequest cam;
  int width = 256, height = 192, ref_spp = 1024, max_depth = 8, threads = 0;
  LearnSettings ls;
  int64_t learn_paths = -1;
  std::string tiles = "32x16", grid = "100x50", contribution = "bsdf";
  app.add_option("scene", scene_path, "Scene (.gltf/.glb)")->required();
  app.add_option("--env", env_path, "Environment map")->required();
  app.add_option("--out", out_dir, "Output folder (CSV, plot, images)")->capture_default_str();
  app.add_option("--label", label, "Name of this case in the output files (default: scene + map names)");
  app.add_option("--reference", reference_path,
                 "Reference EXR (default: render one with --ref-spp, classic sampler, in two halves)");
  app.add_option("--reference-b", reference_b_path,
                 "Second, independent half of the reference (its noise is then subtracted)");
  app.add_option("--ref-spp", ref_spp, "Samples per pixel of the rendered reference")->capture_default_str();
  app.add_option("--spp-list", spp_list, "Sample counts to measure, comma-separated")->capture_default_str();
  float noise_threshold = 0;
  int min_spp = 0;
  app.add_option("--noise-threshold", noise_threshold,
                 "Per-pixel adaptive sampling for every configuration (the sample counts are then maxima)")
      ->check(CLI::Range(0.0, 1.0));
  app.add_option("--min-spp", min_spp, "With --noise-threshold: samples before a pixel's first check");
  bool count_prepass_paths = false;
  int seeds = 1;
  app.add_option("--seeds", seeds,
                 "Seeds per measurement: relMSE and time are their means (the median is printed too); open scenes "
                 "with glossy highlights of a sun need many, one seed's error is decided by a few fireflies")
      ->check(CLI::Range(1, 10000))
      ->capture_default_str();
  app.add_option("--width", width)->capture_default_str();
  app.add_option("--height", height)->capture_default_str();
  app.add_option("--max-depth", max_depth)->capture_default_str();
  app.add_option("--threads", threads)->capture_default_str();
  app.add_option("--camera", cam.camera);
  app.add_option("--look-from", cam.look_from);
  app.add_option("--look-at", cam.look_at);
  app.add_option("--fov", cam.fov_degrees)->capture_default_str();
  app.add_option("--tiles", tiles)->capture_default_str();
  app.add_option("--grid", grid)->capture_default_str();
  app.add_option("--learn-paths", learn_paths);
  app.add_option("--learn-contribution", contribution)->capture_default_str();
  app.add_option("--learn-classic-fraction", ls.classic_fraction)->capture_default_str();
  app.add_option("--learn-mix", ls.defensive_mix)->capture_default_str();
  app.add_option("--learn-light-samples", ls.grid_vertex_light_samples,
                 "Environment samples per learning vertex at the bounces that sample the grid")
      ->capture_default_str();
  app.add_flag("--count-prepass", count_prepass_paths,
               "Count the prepass's camera paths in every image that pays a prepass (prepass_pixels.h)");
  app.add_option("--learn-neighbours", ls.neighbour_weight, "Neighbour pooling weight (0 = off)")
      ->capture_default_str();
  app.add_option("--learn-pool-hits", ls.pool_full_below_hits,
                 "Cells with more hits than this pool proportionally less")
      ->capture_default_str();
  app.add_option("--learn-stop", ls.stop_change,
                 "Learning stops after a round that changed the cells by less (0 = never)")
      ->capture_default_str();
  app.add_option("--classic-below-gain", ls.classic_below_gain,
                 "Cells that could gain less than this sample classic (0 = never)")
      ->capture_default_str();
  std::string gi_list = "brute,lightcache", sampler_list = "classic,adaptive";
  int floor_factor = 4;
  app.add_option("--gi", gi_list, "Secondary GI modes to measure, comma-separated (brute, lightcache)")
      ->capture_default_str();
  app.add_option("--samplers", sampler_list, "Environment samplers to measure, comma-separated (classic, adaptive)")
      ->capture_default_str();
  app.add_option("--lc-sample-size", ls.cache.sample_size, "Light-cache sample size")->capture_default_str();
  app.add_option("--lc-retrace", ls.cache.retrace, "Light-cache retrace threshold (x sqrt(3) x cell size)")
      ->capture_default_str();
  app.add_option("--lc-roughness", ls.cache.roughness, "Roughness from which vertices are cached and read")
      ->capture_default_str();
  app.add_option("--lc-min-samples", ls.cache.min_samples, "Records a cell needs to be read")->capture_default_str();
  app.add_option("--floor-factor", floor_factor,
                 "Light-cache configurations also render at this x the largest spp (0 = no)")
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);

  try {
    fs::create_directories(out_dir);
    if (label.empty()) label = fs::path(scene_path).stem().string() + "_" + fs::path(env_path).stem().string();
    auto scene = load_gltf_scene(scene_path);
    auto env = EnvironmentMap::load(env_path);
    ClassicEnvSampler classic(env);
    const std::string env_digest = sha256_file(env_path);
    RenderJob job;
    job.scene = scene.get();
    job.camera = choose_camera(*scene, cam);
    job.env = &env;
    job.classic = &classic;
    job.width = width;
    job.height = height;
    job.path.max_depth = max_depth;

    Reference reference;
    const std::string ref_stem = (fs::path(out_dir) / (label + "_reference")).string();
    if (!reference_path.empty()) {
      reference.mean = read_image(reference_path);
      if (!reference_b_path.empty()) {
        // Two independent halves given: their mean is the reference, their difference its noise.
        Image b = read_image(reference_b_path);
        if (b.width != reference.mean.width || b.height != reference.mean.height)
          throw std::runtime_error(reference_b_path + ": size differs from " + reference_path);
        reference = from_halves(std::move(reference.mean), std::move(b));
      }
    } else if (fs::exists(ref_stem + "_a.exr") && fs::exists(ref_stem + "_b.exr")) {
      reference = from_halves(read_image(ref_stem + "_a.exr"), read_image(ref_stem + "_b.exr"));
      std::printf("reusing reference halves %s_{a,b}.exr\n", ref_stem.c_str());
    } else {
      job.spp = std::max(1, ref_spp / 2);
      FrameStats st_a, st_b;
      // Each half by its components (written beside it for the diagnosis); the half is their sum.
      auto render_half = [&](uint64_t seed, FrameStats& st, const char* half) {
        job.seed = seed;
        const auto start = std::chrono::steady_clock::now();
        const auto parts = render_frame_components(job, threads);
        st.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        Image sum(job.width, job.height);
        for (int k = 0; k < PathComponents::kCount; ++k) {
          write_exr(ref_stem + "_c" + std::to_string(k) + "_" + half + ".exr", parts[size_t(k)], {});
          for (size_t i = 0; i < sum.rgba.size(); ++i) sum.rgba[i] += parts[size_t(k)].rgba[i];
        }
        for (size_t i = 3; i < sum.rgba.size(); i += 4) sum.rgba[i] = 1.0f;
        return sum;
      };
      Image half_a = render_half(1000003, st_a, "a");
      reference = from_halves(std::move(half_a), render_half(2000003, st_b, "b"));
      const ImageMetadata meta{{"spp", std::to_string(job.spp)}, {"sampler", "classic"}};
      write_exr(ref_stem + "_a.exr", reference.half_a, meta);
      write_exr(ref_stem + "_b.exr", reference.half_b, meta);
      write_exr(ref_stem + ".exr", reference.mean, {{"spp", std::to_string(2 * job.spp)}, {"sampler", "classic"}});
      std::printf("reference: 2 x %d spp in %.1f s -> %s{,_a,_b}.exr\n", job.spp, st_a.seconds + st_b.seconds,
                  ref_stem.c_str());
    }
    std::printf("reference noise %s\n",
                reference.split() ? "estimated from its two halves and subtracted from every relMSE"
                                  : "not subtracted (one reference file; give --reference-b for its other half)");
    const Image& ref_image = reference.mean;
    if (ref_image.width != width || ref_image.height != height)
      throw std::runtime_error("reference size differs from --width/--height");
    // The 1e-2 in relMSE's denominator assumes display-range values: on a dark interior in scene-referred
    // radiance (reference median ~0.002) it turns relMSE into plain MSE, weighted to the brightest pixels.
    // So each point is also scored on both images exposed as a photographer would: reference mean
    // luminance scaled to middle grey (0.18).
    double mean_luminance = 0;
    for (size_t i = 0; i < ref_image.rgba.size(); i += 4)
      mean_luminance += luminance({ref_image.rgba[i], ref_image.rgba[i + 1], ref_image.rgba[i + 2]});
    mean_luminance /= double(std::max<size_t>(1, ref_image.rgba.size() / 4));
    const double exposure = mean_luminance > 0 ? 0.18 / mean_luminance : 1.0;
    std::printf("reference mean luminance %.4g; exposed scores use x %.4g\n", mean_luminance, exposure);

    auto [tu, tv] = std::pair<int, int>{0, 0};
    std::sscanf(tiles.c_str(), "%dx%d", &tu, &tv);
    auto [gx, gy] = std::pair<int, int>{0, 0};
    std::sscanf(grid.c_str(), "%dx%d", &gx, &gy);
    ls.tiles_u = tu;
    ls.tiles_v = tv;
    ls.grid = {gx, gy};
    ls.paths =
        learn_paths > 0 ? uint64_t(learn_paths) : default_learn_paths(width, height, parse_list(spp_list).back());
    ls.max_depth = max_depth;
    ls.contribution = parse_contribution(contribution);

    // The configurations measured: secondary GI x environment sampler. The reference is always brute
    // force, so the light cache's bias counts as error.
    struct Config {
      GiMode gi;
      SamplerKind sampler;
      std::string name;
      double prepass_seconds = 0;
      std::vector<Point> points;
      std::vector<double> blocks;  // block errors of the largest spp's image (seed 7)
      int worst_pixel = 0;         // its pixel with the largest error term
      double worst_pixel_error = 0, worst_pixel_value = 0, image_error = 0;
    };
    std::vector<Config> configs;
    for (const std::string& g : split_list(gi_list))
      for (const std::string& smp : split_list(sampler_list)) {
        Config c;
        c.gi = parse_gi(g);
        if (smp != "classic" && smp != "adaptive")
          throw std::invalid_argument("--samplers: '" + smp + "' is not classic or adaptive");
        c.sampler = smp == "classic" ? SamplerKind::classic : SamplerKind::adaptive;
        c.name = g + "+" + smp;
        configs.push_back(c);
      }
    if (configs.empty()) throw std::invalid_argument("--gi and --samplers select no configuration");
    const auto spps = parse_list(spp_list);

    // One prepass per gi mode (learning for brute, learning + light cache for lightcache); brute+classic
    // needs none.
    std::map<GiMode, AdaptiveLight> prepasses;
    for (const Config& c : configs) {
      if (prepasses.count(c.gi) || (c.gi == GiMode::brute && c.sampler == SamplerKind::classic)) continue;
      LearnSettings s = ls;
      s.gi = c.gi;
      // The prepass as a render pays it: learning, the tables, the blob and its digest, timed outside.
      const auto prepass_start = std::chrono::steady_clock::now();
      // AdaptiveLight::learn's two steps, so that the rounds' sums stay at hand for the diagnosis below.
      const EnvTiles tiles(env, s.tiles_u, s.tiles_v);
      const LearnRounds rounds = learn_in_rounds(*scene, job.camera, width, height, env, classic, tiles, s, threads);
      AdaptiveLight light = AdaptiveLight::finish(
          rounds, s, make_provenance(s, env, width, height, scene->digest, env_digest, job.camera), *scene, env,
          job.camera, width, height, threads);
      light.stats.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - prepass_start).count();
      print_cells_in_view(*scene, job.camera, width, height, light.sampler->cells(), rounds.all().hits, gi_name(c.gi));
      print_unlearned_light(*scene, job.camera, width, height, classic, *light.sampler, s.defensive_mix, gi_name(c.gi));
      std::printf(
          "prepass %s: %llu paths budget, %d of %d rounds, in %.3f s, %d/%d grid cells learned (median %llu lit "
          "samples), %d of them sampling classic, grid %.2f MB + texel tables %.2f MB, blob %.2f MB",
          gi_name(c.gi), (unsigned long long)s.paths, light.stats.rounds, learn_round_count(s.paths),
          light.stats.seconds, light.stats.learned_cells, s.grid.cells(), (unsigned long long)light.stats.median_hits,
          light.stats.classic_cells, light.grid->memory_bytes() / 1e6, light.sampler->memory_bytes() / 1e6,
          light.blob.size() / 1e6);
      if (light.cache)
        std::printf("; light cache %zu cells, %.2f MB in memory, blob %.2f MB", light.cache->entries().size(),
                    light.cache->memory_bytes() / 1e6, light.blob.size() / 1e6);
      std::printf("\n");
      prepasses.emplace(c.gi, std::move(light));
    }
    auto set_up = [&](const Config& c) {
      job.sampler = c.sampler;
      job.adaptive = nullptr;
      job.path.cache = nullptr;
      auto it = prepasses.find(c.gi);
      if (it != prepasses.end()) {
        job.adaptive = it->second.sampler.get();
        job.path.cache = it->second.cache.get();
      }
    };
    for (Config& c : configs) {
      auto it = prepasses.find(c.gi);
      // The prepass is paid by every configuration that needs it.
      c.prepass_seconds = (c.gi == GiMode::brute && c.sampler == SamplerKind::classic) || it == prepasses.end()
                              ? 0.0
                              : it->second.stats.seconds;
    }
    auto mean_ratio = [&](const Image& img) {
      double a = 0, b = 0;
      for (size_t i = 0; i < img.rgba.size(); i += 4) {
        a += luminance({img.rgba[i], img.rgba[i + 1], img.rgba[i + 2]});
        b += luminance({ref_image.rgba[i], ref_image.rgba[i + 1], ref_image.rgba[i + 2]});
      }
      return b > 0 ? a / b : 0.0;
    };
    // Configurations alternate at each sample count, so that load from elsewhere on the machine falls on
    // all alike.
    for (int spp : spps)
      for (Config& c : configs) {
        set_up(c);
        job.spp = spp;
        job.noise_threshold = noise_threshold;
        job.min_spp = min_spp;
        // Seeds 7, 8, ...: the mean over seeds estimates the MSE; the median shows how much of it a few
        // fireflies make.
        double seconds = 0, mse = 0, mse_exposed = 0, mean = 0, rays_per_sample = 0, estimated = 0;
        uint64_t last_samples = 0;
        std::vector<double> per_seed;
        Image img;
        for (int k = seeds - 1; k >= 0; --k) {  // seed 7 last: its image is the one kept
          job.seed = 7 + uint64_t(k);
          const auto probe_start = std::chrono::steady_clock::now();
          if (noise_threshold > 0) job.frame_luminance = frame_mean_luminance(job, threads);
          const double probe_seconds =
              std::chrono::duration<double>(std::chrono::steady_clock::now() - probe_start).count();
          FrameStats st;
          img = render_frame(job, 32, threads, &st);
          if (count_prepass_paths && c.prepass_seconds > 0) {
            const PrepassCount counted = count_prepass(img, prepasses.at(c.gi).prepass_radiance);
            if (k == 0) std::printf("%-20s spp %4d  %s\n", c.name.c_str(), spp, counted.summary().c_str());
          }
          last_samples = st.samples;
          per_seed.push_back(rel_mse(img, reference));
          seconds += (st.seconds + probe_seconds) / seeds;
          mse += per_seed.back() / seeds;
          mse_exposed += rel_mse(img, reference, exposure) / seeds;
          estimated += estimated_rel_mse(img) / seeds;
          mean += mean_ratio(img) / seeds;
          rays_per_sample += double(st.rays) / double(std::max<uint64_t>(1, st.samples)) / seeds;
        }
        std::sort(per_seed.begin(), per_seed.end());
        const double median = per_seed[per_seed.size() / 2];
        Point pt{c.name, seconds + c.prepass_seconds, mse, c.prepass_seconds, spp, mse_exposed};
        pt.mean_ratio = mean;
        pt.rays_per_sample = rays_per_sample;
        c.points.push_back(pt);
        if (noise_threshold > 0)
          std::printf("%-20s noise threshold %g: %.1f samples per pixel on average\n", c.name.c_str(), noise_threshold,
                      double(last_samples) / double(width * height));
        std::printf(
            "%-20s spp %4d  %8.3f s (+%.3f s prepass)  relMSE %.4g  exposed %.4g  mean/ref %.4f  rays/sample %.3f",
            c.name.c_str(), spp, seconds, c.prepass_seconds, pt.rel_mse, pt.rel_mse_exposed, pt.mean_ratio,
            pt.rays_per_sample);
        if (seeds > 1) std::printf("  (mean of %d seeds; median %.4g)", seeds, median);
        std::printf("\n");
        std::printf("%-20s spp %4d  estimated relMSE %.4g: %.3f of the exposed score; %s\n", c.name.c_str(), spp,
                    estimated, estimated / pt.rel_mse_exposed, allocation_headroom(img).c_str());
        if (spp == spps.back()) {
          write_exr((fs::path(out_dir) / (label + "_" + c.name + ".exr")).string(), img, {});
          const std::vector<double> pe = pixel_rel_mse(img, error_reference(reference));
          c.blocks = block_rel_mse(pe, width, height, kDiagnosisBlock).error;
          c.worst_pixel = int(std::max_element(pe.begin(), pe.end()) - pe.begin());
          c.worst_pixel_error = pe[size_t(c.worst_pixel)];
          c.image_error = 0;
          for (double x : pe) c.image_error += x;
          const float* v = &img.rgba[size_t(c.worst_pixel) * 4];
          c.worst_pixel_value = luminance({v[0], v[1], v[2]});
        }
        std::fflush(stdout);
      }
    // The light cache's bias floor: a render floor_factor x longer than the largest; its relMSE stops
    // falling where the bias is, and its mean against the reference is the bias of the image mean. A
    // brute-force render of the same seed and spp is the second comparison: every path that never reads
    // the cache (the camera seeing the sun through glass, say) is the same path in both, so their rare
    // huge values cancel, which the reference's own do not.
    if (floor_factor > 1) {
      Image brute_same_seed;
      for (Config& c : configs) {
        if (c.gi != GiMode::lightcache) continue;
        job.spp = spps.back() * floor_factor;
        job.seed = 11;
        if (brute_same_seed.rgba.empty()) {
          job.sampler = SamplerKind::classic;
          job.adaptive = nullptr;
          job.path.cache = nullptr;
          brute_same_seed = render_frame(job, 32, threads);
        }
        set_up(c);
        FrameStats st;
        Image img = render_frame(job, 32, threads, &st);
        Reference same;
        same.mean = brute_same_seed;
        double a = 0, b = 0;
        for (size_t i = 0; i < img.rgba.size(); i += 4) {
          a += luminance({img.rgba[i], img.rgba[i + 1], img.rgba[i + 2]});
          b += luminance({brute_same_seed.rgba[i], brute_same_seed.rgba[i + 1], brute_same_seed.rgba[i + 2]});
        }
        std::printf(
            "FLOOR %s %s: %d spp in %.3f s: relMSE %.4g (exposed %.4g), mean/ref %.4f (at %d spp: relMSE %.4g); "
            "against brute+classic of the same seed and spp: mean ratio %.4f, relMSE %.4g (exposed %.4g)\n",
            label.c_str(), c.name.c_str(), job.spp, st.seconds, rel_mse(img, reference),
            rel_mse(img, reference, exposure), mean_ratio(img), spps.back(), c.points.back().rel_mse,
            b > 0 ? a / b : 0.0, rel_mse(img, same), rel_mse(img, same, exposure));
      }
    }

    // Where the error is: the worst blocks of each configuration, and adaptive against classic block by
    // block (the method must not lose a region: its worst blocks no worse than classic's).
    for (const Config& c : configs) {
      const ErrorTail t1 = worst_blocks(c.blocks, 0.01), t5 = worst_blocks(c.blocks, 0.05);
      const float* r = &ref_image.rgba[size_t(c.worst_pixel) * 4];
      std::printf(
          "BLOCKS %s %s at %d spp: %zu blocks of %dx%d; worst 1%% (%d) hold %.1f%% of the error (mean %.4g), "
          "worst 5%% (%d) %.1f%% (mean %.4g); worst pixel (%d, %d) holds %.1f%% of the image's error: "
          "luminance %.4g, reference %.4g\n",
          label.c_str(), c.name.c_str(), spps.back(), c.blocks.size(), kDiagnosisBlock, kDiagnosisBlock, t1.blocks,
          100 * t1.share, t1.mean, t5.blocks, 100 * t5.share, t5.mean, c.worst_pixel % width, c.worst_pixel / width,
          100 * c.worst_pixel_error / std::max(1e-30, c.image_error), c.worst_pixel_value,
          luminance({r[0], r[1], r[2]}));
    }
    // The error by where the light comes from (the reference's components, when it was rendered here):
    // each configuration's largest-spp render (seed 7, the same paths as its kept image) split likewise.
    std::array<Reference, PathComponents::kCount> component_refs;
    bool have_components = true;
    for (int k = 0; k < PathComponents::kCount && have_components; ++k) {
      const std::string a = ref_stem + "_c" + std::to_string(k) + "_a.exr",
                        b = ref_stem + "_c" + std::to_string(k) + "_b.exr";
      if (!fs::exists(a) || !fs::exists(b)) {
        have_components = false;
        break;
      }
      component_refs[size_t(k)] = from_halves(read_image(a), read_image(b));
    }
    if (!have_components)
      std::printf("COMPONENTS skipped: the reference's components are not in %s\n", out_dir.c_str());
    // The reference's light that does not reach the camera hit directly (parts 1 + 2 of each half).
    Reference indirect_ref;
    if (have_components) {
      auto indirect_half = [&](Image Reference::*half) {
        Image out = component_refs[1].*half;
        for (size_t i = 0; i < out.rgba.size(); ++i) out.rgba[i] += (component_refs[2].*half).rgba[i];
        return out;
      };
      indirect_ref = from_halves(indirect_half(&Reference::half_a), indirect_half(&Reference::half_b));
    }
    if (have_components)
      for (const Config& c : configs) {
        set_up(c);
        job.spp = spps.back();
        job.seed = 7;
        const auto parts = render_frame_components(job, threads);
        // Each part's error in the image's relMSE units, and the error of the image without its direct
        // light's (parts 1 + 2 against the reference's): what a perfect environment sampler at the camera
        // hit would leave. The parts' errors do not add up: they are correlated (the camera hit's BSDF
        // sample either escapes, lighting part 0, or finds a surface; the cache either answers or not).
        auto sum_of = [&](const std::array<Image, PathComponents::kCount>& in, int from) {
          Image out = in[size_t(from)];
          for (int k = from + 1; k < PathComponents::kCount; ++k)
            for (size_t i = 0; i < out.rgba.size(); ++i) out.rgba[i] += in[size_t(k)].rgba[i];
          return out;
        };
        auto error_of = [&](const Image& img, const Reference& ref) {
          const std::vector<double> pe = pixel_rel_mse(img, error_reference(ref), 1.0, &reference.mean);
          double e = 0;
          for (double x : pe) e += x / double(pe.size());
          return e;
        };
        double e[PathComponents::kCount];
        for (int k = 0; k < PathComponents::kCount; ++k) e[k] = error_of(parts[size_t(k)], component_refs[size_t(k)]);
        const double image = error_of(sum_of(parts, 0), reference);
        const double without_direct = error_of(sum_of(parts, 1), indirect_ref);
        std::printf(
            "COMPONENTS %s %s at %d spp (seed 7): image relMSE %.4g; direct light at the camera hit %.4g, through "
            "one surface %.4g, the rest %.4g (correlated parts: they need not add up); with the direct light "
            "exact the image would have %.4g (%.0f%%)\n",
            label.c_str(), c.name.c_str(), spps.back(), image, e[0], e[1], e[2], without_direct,
            100 * without_direct / std::max(1e-30, image));
      }
    for (const Config& base : configs)
      for (const Config& c : configs) {
        if (base.gi != c.gi || base.sampler != SamplerKind::classic || c.sampler != SamplerKind::adaptive) continue;
        double sum_base = 0, sum_c = 0;
        int worse2 = 0, better = 0;
        for (size_t k = 0; k < c.blocks.size(); ++k) {
          sum_base += base.blocks[k];
          sum_c += c.blocks[k];
          if (c.blocks[k] > 2 * base.blocks[k] && c.blocks[k] > 0) ++worse2;
          if (c.blocks[k] < base.blocks[k]) ++better;
        }
        const ErrorTail b1 = worst_blocks(base.blocks, 0.01), c1 = worst_blocks(c.blocks, 0.01);
        const ErrorTail b5 = worst_blocks(base.blocks, 0.05), c5 = worst_blocks(c.blocks, 0.05);
        std::printf(
            "BLOCKS %s %s vs %s: summed block error %.2fx less; worst 1%% of blocks %.2fx less, worst 5%% "
            "%.2fx less; adaptive better in %d of %zu blocks, over 2x worse in %d\n",
            label.c_str(), c.name.c_str(), base.name.c_str(), sum_base / std::max(1e-30, sum_c),
            b1.mean / std::max(1e-30, c1.mean), b5.mean / std::max(1e-30, c5.mean), better, c.blocks.size(), worse2);
      }

    const std::string csv_path = (fs::path(out_dir) / (label + ".csv")).string();
    std::ofstream csv(csv_path);
    csv << "sampler,seconds,spp,relMSE,learn_seconds,relMSE_exposed,mean_ratio\n";
    for (const Config& c : configs)
      for (const auto& p : c.points)
        csv << p.sampler << "," << p.seconds << "," << p.spp << "," << p.rel_mse << "," << p.learn_seconds << ","
            << p.rel_mse_exposed << "," << p.mean_ratio << "\n";
    csv.close();

    // Speedups read off the curves (log-log interpolation between measured points; relMSE ~ C / t
    // beyond them, which only holds for unbiased configurations, so a biased curve is never extrapolated
    // below its lowest measured error).
    auto time_to_error = [](const Config& c, double target, bool exposed) -> double {
      const auto& p = c.points;
      auto err = [&](const Point& q) { return exposed ? q.rel_mse_exposed : q.rel_mse; };
      for (size_t i = 0; i < p.size(); ++i) {
        if (err(p[i]) > target) continue;
        if (i == 0) {
          if (c.gi == GiMode::lightcache) return p[0].seconds;  // already below at the smallest budget
          return c.prepass_seconds + (p[0].seconds - c.prepass_seconds) * err(p[0]) / target;
        }
        const double x0 = std::log(p[i - 1].seconds), x1 = std::log(p[i].seconds);
        const double y0 = std::log(std::max(1e-30, err(p[i - 1]))), y1 = std::log(std::max(1e-30, err(p[i])));
        const double t = y1 == y0 ? 1.0 : (std::log(target) - y0) / (y1 - y0);
        return std::exp(x0 + std::clamp(t, 0.0, 1.0) * (x1 - x0));
      }
      if (c.gi == GiMode::lightcache) return std::numeric_limits<double>::infinity();  // below its floor
      const Point& last = p.back();
      return c.prepass_seconds + (last.seconds - c.prepass_seconds) * err(last) / target;
    };
    auto error_at_time = [](const Config& c, double seconds, bool exposed) -> double {
      const auto& p = c.points;
      auto err = [&](const Point& q) { return exposed ? q.rel_mse_exposed : q.rel_mse; };
      if (seconds <= p.front().seconds)
        return err(p.front()) * (p.front().seconds - c.prepass_seconds) / std::max(1e-9, seconds - c.prepass_seconds);
      for (size_t i = 1; i < p.size(); ++i)
        if (seconds <= p[i].seconds) {
          const double x0 = std::log(p[i - 1].seconds), x1 = std::log(p[i].seconds);
          const double y0 = std::log(std::max(1e-30, err(p[i - 1]))), y1 = std::log(std::max(1e-30, err(p[i])));
          return std::exp(y0 + (std::log(seconds) - x0) / (x1 - x0) * (y1 - y0));
        }
      const Point& last = p.back();
      if (c.gi == GiMode::lightcache) return err(last);  // no extrapolation below a biased curve's last point
      return err(last) * (last.seconds - c.prepass_seconds) / std::max(1e-9, seconds - c.prepass_seconds);
    };
    auto summary = [&](const Config& base, const Config& c, bool exposed) {
      const double target = exposed ? base.points.back().rel_mse_exposed : base.points.back().rel_mse;
      const double tb = time_to_error(base, target, exposed), tc = time_to_error(c, target, exposed);
      const double eb = exposed ? base.points.back().rel_mse_exposed : base.points.back().rel_mse;
      const double ec = error_at_time(c, base.points.back().seconds, exposed);
      char buf[160];
      if (std::isfinite(tc)) std::snprintf(buf, sizeof buf, "%.2fx", tb / tc);
      else std::snprintf(buf, sizeof buf, "never (floor)");
      std::printf("  %-8s time to %s's final error: %s; error at its final time: %.2fx less\n",
                  exposed ? "exposed" : "relMSE", base.name.c_str(), buf, eb / ec);
    };
    for (const Config& base : configs)
      for (const Config& c : configs) {
        if (&base == &c) continue;
        // The comparisons the method is judged by: everything against brute+classic, and within each gi
        // mode adaptive against classic (prepass included on both sides).
        const bool against_baseline = base.gi == GiMode::brute && base.sampler == SamplerKind::classic;
        const bool same_gi =
            base.gi == c.gi && base.sampler == SamplerKind::classic && c.sampler == SamplerKind::adaptive;
        if (!against_baseline && !same_gi) continue;
        // Time per sample over every measured spp (both configurations render the same spp list).
        double render_c = 0, render_base = 0;
        for (const Point& p : c.points) render_c += p.seconds - c.prepass_seconds;
        for (const Point& p : base.points) render_base += p.seconds - base.prepass_seconds;
        const Point& big = c.points.back();
        std::printf("SUMMARY %s %s vs %s: prepass %.3f s = %.1f%% of its largest render; time per sample %.3fx\n",
                    label.c_str(), c.name.c_str(), base.name.c_str(), c.prepass_seconds,
                    100.0 * c.prepass_seconds / std::max(1e-9, big.seconds - c.prepass_seconds),
                    render_c / std::max(1e-9, render_base));
        summary(base, c, false);
        summary(base, c, true);
      }
    std::string plot = (fs::path(ENVGRID_SOURCE_DIR) / "tests" / "bench" / "plot_speed_error.py").string();
    std::string png = (fs::path(out_dir) / (label + ".png")).string();
    std::string cmd = "python3 " + plot + " " + csv_path + " " + png + " '" + label + "' >/dev/null 2>&1";
    if (std::system(cmd.c_str()) == 0) std::printf("plot: %s\n", png.c_str());
    else
      std::printf("plot: skipped (python3 with matplotlib not found; run %s %s %s)\n", plot.c_str(), csv_path.c_str(),
                  png.c_str());
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
}
