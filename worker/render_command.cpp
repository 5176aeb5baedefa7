#include "worker/render_command.h"

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <sstream>

#include "common/env/classic_env_sampler.h"
#include "common/farm/frame.h"
#include "common/farm/frame_params.h"
#include "common/lightgrid/adaptive_light.h"
#include "common/render/camera_choice.h"
#include "common/render/renderer.h"
#include "common/scene/demo_scene.h"
#include "common/scene/gltf_loader.h"
#include "common/util/log.h"
#include "common/util/progress.h"
#include "common/util/sha256.h"

namespace envgrid {

namespace {
// CLI11's Range lets "nan" through (every comparison with NaN is false).
const CLI::Validator kFinite(
    [](std::string& text) {
      char* end = nullptr;
      double v = std::strtod(text.c_str(), &end);
      return std::isfinite(v) && end && *end == '\0' ? std::string() : "must be a finite number, got '" + text + "'";
    },
    "FINITE");
}  // namespace

void add_render_options(CLI::App& cmd, RenderOptions& o) {
  cmd.add_option("scene", o.scene, "Scene file (.gltf or .glb)")->required();
  cmd.add_option("--env", o.env, "Equirectangular environment map (.hdr or .exr)")->required();
  cmd.add_option("-o,--output", o.output, "Output OpenEXR file")->required();
  cmd.add_option("--width", o.width, "Image width in pixels")->capture_default_str()->check(CLI::Range(1, 65536));
  cmd.add_option("--height", o.height, "Image height in pixels")->capture_default_str()->check(CLI::Range(1, 65536));
  cmd.add_option("--spp", o.spp, "Samples per pixel")->capture_default_str()->check(CLI::Range(1, 1 << 24));
  cmd.add_option("--max-depth", o.max_depth, "Maximum bounces, as Blender's max bounces (0 = direct light only)")
      ->capture_default_str()
      ->check(CLI::Range(0, 1024));
  cmd.add_option("--seed", o.seed, "Random seed")->capture_default_str();
  cmd.add_option("--threads", o.threads, "Render threads (0 = all cores)")
      ->capture_default_str()
      ->check(CLI::Range(0, 1024));
  cmd.add_option("--bucket", o.bucket, "Bucket size in pixels")->capture_default_str()->check(CLI::Range(1, 4096));
  cmd.add_option("--camera", o.camera, "Scene camera by name or index (default: the first one)");
  cmd.add_option("--look-from", o.look_from, "Camera position X,Y,Z (overrides the scene camera)");
  cmd.add_option("--look-at", o.look_at, "Camera target X,Y,Z (with --look-from)");
  cmd.add_option("--fov", o.fov, "Vertical field of view in degrees (with --look-from or auto framing)")
      ->capture_default_str()
      ->check(CLI::Range(0.01, 179.0))
      ->check(kFinite);
  cmd.add_option("--env-rotation", o.env_rotation, "Rotate the environment by DEG about +Y (right-handed)")
      ->capture_default_str()
      ->check(kFinite);
  cmd.add_option("--env-intensity", o.env_intensity, "Environment radiance multiplier")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1e30))
      ->check(kFinite);
  cmd.add_option("--sampler", o.sampler,
                 "Environment sampler: classic (whole-map SAT) or adaptive (learned light grid)")
      ->capture_default_str()
      ->check(CLI::IsMember({"classic", "adaptive"}));
  cmd.add_option("--tiles", o.tiles, "Environment tiles UxV: U across the azimuth (map columns), V in elevation (rows)")
      ->capture_default_str();
  cmd.add_option("--grid", o.grid, "Light grid cells XxY: X in azimuth around the camera, Y in polar angle")
      ->capture_default_str();
  cmd.add_option(
         "--gi", o.gi,
         "Secondary GI: brute (path tracing) or lightcache (the prepass's cache answers bounces after the first)")
      ->capture_default_str()
      ->check(CLI::IsMember({"brute", "lightcache"}));
  cmd.add_option("--lc-sample-size", o.lc_sample_size,
                 "Light-cache cell size as a fraction of the image width at the point's distance")
      ->capture_default_str()
      ->check(CLI::Range(1e-4, 1.0))
      ->check(kFinite);
  cmd.add_option("--lc-paths,--learn-paths", o.learn_paths,
                 "Prepass camera paths: learning and light cache (default 5 % of width x height x spp, in "
                 "[16384, 1e6])")
      ->check(CLI::Range(int64_t(1), int64_t(1) << 40));
  cmd.add_option("--learn-contribution", o.learn_contribution, "What a learning sample adds: radiance, cosine or bsdf")
      ->capture_default_str()
      ->check(CLI::IsMember({"radiance", "cosine", "bsdf"}));
  cmd.add_option("--learn-classic-fraction", o.learn_classic_fraction,
                 "Share of learning samples from the classic sampler (the rest: cosine around the normal)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0))
      ->check(kFinite);
  cmd.add_option("--learn-mix", o.learn_mix, "Defensive share of the classic tile distribution in every learned cell")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0))
      ->check(kFinite);
  cmd.add_option("--save-grid", o.save_grid, "Write the learned light-grid blob to FILE (its SHA-256 is printed)");
  cmd.add_option("--load-grid", o.load_grid,
                 "Use the light-grid blob in FILE instead of learning (refused if it does not match)");
  cmd.add_option("--preview", o.preview, "Also write an sRGB PNG preview");
  cmd.add_option("--exposure", o.preview_exposure, "Preview exposure in stops")->capture_default_str()->check(kFinite);
  cmd.add_option("--frame", o.frame, "Render the scene's animation at frame N (time N / fps)")
      ->check(CLI::Range(0, 10000000));
  cmd.add_option("--time", o.time, "Render the scene's animation at SECONDS")->check(kFinite)->excludes("--frame");
  cmd.add_option("--fps", o.fps, "Frames per second of --frame and --frames")
      ->capture_default_str()
      ->check(CLI::Range(1e-3, 1e4))
      ->check(kFinite);
  cmd.add_option("--frames", o.frames,
                 "Render frames A-B[xSTEP], one EXR each ('#'s in --output: the padded frame number)")
      ->excludes("--frame")
      ->excludes("--time");
  cmd.add_flag("--half", o.half, "Write half-float EXR channels (default: float)");
  cmd.add_flag("-q,--quiet", o.quiet, "No progress bar");
}

