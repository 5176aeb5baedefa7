// `envgrid-worker render` (render_command.h): its CLI, drawn from the table of render options
// (common/farm/render_options.h), and the render of one frame or a range of frames.
#include "worker/render_command.h"

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>
#include <sstream>

#include "common/env/classic_env_sampler.h"
#include "common/farm/frame.h"
#include "common/farm/frame_params.h"
#include "common/farm/render_options.h"
#include "common/image/output_path.h"
#include "common/lightgrid/adaptive_light.h"
#include "common/render/camera_choice.h"
#include "common/render/prepass_pixels.h"
#include "common/render/renderer.h"
#include "common/scene/demo_scene.h"
#include "common/scene/gltf_loader.h"
#include "common/util/interrupt.h"
#include "common/util/log.h"
#include "common/util/progress.h"
#include "common/util/sha256.h"

namespace envgrid {

namespace {

// The prepass's camera paths counted in the image, when the job asks and this run traced them (or
// reused them with the previous frame's grid; a grid loaded with --load-grid brings none); the server
// does the same at assembly.
void count_prepass_samples(const LoadedFrame& frame, Image& image, ImageMetadata& meta) {
  if (frame.params.prepass_samples != "counted" || frame.light.prepass_radiance.empty()) return;
  const PrepassCount c = count_prepass(image, frame.light.prepass_radiance);
  log_info(
      "prepass samples counted",
      {{"paths", std::to_string(c.paths)}, {"pixels", std::to_string(c.pixels)}, {"weight", std::to_string(c.weight)}});
  meta.push_back(prepass_count_entry(c));
}
// CLI11's Range lets "nan" through (every comparison with NaN is false).
const CLI::Validator kFinite(
    [](std::string& text) {
      char* end = nullptr;
      double v = std::strtod(text.c_str(), &end);
      return std::isfinite(v) && end && *end == '\0' ? std::string() : "must be a finite number, got '" + text + "'";
    },
    "FINITE");
}  // namespace

FrameParams cli_frame_defaults() {
  FrameParams f;
  for (const RenderOption& row : render_options())
    std::visit(
        [&](auto member) {
          using M = decltype(member);
          if constexpr (std::is_same_v<M, int FrameParams::*>) {
            if (!std::isnan(row.cli_default)) f.*member = int(row.cli_default);
          } else if constexpr (std::is_same_v<M, double FrameParams::*>) {
            if (row.cli_float) f.*member = double(float(f.*member));
          } else if constexpr (std::is_same_v<M, uint64_t FrameParams::*>) {
            if (row.derived_default) f.*member = 0;
          }
        },
        row.field);
  return f;
}

namespace {

// The CLI's text of a text-given option at its default: "UxV" for a size pair; the vectors have none.
std::string default_text(const RenderOption& row, const FrameParams& f) {
  JobRequest r;
  r.frame = f;
  const auto v = option_value(row, r);
  return v.is_string() ? v.get<std::string>() : "";
}

std::string given_text(const RenderOptions& o, const RenderOption& row) {
  const auto it = o.text.find(row.name);
  return it != o.text.end() ? it->second : default_text(row, o.frame);
}

bool cli_bounded(const RenderOption& row) {
  const OptionBounds b = row.cli_bounds();
  return std::isfinite(b.lo) && std::isfinite(b.hi);
}

// A field bound with the CLI's type: a bounded count read as signed (so "-1" is refused by its range), a
// learning share read as a float; the default shown unless there is none (optional, derived or empty).
template <class V>
CLI::Option* add_field(CLI::App& cmd, const RenderOption& row, V& v) {
  CLI::Option* opt = nullptr;
  if constexpr (std::is_same_v<V, double>)
    opt =
        row.cli_float ? cmd.add_option<double, float>(row.flags, v, row.help) : cmd.add_option(row.flags, v, row.help);
  else if constexpr (std::is_same_v<V, uint64_t>)
    opt = cli_bounded(row) ? cmd.add_option<uint64_t, int64_t>(row.flags, v, row.help)
                           : cmd.add_option(row.flags, v, row.help);
  else opt = cmd.add_option(row.flags, v, row.help);
  bool shown = !row.derived_default;
  if constexpr (std::is_same_v<V, std::string>) shown = !v.empty();
  else if constexpr (!std::is_arithmetic_v<V>) shown = false;  // an optional
  if (!shown) return opt;
  if constexpr (std::is_same_v<V, double>)
    if (row.cli_float) return opt->default_str(CLI::detail::to_string(float(v)));  // as the float shows it
  return opt->capture_default_str();
}

CLI::Option* bind_option(CLI::App& cmd, RenderOptions& o, const RenderOption& row) {
  if (row.type == OptionType::frame_range) return cmd.add_option(row.flags, o.frames, row.help);
  if (row.type == OptionType::size_pair || row.type == OptionType::vec3) {
    std::string& t = o.text[row.name] = default_text(row, o.frame);
    CLI::Option* opt = cmd.add_option(row.flags, t, row.help);
    if (!t.empty()) opt->capture_default_str();
    return opt;
  }
  return std::visit(
      [&](auto member) -> CLI::Option* {
        using M = decltype(member);
        if constexpr (std::is_member_object_pointer_v<M> && !std::is_same_v<M, std::optional<Vec3> FrameParams::*>)
          return add_field(cmd, row, o.frame.*member);
        else throw std::logic_error(row.cli_name() + ": no field to bind");
      },
      row.field);
}

// The CLI's checks: its bounds (of the field's type, as CLI11 compares), allowed values, finiteness.
void add_checks(CLI::Option* opt, const RenderOption& row) {
  const OptionBounds b = row.cli_bounds();
  const bool floating = row.type == OptionType::number;
  if (cli_bounded(row)) {
    if (floating) opt->check(CLI::Range(b.lo, b.hi));
    else if (std::holds_alternative<uint64_t FrameParams::*>(row.field))
      opt->check(CLI::Range(int64_t(b.lo), int64_t(b.hi)));
    else opt->check(CLI::Range(int(b.lo), int(b.hi)));
  }
  if (row.type == OptionType::choice) opt->check(CLI::IsMember(row.values));
  if (floating) opt->check(kFinite);
}

}  // namespace

void add_render_options(CLI::App& cmd, RenderOptions& o) {
  cmd.add_option("scene", o.scene, "Scene file (.gltf or .glb)")->required();
  cmd.add_option("--env", o.env, "Equirectangular environment map (.hdr or .exr)")->required();
  cmd.add_option("-o,--output", o.output, "Output OpenEXR file")->required();
  cmd.add_option("--threads", o.threads, "Render threads (0 = all cores)")
      ->capture_default_str()
      ->check(CLI::Range(0, 1024));
  for (const RenderOption& row : render_options()) {
    CLI::Option* opt = bind_option(cmd, o, row);
    add_checks(opt, row);
    for (const std::string& other : row.excludes) opt->excludes(render_option(other).cli_name());
  }
  cmd.add_option("--save-grid", o.save_grid, "Write the learned light-grid blob to FILE (its SHA-256 is printed)");
  cmd.add_option("--load-grid", o.load_grid,
                 "Use the light-grid blob in FILE instead of learning (refused if it does not match)");
  cmd.add_option("--preview", o.preview, "Also write an sRGB PNG preview");
  cmd.add_option("--time-limit", o.time_limit,
                 "Seconds the render may take, loading and the prepass included: spp is lowered to fit")
      ->check(CLI::PositiveNumber);
  cmd.add_option("--samples-preview", o.samples_preview,
                 "Also write a PNG of the samples each pixel took (white: the most of the image)");
  cmd.add_option("--exposure", o.preview_exposure, "Preview exposure in stops")->capture_default_str()->check(kFinite);
  cmd.add_flag("--half", o.half, "Write half-float EXR channels (default: float)");
  cmd.add_flag("-q,--quiet", o.quiet, "No progress bar");
}

FrameParams frame_params_from(const RenderOptions& o) {
  FrameParams f = o.frame;
  for (const RenderOption& row : render_options()) {
    if (const auto* pair = std::get_if<SizePairField>(&row.field)) {
      std::tie(f.*pair->first, f.*pair->second) = parse_size_pair(given_text(o, row), row.cli_name());
    } else if (const auto* v = std::get_if<std::optional<Vec3> FrameParams::*>(&row.field)) {
      const std::string t = given_text(o, row);
      if (!t.empty()) f.** v = parse_vec3(t, row.cli_name().c_str());
    } else if (const auto* n = std::get_if<uint64_t FrameParams::*>(&row.field)) {
      if (row.derived_default && f.**n == 0) f.** n = row.derived_default(f);
    }
  }
  if (const std::string why = min_spp_refusal(f); !why.empty()) throw std::invalid_argument("--min-spp: " + why);
  return f;
}

namespace {

// The prepass of the previous frame of a range, reused by a frame whose learning inputs are the same
// (nothing moved between them: equal provenance).
struct ReusableGrid {
  std::vector<uint8_t> blob;
  std::string provenance;
  std::vector<float> prepass_radiance;  // its paths' pixel estimates: the same pixels, counted again (as the farm does)
};

// With a time limit, the spp that fits the time left since `start` at the frame's measured rate
// (frame.params.spp lowered, never raised); throws naming --time-limit when not one sample per pixel fits.
void fit_spp_to_time_limit(double limit, std::chrono::steady_clock::time_point start, LoadedFrame& frame, int threads) {
  const double rate = measure_samples_per_second(frame.job(), threads);
  const double spent = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const double pixels = double(frame.params.width) * frame.params.height;
  // 10 % kept back: the rate is measured on a few thousand samples, and the EXR still has to be written.
  const double fits = 0.9 * (limit - spent) * rate / pixels;
  if (!(fits >= 1))
    throw std::invalid_argument("--time-limit " + std::to_string(limit) + " s: loading and the prepass took " +
                                std::to_string(spent) + " s, and one sample per pixel needs about " +
                                std::to_string(pixels / rate / 0.9) + " s more");
  const int spp = int(std::min<double>(frame.params.spp, std::floor(fits)));
  log_info("time limit", {{"limit_seconds", std::to_string(limit)},
                          {"spent_seconds", std::to_string(spent)},
                          {"samples_per_second", std::to_string(rate)},
                          {"spp_asked", std::to_string(frame.params.spp)},
                          {"spp", std::to_string(spp)}});
  frame.params.spp = spp;
}

constexpr int kInterruptedExit = 130;  // 128 + SIGINT, as a shell reports a Ctrl-C

// An interrupted render's buckets so far, as OUT.partial.exr (never under the asked-for name, so a
// partial frame is not taken for a finished one), its EXR saying how much it holds.
int write_partial(const std::string& output, const Image& image, ImageMetadata meta, const FrameStats& stats,
                  bool half) {
  std::filesystem::path partial(output);
  partial.replace_extension(".partial.exr");
  const std::string done = std::to_string(stats.buckets_done) + " of " + std::to_string(stats.buckets_total);
  meta.push_back({"partial", done + " buckets"});
  write_or_keep(partial.string(), [&](const std::string& p) { write_exr(p, image, meta, half); });
  log_warn("interrupted", {{"buckets_done", std::to_string(stats.buckets_done)},
                           {"buckets_total", std::to_string(stats.buckets_total)},
                           {"partial", partial.string()}});
  std::fprintf(stderr, "interrupted: %s buckets rendered, partial image -> %s\n", done.c_str(), partial.c_str());
  return kInterruptedExit;
}

int render_one(const RenderOptions& o, const FrameParams& params, const FrameOutputs& out, ReusableGrid* reuse) {
  const std::string& output = out.exr;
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
        frame.light.prepass_radiance = reuse->prepass_radiance;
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
        frame.log_gi_choice();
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
        if (reuse) *reuse = {frame.light.blob, provenance, frame.light.prepass_radiance};
      }
    }
    if (o.time_limit > 0) fit_spp_to_time_limit(o.time_limit, t0, frame, o.threads);
    RenderJob job = frame.job();
    ProgressBar bar("render", mode);
    FrameStats stats;
    Image image = render_frame(job, params.bucket, o.threads, &stats,
                               [&](size_t done, size_t total) { bar.update(done, total); });
    bar.finish();
    ImageMetadata meta = frame.metadata(stats.seconds);
    if (o.time_limit > 0) meta.push_back({"timeLimit", std::to_string(o.time_limit)});
    if (stats.buckets_done == stats.buckets_total) count_prepass_samples(frame, image, meta);
    meta.push_back(estimated_rel_mse_entry(image));
    if (stats.buckets_done < stats.buckets_total) return write_partial(output, image, meta, stats, o.half);
    write_or_keep(output, [&](const std::string& path) { write_exr(path, image, meta, o.half); });
    if (frame.lightcache())
      log_info(
          "light cache lookups",
          {{"queries", std::to_string(stats.cache_queries)},
           {"answered", std::to_string(stats.cache_hits)},
           {"per_sample", std::to_string(double(stats.cache_hits) / double(std::max<uint64_t>(1, stats.samples)))}});
    if (!out.preview.empty())
      write_or_keep(out.preview, [&](const std::string& path) { write_preview_png(path, image, o.preview_exposure); });
    if (!out.samples_preview.empty())
      write_or_keep(out.samples_preview, [&](const std::string& path) { write_samples_png(path, image); });
    double sps = stats.samples / std::max(1e-9, stats.seconds), rps = stats.rays / std::max(1e-9, stats.seconds);
    std::printf(
        "render time %.3f s, %.3g samples/s, %.3g rays/s (%llu samples, %llu rays), estimated relMSE %s -> %s\n",
        stats.seconds, sps, rps, (unsigned long long)stats.samples, (unsigned long long)stats.rays,
        estimated_rel_mse_entry(image).second.c_str(), output.c_str());
    return 0;
  } catch (const Interrupted&) {
    log_warn("interrupted before rendering; nothing written", {{"output", output}});
    std::fprintf(stderr, "interrupted before rendering: nothing written\n");
    return kInterruptedExit;
  } catch (const std::exception& e) {
    log_error(e.what());
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
}

}  // namespace

