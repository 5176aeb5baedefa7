#include "worker/render_command.h"

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <sstream>

#include "common/env/classic_env_sampler.h"
#include "common/render/renderer.h"
#include "common/scene/demo_scene.h"
#include "common/scene/gltf_loader.h"
#include "common/util/log.h"
#include "common/util/progress.h"
#include "common/util/sha256.h"

namespace envgrid {

void add_render_options(CLI::App& cmd, RenderOptions& o) {
  cmd.add_option("scene", o.scene, "Scene file (.gltf or .glb)")->required();
  cmd.add_option("--env", o.env, "Equirectangular environment map (.hdr or .exr)")->required();
  cmd.add_option("-o,--output", o.output, "Output OpenEXR file")->required();
  cmd.add_option("--width", o.width, "Image width in pixels")->capture_default_str()->check(CLI::Range(1, 65536));
  cmd.add_option("--height", o.height, "Image height in pixels")->capture_default_str()->check(CLI::Range(1, 65536));
  cmd.add_option("--spp", o.spp, "Samples per pixel")->capture_default_str()->check(CLI::Range(1, 1 << 24));
  cmd.add_option("--max-depth", o.max_depth, "Maximum bounces, as Blender's max bounces (0 = direct light only)")
      ->capture_default_str()->check(CLI::Range(0, 1024));
  cmd.add_option("--seed", o.seed, "Random seed")->capture_default_str();
  cmd.add_option("--threads", o.threads, "Render threads (0 = all cores)")->capture_default_str()->check(CLI::Range(0, 1024));
  cmd.add_option("--bucket", o.bucket, "Bucket size in pixels")->capture_default_str()->check(CLI::Range(1, 4096));
  cmd.add_option("--camera", o.camera, "Scene camera by name or index (default: the first one)");
  cmd.add_option("--look-from", o.look_from, "Camera position X,Y,Z (overrides the scene camera)");
  cmd.add_option("--look-at", o.look_at, "Camera target X,Y,Z (with --look-from)");
  cmd.add_option("--fov", o.fov, "Vertical field of view in degrees (with --look-from or auto framing)")
      ->capture_default_str()->check(CLI::Range(0.01, 179.0));
  cmd.add_option("--env-rotation", o.env_rotation, "Rotate the environment by DEG about +Y (right-handed)")->capture_default_str();
  cmd.add_option("--env-intensity", o.env_intensity, "Environment radiance multiplier")->capture_default_str()->check(CLI::Range(0.0, 1e30));
  cmd.add_option("--sampler", o.sampler, "Environment sampler")->capture_default_str()->check(CLI::IsMember({"classic"}));
  cmd.add_option("--preview", o.preview, "Also write an sRGB PNG preview");
  cmd.add_option("--exposure", o.preview_exposure, "Preview exposure in stops")->capture_default_str();
  cmd.add_flag("--half", o.half, "Write half-float EXR channels (default: float)");
  cmd.add_flag("-q,--quiet", o.quiet, "No progress bar");
}

namespace {

Vec3 parse_vec3(const std::string& text, const char* option) {
  Vec3 v;
  char extra;
  if (std::sscanf(text.c_str(), "%f,%f,%f%c", &v.x, &v.y, &v.z, &extra) != 3 || !is_finite(v))
    throw std::runtime_error(std::string(option) + ": expected X,Y,Z, got '" + text + "'");
  return v;
}

Camera choose_camera(const Scene& scene, const RenderOptions& o) {
  const float fov = o.fov * kPi / 180.0f;
  if (!o.look_from.empty()) {
    Vec3 from = parse_vec3(o.look_from, "--look-from");
    Vec3 to = o.look_at.empty() ? (scene.bounds.empty() ? from + Vec3(0, 0, -1) : (scene.bounds.lo + scene.bounds.hi) * 0.5f)
                                : parse_vec3(o.look_at, "--look-at");
    if (length(to - from) <= 0) throw std::runtime_error("--look-at: the target equals the camera position");
    return Camera::look_at(from, to, fov);
  }
  if (!o.camera.empty()) {
    for (const auto& c : scene.cameras)
      if (c.name == o.camera) return c;
    char* end = nullptr;
    long idx = std::strtol(o.camera.c_str(), &end, 10);
    if (end && *end == 0 && idx >= 0 && idx < long(scene.cameras.size())) return scene.cameras[idx];
    std::string names;
    for (size_t i = 0; i < scene.cameras.size(); ++i) names += (i ? ", " : "") + std::to_string(i) + ":" + scene.cameras[i].name;
    throw std::runtime_error("--camera: no camera '" + o.camera + "' in " + scene.source_path +
                             " (cameras: " + (names.empty() ? "none" : names) + ")");
  }
  if (!scene.cameras.empty()) return scene.cameras[0];
  if (scene.bounds.empty()) return Camera::look_at({0, 0, 0}, {0, 0, -1}, fov);
  // Automatic framing: the bounding sphere fills the vertical field of view, seen from the front-up-right.
  Vec3 center = (scene.bounds.lo + scene.bounds.hi) * 0.5f;
  float radius = 0.5f * length(scene.bounds.hi - scene.bounds.lo);
  float distance = radius / std::sin(0.5f * fov) * 1.05f;
  Vec3 dir = normalize(Vec3(0.35f, 0.3f, 1.0f));
  log_info("no camera in the scene: framing its bounds", {{"distance", std::to_string(distance)}});
  return Camera::look_at(center + dir * distance, center, fov);
}

}  // namespace

int run_render(const RenderOptions& o) {
  try {
    auto t0 = std::chrono::steady_clock::now();
    SceneLoadStats load_stats;
    auto scene = load_gltf_scene(o.scene, &load_stats);
    EnvironmentMap env = EnvironmentMap::load(o.env, o.env_rotation, o.env_intensity);
    ClassicEnvSampler classic(env);
    const std::string env_digest = sha256_file(o.env);
    double load_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    log_info("loaded", {{"scene", o.scene}, {"triangles", std::to_string(scene->triangle_count)},
                        {"instances", std::to_string(load_stats.instances)},
                        {"prototypes", std::to_string(load_stats.prototypes)},
                        {"env", o.env}, {"env_size", std::to_string(env.width()) + "x" + std::to_string(env.height())},
                        {"seconds", std::to_string(load_seconds)}});

    RenderJob job;
    job.scene = scene.get();
    job.camera = choose_camera(*scene, o);
    job.env = &env;
    job.classic = &classic;
    job.sampler = SamplerKind::classic;
    job.width = o.width;
    job.height = o.height;
    job.spp = o.spp;
    job.seed = o.seed;
    job.path.max_depth = o.max_depth;

    ProgressBar bar("render", o.quiet ? ProgressBar::Mode::silent
                                       : isatty(STDERR_FILENO) ? ProgressBar::Mode::bar : ProgressBar::Mode::log);
    FrameStats stats;
    Image image = render_frame(job, o.bucket, o.threads, &stats, [&](size_t done, size_t total) { bar.update(done, total); });
    bar.finish();

    ImageMetadata meta = {{"spp", std::to_string(o.spp)},
                          {"seed", std::to_string(o.seed)},
                          {"sampler", sampler_name(job.sampler)},
                          {"maxDepth", std::to_string(o.max_depth)},
                          {"renderSeconds", std::to_string(stats.seconds)},
                          {"rendererVersion", ENVGRID_VERSION},
                          {"sceneDigest", scene->digest},
                          {"envDigest", env_digest},
                          {"envRotation", std::to_string(o.env_rotation)},
                          {"envIntensity", std::to_string(o.env_intensity)}};
    write_exr(o.output, image, meta, o.half);
    if (!o.preview.empty()) write_preview_png(o.preview, image, o.preview_exposure);
    double sps = stats.samples / std::max(1e-9, stats.seconds), rps = stats.rays / std::max(1e-9, stats.seconds);
    std::printf("render time %.3f s, %.3g samples/s, %.3g rays/s (%llu samples, %llu rays) -> %s\n", stats.seconds, sps, rps,
                (unsigned long long)stats.samples, (unsigned long long)stats.rays, o.output.c_str());
    return 0;
  } catch (const std::exception& e) {
    log_error(e.what());
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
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
