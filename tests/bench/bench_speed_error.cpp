// Speed against error (ALGORITHM.md §7): renders a reference in two independent halves (or reads one),
// then the classic and the adaptive sampler at a series of sample counts, timing each; writes a CSV
// (sampler, seconds, spp, relMSE, learn_seconds, relMSE_exposed), a log-log plot (through
// plot_speed_error.py when matplotlib is there) and the effective speedup read off the curves, learning
// included. Every relMSE has the reference's own noise subtracted (estimated from its halves).
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "common/env/classic_env_sampler.h"
#include "common/image/image.h"
#include "common/lightgrid/adaptive_light.h"
#include "common/render/camera_choice.h"
#include "common/render/renderer.h"
#include "common/scene/gltf_loader.h"
#include "common/util/sha256.h"

using namespace envgrid;
namespace fs = std::filesystem;

namespace {

// relMSE of ALGORITHM.md §7 on the images scaled by `exposure` (1 = scene-referred radiance). The
// reference is itself a Monte Carlo image: with its two independent halves A and B (mean R), E[(I - R)^2]
// = MSE(I) + Var(R), and ((A - B) / 2)^2 is an unbiased estimate of Var(R), so it is subtracted. Without
// that, the reference's own noise pulls every measured speedup towards 1 (at 256 spp against a 1024-spp
// reference it adds a quarter of the classic sampler's error to both).
struct Reference {
  Image mean, half_a, half_b;  // halves empty when the reference came from one file
  bool split() const { return !half_a.rgba.empty(); }
};

double rel_mse(const Image& img, const Reference& ref, double exposure = 1.0) {
  double sum = 0;
  size_t n = 0;
  for (size_t i = 0; i < img.rgba.size(); i += 4)
    for (int c = 0; c < 3; ++c) {
      const double r = exposure * ref.mean.rgba[i + c], d = exposure * img.rgba[i + c] - r;
      double e = d * d;
      if (ref.split()) {
        const double h = 0.5 * exposure * (double(ref.half_a.rgba[i + c]) - double(ref.half_b.rgba[i + c]));
        e -= h * h;
      }
      sum += e / (r * r + 1e-2);
      ++n;
    }
  return sum / double(n);
}

struct Point {
  std::string sampler;
  double seconds, rel_mse, learn_seconds;
  int spp;
  double rel_mse_exposed = 0;
};

std::vector<int> parse_list(const std::string& s) {
  std::vector<int> out;
  std::stringstream ss(s);
  for (std::string item; std::getline(ss, item, ',');) out.push_back(std::stoi(item));
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"envgrid speed-against-error benchmark: classic vs adaptive environment sampling"};
  std::string scene_path, env_path, out_dir = "bench-out", reference_path, reference_b_path, spp_list = "2,4,8,16,32", label;
  CameraRequest cam;
  int width = 256, height = 192, ref_spp = 1024, max_depth = 8, threads = 0;
  LearnSettings ls;
  int64_t learn_paths = -1;
  std::string tiles = "32x16", grid = "100x50", contribution = "bsdf";
  app.add_option("scene", scene_path, "Scene (.gltf/.glb)")->required();
  app.add_option("--env", env_path, "Environment map")->required();
  app.add_option("--out", out_dir, "Output folder (CSV, plot, images)")->capture_default_str();
  app.add_option("--label", label, "Name of this case in the output files (default: scene + map names)");
  app.add_option("--reference", reference_path, "Reference EXR (default: render one with --ref-spp, classic sampler, in two halves)");
  app.add_option("--reference-b", reference_b_path, "Second, independent half of the reference (its noise is then subtracted)");
  app.add_option("--ref-spp", ref_spp, "Samples per pixel of the rendered reference")->capture_default_str();
  app.add_option("--spp-list", spp_list, "Sample counts to measure, comma-separated")->capture_default_str();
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
  app.add_option("--learn-neighbours", ls.neighbour_weight, "Neighbour pooling weight (0 = off)")->capture_default_str();
  app.add_option("--learn-pool-hits", ls.pool_full_below_hits, "Cells with more hits than this pool proportionally less")
      ->capture_default_str();
  bool skip_classic = false;
  app.add_flag("--adaptive-only", skip_classic, "Measure only the adaptive sampler (reuses the classic CSV rows if present)");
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
        reference.half_a = reference.mean;
        reference.half_b = read_image(reference_b_path);
        if (reference.half_b.width != reference.half_a.width || reference.half_b.height != reference.half_a.height)
          throw std::runtime_error(reference_b_path + ": size differs from " + reference_path);
        for (size_t i = 0; i < reference.mean.rgba.size(); ++i)
          reference.mean.rgba[i] = 0.5f * (reference.half_a.rgba[i] + reference.half_b.rgba[i]);
      }
    } else if (fs::exists(ref_stem + "_a.exr") && fs::exists(ref_stem + "_b.exr")) {
      reference.half_a = read_image(ref_stem + "_a.exr");
      reference.half_b = read_image(ref_stem + "_b.exr");
      reference.mean = reference.half_a;
      for (size_t i = 0; i < reference.mean.rgba.size(); ++i)
        reference.mean.rgba[i] = 0.5f * (reference.half_a.rgba[i] + reference.half_b.rgba[i]);
      std::printf("reusing reference halves %s_{a,b}.exr\n", ref_stem.c_str());
    } else {
      job.spp = std::max(1, ref_spp / 2);
      FrameStats st_a, st_b;
      job.seed = 1000003;
      reference.half_a = render_frame(job, 32, threads, &st_a);
      job.seed = 2000003;
      reference.half_b = render_frame(job, 32, threads, &st_b);
      reference.mean = reference.half_a;
      for (size_t i = 0; i < reference.mean.rgba.size(); ++i)
        reference.mean.rgba[i] = 0.5f * (reference.half_a.rgba[i] + reference.half_b.rgba[i]);
      const ImageMetadata meta{{"spp", std::to_string(job.spp)}, {"sampler", "classic"}};
      write_exr(ref_stem + "_a.exr", reference.half_a, meta);
      write_exr(ref_stem + "_b.exr", reference.half_b, meta);
      write_exr(ref_stem + ".exr", reference.mean, {{"spp", std::to_string(2 * job.spp)}, {"sampler", "classic"}});
      std::printf("reference: 2 x %d spp in %.1f s -> %s{,_a,_b}.exr\n", job.spp, st_a.seconds + st_b.seconds, ref_stem.c_str());
    }
    std::printf("reference noise %s\n", reference.split() ? "estimated from its two halves and subtracted from every relMSE"
                                                           : "not subtracted (one reference file; give --reference-b for its other half)");
    const Image& ref_image = reference.mean;
    if (ref_image.width != width || ref_image.height != height) throw std::runtime_error("reference size differs from --width/--height");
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
    ls.paths = learn_paths > 0 ? uint64_t(learn_paths) : default_learn_paths(width, height);
    ls.max_depth = max_depth;
    ls.contribution = parse_contribution(contribution);

    std::vector<Point> classic_pts, adaptive_pts;
    const auto spps = parse_list(spp_list);
    const std::string csv_path = (fs::path(out_dir) / (label + ".csv")).string();
    if (skip_classic && fs::exists(csv_path)) {
      std::ifstream in(csv_path);
      std::string line;
      std::getline(in, line);
      while (std::getline(in, line)) {
        std::stringstream ss(line);
        std::string f[6];
        for (auto& x : f) std::getline(ss, x, ',');
        if (f[0] == "classic" && !f[5].empty())
          classic_pts.push_back({"classic", std::stod(f[1]), std::stod(f[3]), 0, std::stoi(f[2]), std::stod(f[5])});
      }
    }
    AdaptiveLight light = AdaptiveLight::learn(*scene, job.camera, width, height, env, classic, env_digest, ls, threads);
    std::printf("learning: %llu paths in %.3f s, %d/%d cells learned (median %llu lit samples each), grid %zu bytes\n",
                (unsigned long long)ls.paths, light.stats.seconds, light.stats.learned_cells, ls.grid.cells(),
                (unsigned long long)light.stats.median_hits, light.grid->memory_bytes());
    job.adaptive = light.sampler.get();
    // Classic and adaptive alternate at each sample count, so that load from elsewhere on the machine
    // falls on both alike.
    for (int spp : spps) {
      for (SamplerKind kind : {SamplerKind::classic, SamplerKind::adaptive}) {
        if (kind == SamplerKind::classic && skip_classic) continue;
        job.sampler = kind;
        job.spp = spp;
        job.seed = 7;
        FrameStats st;
        Image img = render_frame(job, 32, threads, &st);
        const double err = rel_mse(img, reference), err_exposed = rel_mse(img, reference, exposure);
        if (kind == SamplerKind::classic) {
          classic_pts.push_back({"classic", st.seconds, err, 0, spp, err_exposed});
          std::printf("classic  spp %4d  %8.3f s  relMSE %.4g  exposed %.4g  rays/sample %.3f\n", spp, st.seconds, err,
                      err_exposed, double(st.rays) / double(std::max<uint64_t>(1, st.samples)));
        } else {
          adaptive_pts.push_back({"adaptive", st.seconds + light.stats.seconds, err, light.stats.seconds, spp, err_exposed});
          std::printf("adaptive spp %4d  %8.3f s (+%.3f s learning)  relMSE %.4g  exposed %.4g  rays/sample %.3f\n", spp,
                      st.seconds, light.stats.seconds, err, err_exposed, double(st.rays) / double(std::max<uint64_t>(1, st.samples)));
        }
        if (spp == spps.back())
          write_exr((fs::path(out_dir) / (label + (kind == SamplerKind::classic ? "_classic.exr" : "_adaptive.exr"))).string(), img, {});
        std::fflush(stdout);
      }
    }

    std::ofstream csv(csv_path);
    csv << "sampler,seconds,spp,relMSE,learn_seconds,relMSE_exposed\n";
    for (const auto* set : {&classic_pts, &adaptive_pts})
      for (const auto& p : *set)
        csv << p.sampler << "," << p.seconds << "," << p.spp << "," << p.rel_mse << "," << p.learn_seconds << ","
            << p.rel_mse_exposed << "\n";
    csv.close();

    // Error constants C = median of relMSE x render seconds (relMSE ~ C / t for unbiased Monte Carlo; the
    // median keeps one firefly-hit point from deciding). Speedup at the error classic reached with its
    // largest budget, learning included, and asymptotic (learning amortised).
    auto constant = [](const std::vector<Point>& pts, bool exposed = false) {
      std::vector<double> c;
      for (const auto& p : pts) c.push_back((exposed ? p.rel_mse_exposed : p.rel_mse) * (p.seconds - p.learn_seconds));
      std::sort(c.begin(), c.end());
      return c.size() % 2 ? c[c.size() / 2] : 0.5 * (c[c.size() / 2 - 1] + c[c.size() / 2]);
    };
    const double cc = constant(classic_pts), ca = constant(adaptive_pts);
    const double final_error = classic_pts.back().rel_mse;
    const double speedup = (cc / final_error) / (light.stats.seconds + ca / final_error);
    const double cce = constant(classic_pts, true), cae = constant(adaptive_pts, true);
    const double final_error_exposed = classic_pts.back().rel_mse_exposed;
    const double speedup_exposed = (cce / final_error_exposed) / (light.stats.seconds + cae / final_error_exposed);
    std::vector<double> per_sample;
    for (size_t i = 0; i < std::min(classic_pts.size(), adaptive_pts.size()); ++i)
      per_sample.push_back((adaptive_pts[i].seconds - adaptive_pts[i].learn_seconds) / classic_pts[i].seconds);
    std::sort(per_sample.begin(), per_sample.end());
    const Point& big = adaptive_pts.back();
    std::printf("SUMMARY %s: speedup %.2fx at classic's final error (learning included), asymptotic %.2fx; "
                "exposed: %.2fx / %.2fx; "
                "time per sample adaptive/classic %.2f; learning %.3f s = %.1f%% of the largest adaptive render; grid %.2f MB\n",
                label.c_str(), speedup, cc / ca, speedup_exposed, cce / cae, per_sample[per_sample.size() / 2], light.stats.seconds,
                100.0 * light.stats.seconds / big.seconds, light.grid->memory_bytes() / 1e6);
    std::string plot = (fs::path(ENVGRID_SOURCE_DIR) / "tests" / "bench" / "plot_speed_error.py").string();
    std::string png = (fs::path(out_dir) / (label + ".png")).string();
    std::string cmd = "python3 " + plot + " " + csv_path + " " + png + " '" + label + "' >/dev/null 2>&1";
    if (std::system(cmd.c_str()) == 0) std::printf("plot: %s\n", png.c_str());
    else std::printf("plot: skipped (python3 with matplotlib not found; run %s %s %s)\n", plot.c_str(), csv_path.c_str(), png.c_str());
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
}