FrameParams frame_params_from(const RenderOptions& o) {
  FrameParams f;
  f.camera = o.camera;
  if (!o.look_from.empty()) f.look_from = parse_vec3(o.look_from, "--look-from");
  if (!o.look_at.empty()) f.look_at = parse_vec3(o.look_at, "--look-at");
  f.fov = o.fov;
  f.width = o.width;
  f.height = o.height;
  f.spp = o.spp;
  f.max_depth = o.max_depth;
  f.seed = o.seed;
  f.sampler = o.sampler;
  std::tie(f.tiles_u, f.tiles_v) = parse_size_pair(o.tiles, "--tiles");
  std::tie(f.grid_x, f.grid_y) = parse_size_pair(o.grid, "--grid");
  f.learn_paths = o.learn_paths > 0 ? uint64_t(o.learn_paths) : default_learn_paths(o.width, o.height, o.spp);
  f.learn_contribution = o.learn_contribution;
  f.learn_classic_fraction = o.learn_classic_fraction;
  f.learn_mix = o.learn_mix;
  f.env_rotation = o.env_rotation;
  f.env_intensity = o.env_intensity;
  f.bucket = o.bucket;
  f.gi = o.gi;
  f.lc_sample_size = o.lc_sample_size;
  f.frame = o.frame;
  f.time = o.time;
  f.fps = o.fps;
  return f;
}

