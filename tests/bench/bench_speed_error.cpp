// Speed against error (ALGORITHM.md §7): renders a reference (or reads one), then the classic and the
// adaptive sampler at a series of sample counts, timing each; writes a CSV (sampler, seconds, spp,
// relMSE, learn_seconds), a log-log plot (through plot_speed_error.py when matplotlib is there) and the
// effective speedup read off the curves, learning included.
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

double rel_mse(const Image& img, const Image& ref) {
  double sum = 0;
  size_t n = 0;
  for (size_t i = 0; i < img.rgba.size(); i += 4)
    for (int c = 0; c < 3; ++c) {
      double r = ref.rgba[i + c], d = img.rgba[i + c] - r;
      sum += d * d / (r * r + 1e-2);
      ++n;
    }
  return sum / double(n);
}

struct Point {
  std::string sampler;
  double seconds, rel_mse, learn_seconds;
  int spp;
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
  std::string scene_path, env_path, out_dir = "bench-out", reference_path, spp_list = "2,4,8,16,32", label;
  CameraRequest cam;
  int width = 256, height = 192, ref_spp = 1024, max_depth = 8, threads = 0;
  LearnSettings ls;
  int64_t learn_paths = -1;
  std::string tiles = "32x16", grid = "100x50", contribution = "bsdf";
  app.add_option("scene", scene_path, "Scene (.gltf/.glb)")->required();
  app.add_option("--env", env_path, "Environment map")->required();
  app.add_option("--out", out_dir, "Output folder (CSV, plot, images)")->capture_default_str();
  app.add_option("--label", label, "Name of this case in the output files (default: scene + map names)");
  app.add_option("--reference", reference_path, "Reference EXR (default: render one with --ref-spp, classic sampler)");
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

    Image reference;
    if (!reference_path.empty()) {
      reference = read_image(reference_path);
    } else {
      reference_path = (fs::path(out_dir) / (label + "_reference.exr")).string();
      if (fs::exists(reference_path)) {
        reference = read_image(reference_path);
        std::printf("reusing reference %s\n", reference_path.c_str());
      } else {
        job.spp = ref_spp;
        job.seed = 1000003;
        FrameStats st;
        reference = render_frame(job, 32, threads, &st);
        write_exr(reference_path, reference, {{"spp", std::to_string(ref_spp)}, {"sampler", "classic"}});
        std::printf("reference: %d spp in %.1f s -> %s\n", ref_spp, st.seconds, reference_path.c_str());
      }
    }
    if (reference.width != width || reference.height != height) throw std::runtime_error("reference size differs from --width/--height");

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
        std::string f[5];
        for (auto& x : f) std::getline(ss, x, ',');
        if (f[0] == "classic") classic_pts.push_back({"classic", std::stod(f[1]), std::stod(f[3]), 0, std::stoi(f[2])});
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
        double err = rel_mse(img, reference);
        if (kind == SamplerKind::classic) {
          classic_pts.push_back({"classic", st.seconds, err, 0, spp});
          std::printf("classic  spp %4d  %8.3f s  relMSE %.4g\n", spp, st.seconds, err);
        } else {
          adaptive_pts.push_back({"adaptive", st.seconds + light.stats.seconds, err, light.stats.seconds, spp});
          std::printf("adaptive spp %4d  %8.3f s (+%.3f s learning)  relMSE %.4g\n", spp, st.seconds, light.stats.seconds, err);
          if (spp == spps.back()) write_exr((fs::path(out_dir) / (label + "_adaptive.exr")).string(), img, {});
        }
        std::fflush(stdout);
      }
    }

    std::ofstream csv(csv_path);
    csv << "sampler,seconds,spp,relMSE,learn_seconds\n";
    for (const auto* set : {&classic_pts, &adaptive_pts})
      for (const auto& p : *set) csv << p.sampler << "," << p.seconds << "," << p.spp << "," << p.rel_mse << "," << p.learn_seconds << "\n";
    csv.close();

    // Error constants C = median of relMSE x render seconds (relMSE ~ C / t for unbiased Monte Carlo; the
    // median keeps one firefly-hit point from deciding). Speedup at the error classic reached with its
    // largest budget, learning included, and asymptotic (learning amortised).
    auto constant = [](const std::vector<Point>& pts) {
      std::vector<double> c;
      for (const auto& p : pts) c.push_back(p.rel_mse * (p.seconds - p.learn_seconds));
      std::sort(c.begin(), c.end());
      return c.size() % 2 ? c[c.size() / 2] : 0.5 * (c[c.size() / 2 - 1] + c[c.size() / 2]);
    };
    const double cc = constant(classic_pts), ca = constant(adaptive_pts);
    const double final_error = classic_pts.back().rel_mse;
    const double speedup = (cc / final_error) / (light.stats.seconds + ca / final_error);
    std::vector<double> per_sample;
    for (size_t i = 0; i < std::min(classic_pts.size(), adaptive_pts.size()); ++i)
      per_sample.push_back((adaptive_pts[i].seconds - adaptive_pts[i].learn_seconds) / classic_pts[i].seconds);
    std::sort(per_sample.begin(), per_sample.end());
    const Point& big = adaptive_pts.back();
    std::printf("SUMMARY %s: speedup %.2fx at classic's final error (learning included), asymptotic %.2fx; "
                "time per sample adaptive/classic %.2f; learning %.3f s = %.1f%% of the largest adaptive render; grid %.2f MB\n",
                label.c_str(), speedup, cc / ca, per_sample[per_sample.size() / 2], light.stats.seconds,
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