FrameOutputs frame_outputs(const RenderOptions& o, std::optional<int> frame) {
  auto numbered = [&](const std::string& p) { return frame && !p.empty() ? frame_output_path(p, *frame) : p; };
  return {numbered(o.output), numbered(o.preview), numbered(o.samples_preview)};
}

void check_render_outputs(const RenderOptions& o, const FrameParams& params, const std::optional<FrameRange>& range) {
  // Per folder: the bytes its files need, and the first of them (prepare_output_path checks the folder
  // once; every other file only for being a folder).
  std::map<std::string, std::pair<std::string, uint64_t>> folders;  // folder -> its first file, bytes
  auto add = [&](const std::string& path, uint64_t bytes) {
    if (path.empty()) return;
    if (std::filesystem::is_directory(path))
      throw std::runtime_error("output " + path + ": is a folder, not a file name");
    auto& f = folders[std::filesystem::path(path).parent_path().string()];
    if (f.first.empty()) f.first = path;
    f.second += bytes;
  };
  const uint64_t exr = exr_size_bound(params.width, params.height), png = exr / 2;
  const std::vector<int> frames = range ? range->frames() : std::vector<int>{};
  for (size_t i = 0; i < std::max<size_t>(1, frames.size()); ++i) {
    const FrameOutputs out = frame_outputs(o, range ? std::optional<int>(frames[i]) : std::nullopt);
    if (i == 0) {  // a range's names differ only in their numbers
      check_output_extension(out.exr, ".exr");
      if (!out.preview.empty()) check_output_extension(out.preview, ".png", "preview");
      if (!out.samples_preview.empty()) check_output_extension(out.samples_preview, ".png", "samples preview");
    }
    add(out.exr, exr);
    add(out.preview, png);
    add(out.samples_preview, png);
  }
  add(o.save_grid, 0);
  for (const auto& [folder, f] : folders) prepare_output_path(f.first, f.second);
}