namespace {

// The prepass of the previous frame of a range, reused by a frame whose learning inputs are the same
// (nothing moved between them: equal provenance).
struct ReusableGrid {
  std::vector<uint8_t> blob;
  std::string provenance;
};

int render_one(const RenderOptions& o, const FrameParams& params, const std::string& output, ReusableGrid* reuse) {
  try {
    auto t0 = std::chrono::steady_clock::now();
    LoadedFrame frame = LoadedFrame::load(o.scene, o.env, params);
    double load_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    log_info("loaded", {{"scene", o.scene},
                        {"triangles", std::to_string(frame.scene->triangle_count)},
                        {"instances", std::to_string(frame.load_stats.instances)},
                        {"prototypes", std::to_string(frame.load_stats.prototypes)},
                        {"env", o.env},
                        {"env_size", std::to_string(frame.env->width()) + "x" + std::to_string(frame.env->height())},
                        {"seconds", std::to_string(load_seconds)}});
    const auto mode = o.quiet                 ? ProgressBar::Mode::silent
                      : isatty(STDERR_FILENO) ? ProgressBar::Mode::bar
                                              : ProgressBar::Mode::log;
    const std::string provenance = frame.needs_prepass() ? provenance_digest(frame.expected_provenance()) : "";
    if (frame.needs_prepass()) {
      if (!o.load_grid.empty()) {
        frame.use_blob(read_file_bytes(o.load_grid), o.load_grid);
        log_info("loaded light grid", {{"file", o.load_grid}, {"sha256", frame.light.blob_digest}});
      } else if (reuse && !reuse->blob.empty() && reuse->provenance == provenance) {
        frame.use_blob(reuse->blob, "the previous frame's light grid");
        log_info("reused the previous frame's light grid (nothing moved)",
                 {{"frame", params.frame ? std::to_string(*params.frame) : "-"}, {"sha256", frame.light.blob_digest}});
      } else {
        ProgressBar bar("learn", mode);
        frame.learn(o.threads, [&](size_t d, size_t t) { bar.update(d, t); });
        bar.finish();
        const LearnStats& st = frame.light.stats;
        log_info(
            "learned light grid",
            {{"paths", std::to_string(frame.params.learn_paths)},
             {"rounds", std::to_string(st.rounds) + "/" + std::to_string(learn_round_count(frame.params.learn_paths))},
             {"classic_cells", std::to_string(st.classic_cells)},
             {"seconds", std::to_string(st.seconds)},
             {"learned_cells",
              std::to_string(st.learned_cells) + "/" + std::to_string(frame.params.grid_x * frame.params.grid_y)},
             {"median_lit_samples_per_cell", std::to_string(st.median_hits)},
             {"shadow_rays", std::to_string(st.shadow_rays)},
             {"saturated", std::to_string(st.saturated)},
             {"grid_bytes", std::to_string(frame.light.grid->memory_bytes())}});
        if (frame.light.cache) {
          const LightCache& c = *frame.light.cache;
          log_info("light cache", {{"cells", std::to_string(c.entries().size())},
                                   {"records", std::to_string(c.sums().records)},
                                   {"saturated", std::to_string(c.sums().saturated)},
                                   {"memory_bytes", std::to_string(c.memory_bytes())},
                                   {"blob_bytes", std::to_string(frame.light.blob.size())}});
        }
        if (!o.save_grid.empty()) {
          write_file_bytes(o.save_grid, frame.light.blob);
          std::printf("light grid: %s (%zu bytes, sha256 %s)\n", o.save_grid.c_str(), frame.light.blob.size(),
                      frame.light.blob_digest.c_str());
        }
        if (reuse) *reuse = {frame.light.blob, provenance};
      }
    }
    RenderJob job = frame.job();
    ProgressBar bar("render", mode);
    FrameStats stats;
    Image image =
        render_frame(job, o.bucket, o.threads, &stats, [&](size_t done, size_t total) { bar.update(done, total); });
    bar.finish();
    write_exr(output, image, frame.metadata(stats.seconds), o.half);
    if (frame.lightcache())
      log_info(
          "light cache lookups",
          {{"queries", std::to_string(stats.cache_queries)},
           {"answered", std::to_string(stats.cache_hits)},
           {"per_sample", std::to_string(double(stats.cache_hits) / double(std::max<uint64_t>(1, stats.samples)))}});
    if (!o.preview.empty()) write_preview_png(o.preview, image, o.preview_exposure);
    double sps = stats.samples / std::max(1e-9, stats.seconds), rps = stats.rays / std::max(1e-9, stats.seconds);
    std::printf("render time %.3f s, %.3g samples/s, %.3g rays/s (%llu samples, %llu rays) -> %s\n", stats.seconds, sps,
                rps, (unsigned long long)stats.samples, (unsigned long long)stats.rays, output.c_str());
    return 0;
  } catch (const std::exception& e) {
    log_error(e.what());
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
}

}  // namespace

int run_render(const RenderOptions& o) {
  FrameParams params;
  std::optional<FrameRange> range;
  try {
    params = frame_params_from(o);
    if (!o.frames.empty()) range = parse_frame_range(o.frames, "--frames");
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
  if (!range) return render_one(o, params, o.output, nullptr);
  if (!o.save_grid.empty()) {
    std::fprintf(stderr, "error: --save-grid takes one frame; leave out --frames or --save-grid\n");
    return 1;
  }
  ReusableGrid reuse;
  for (int f : range->frames()) {
    FrameParams p = params;
    p.frame = f;
    const std::string out = frame_output_path(o.output, f);
    log_info("frame", {{"frame", std::to_string(f)}, {"time", std::to_string(*p.animation_time())}, {"output", out}});
    if (int rc = render_one(o, p, out, &reuse); rc != 0) return rc;
  }
  return 0;
}

int run_image_diff(const std::string& a, const std::string& b) {
  try {
    Image ia = read_image(a), ib = read_image(b);
    if (ia.width != ib.width || ia.height != ib.height) {
      std::printf("differ: sizes %dx%d and %dx%d\n", ia.width, ia.height, ib.width, ib.height);
      return 1;
    }
    size_t differing = 0;
    for (size_t i = 0; i < ia.rgba.size(); ++i) differing += std::memcmp(&ia.rgba[i], &ib.rgba[i], sizeof(float)) != 0;
    if (differing) {
      std::printf("differ: %zu of %zu values\n", differing, ia.rgba.size());
      return 1;
    }
    std::printf("identical: %dx%d\n", ia.width, ia.height);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 2;
  }
}

int run_make_demo(const std::string& dir) {
  try {
    std::string path = write_demo_scene(dir);
    std::printf("wrote %s and %s\n", path.c_str(), (std::filesystem::path(dir) / "sky.exr").c_str());
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
}

}  // namespace envgrid