int run_render(const RenderOptions& o) {
  FrameParams params;
  std::optional<FrameRange> range;
  try {
    params = frame_params_from(o);
    if (!o.frames.empty()) range = parse_frame_range(o.frames, "--frames");
    check_render_outputs(o, params, range);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
  install_interrupt_handlers();
  if (!range) return render_one(o, params, frame_outputs(o, std::nullopt), nullptr);
  if (!o.save_grid.empty()) {
    std::fprintf(stderr, "error: --save-grid takes one frame; leave out --frames or --save-grid\n");
    return 1;
  }
  ReusableGrid reuse;
  for (int f : range->frames()) {
    FrameParams p = params;
    p.frame = f;
    const FrameOutputs out = frame_outputs(o, f);
    log_info("frame",
             {{"frame", std::to_string(f)}, {"time", std::to_string(*p.animation_time())}, {"output", out.exr}});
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
    auto count_differing = [](const std::vector<float>& x, const std::vector<float>& y) {
      size_t n = 0;
      for (size_t i = 0; i < x.size(); ++i) n += std::memcmp(&x[i], &y[i], sizeof(float)) != 0;
      return n;
    };
    if (const size_t differing = count_differing(ia.rgba, ib.rgba)) {
      std::printf("differ: %zu of %zu values\n", differing, ia.rgba.size());
      return 1;
    }
    // The noise channels too, where either image has them: an image without them differs from one with.
    if (ia.noise.empty() != ib.noise.empty()) {
      std::printf("differ: only %s has noise channels\n", ia.noise.empty() ? b.c_str() : a.c_str());
      return 1;
    }
    const size_t differing_noise =
        count_differing(ia.noise.samples, ib.noise.samples) + count_differing(ia.noise.error, ib.noise.error);
    if (differing_noise) {
      std::printf("differ: %zu of %zu noise-channel values\n", differing_noise, 2 * ia.noise.samples.size());
      return 1;
    }
    std::printf("identical: %dx%d%s\n", ia.width, ia.height, ia.noise.empty() ? "" : ", noise channels included");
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
