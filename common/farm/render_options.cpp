// The table of render options (render_options.h) and the grid key's inputs drawn from it.
#include "common/farm/render_options.h"

#include <map>
#include <stdexcept>

#include "common/lightgrid/grid_blob.h"

namespace envgrid {

using json = nlohmann::json;

namespace {

uint64_t derived_learn_paths(const FrameParams& f) { return default_learn_paths(f.width, f.height, f.spp); }

// The camera and the image: what it sees, its size, its samples.
std::vector<RenderOption> camera_and_image_rows() {
  using T = OptionType;
  using L = Learning;
  using F = FrameParams;
  return {
      {.name = "camera",
       .flags = "--camera",
       .type = T::text,
       .field = &F::camera,
       .help = "Scene camera by name or index (default: the first one)",
       .learning = L::yes},
      {.name = "look_from",
       .flags = "--look-from",
       .type = T::vec3,
       .field = &F::look_from,
       .help = "Camera position X,Y,Z (overrides the scene camera)",
       .learning = L::yes},
      {.name = "look_at",
       .flags = "--look-at",
       .type = T::vec3,
       .field = &F::look_at,
       .help = "Camera target X,Y,Z (with --look-from)",
       .learning = L::yes},
      {.name = "fov",
       .flags = "--fov",
       .type = T::number,
       .field = &F::fov,
       .help = "Vertical field of view in degrees (with --look-from or auto framing)",
       .learning = L::yes,
       .range = {0.01, 179}},
      {.name = "width",
       .flags = "--width",
       .type = T::integer,
       .field = &F::width,
       .help = "Image width in pixels",
       .learning = L::yes,
       .range = {1, 16384},
       .cli_range = OptionBounds{1, 65536}},
      {.name = "height",
       .flags = "--height",
       .type = T::integer,
       .field = &F::height,
       .help = "Image height in pixels",
       .learning = L::yes,
       .range = {1, 16384},
       .cli_range = OptionBounds{1, 65536}},
      {.name = "spp",
       .flags = "--spp",
       .type = T::integer,
       .field = &F::spp,
       .help = "Samples per pixel (with --noise-threshold: the most a pixel takes)",
       .range = {1, 1 << 20},
       .cli_range = OptionBounds{1, 1 << 24}},
      {.name = "noise_threshold",
       .flags = "--noise-threshold",
       .type = T::number,
       .field = &F::noise_threshold,
       .help = "Per-pixel adaptive sampling: a pilot sizes each pixel's samples for this relative error",
       .range = {1e-6, 1}},
      {.name = "min_spp",
       .flags = "--min-spp",
       .type = T::integer,
       .field = &F::min_spp,
       .help = "With --noise-threshold: each pixel's pilot and fewest samples (0 = spp / 8, at least 8)",
       .range = {0, 1 << 20},
       .cli_range = OptionBounds{0, 1 << 24}},
      {.name = "max_depth",
       .flags = "--max-depth",
       .type = T::integer,
       .field = &F::max_depth,
       .help = "Maximum bounces, as Blender's max bounces (0 = direct light only)",
       .learning = L::yes,
       .range = {0, 1024}},
      {.name = "seed",
       .flags = "--seed",
       .type = T::integer,
       .field = &F::seed,
       .help = "Random seed",
       .learning = L::yes,
       .range = {0, kUnbounded},
       .cli_range = OptionBounds{}},
  };
}

// The environment sampler, its tiles and grid, and how its learning runs.
std::vector<RenderOption> sampler_and_learning_rows() {
  using T = OptionType;
  using L = Learning;
  using F = FrameParams;
  return {
      {.name = "sampler",
       .flags = "--sampler",
       .type = T::choice,
       .field = &F::sampler,
       .help = "Environment sampler: classic (whole-map SAT) or adaptive (learned light grid)",
       .values = {"classic", "adaptive"}},
      {.name = "tiles",
       .flags = "--tiles",
       .type = T::size_pair,
       .field = SizePairField{&F::tiles_u, &F::tiles_v},
       .help = "Environment tiles UxV: U across the azimuth (map columns), V in elevation (rows)",
       .learning = L::yes,
       .form = "UxV"},
      {.name = "grid",
       .flags = "--grid",
       .type = T::size_pair,
       .field = SizePairField{&F::grid_x, &F::grid_y},
       .help = "Light grid cells XxY: X in azimuth around the camera, Y in polar angle",
       .learning = L::yes,
       .form = "XxY"},
      {.name = "learn_paths",
       .flags = "--lc-paths,--learn-paths",
       .type = T::integer,
       .field = &F::learn_paths,
       .help = "Prepass camera paths: learning and light cache (default 5 % of width x height x spp, in "
               "[16384, 1e6])",
       .learning = L::yes,
       .range = {1, 1e10},
       .cli_range = OptionBounds{1, double(int64_t(1) << 40)},
       .key = "learn",
       .derived_default = derived_learn_paths},
      {.name = "learn_contribution",
       .flags = "--learn-contribution",
       .type = T::choice,
       .field = &F::learn_contribution,
       .help = "What a learning sample adds: radiance, cosine or bsdf",
       .learning = L::yes,
       .values = {"radiance", "cosine", "bsdf"},
       .key = "learn"},
      {.name = "learn_classic_fraction",
       .flags = "--learn-classic-fraction",
       .type = T::number,
       .field = &F::learn_classic_fraction,
       .help = "Share of learning samples from the classic sampler (the rest: cosine around the normal)",
       .learning = L::yes,
       .range = {0, 1},
       .key = "learn",
       .cli_float = true},
      {.name = "learn_mix",
       .flags = "--learn-mix",
       .type = T::number,
       .field = &F::learn_mix,
       .help = "Defensive share of the classic tile distribution in every learned cell",
       .learning = L::yes,
       .range = {0, 1},
       .key = "learn",
       .cli_float = true},
  };
}

// The map, the farm's buckets, secondary GI, and the animation time.
std::vector<RenderOption> map_work_and_animation_rows() {
  using T = OptionType;
  using L = Learning;
  using F = FrameParams;
  return {
      {.name = "env_rotation",
       .flags = "--env-rotation",
       .type = T::number,
       .field = &F::env_rotation,
       .help = "Rotate the environment by DEG about +Y (right-handed)",
       .learning = L::yes,
       .range = {-1e6, 1e6},
       .cli_range = OptionBounds{},
       .key = "rotation"},
      {.name = "env_intensity",
       .flags = "--env-intensity",
       .type = T::number,
       .field = &F::env_intensity,
       .help = "Environment radiance multiplier",
       .learning = L::lightcache,
       .range = {0, 1e30}},
      {.name = "bucket",
       .flags = "--bucket",
       .type = T::integer,
       .field = &F::bucket,
       .help = "Bucket size in pixels",
       .range = {8, 4096},
       .cli_range = OptionBounds{1, 4096},
       .cli_default = 32},
      {.name = "gi",
       .flags = "--gi",
       .type = T::choice,
       .field = &F::gi,
       .help = "Secondary GI: brute (path tracing), lightcache (the prepass's cache answers bounces after the "
               "first) or auto (the prepass keeps its cache where it is expected to answer most first bounces)",
       .learning = L::yes,
       .values = {"brute", "lightcache", "auto"}},
      {.name = "prepass_samples",
       .flags = "--prepass-samples",
       .type = T::choice,
       .field = &F::prepass_samples,
       .help = "The prepass's camera paths: counted in the image (each pixel the inverse-variance weighted mean of "
               "its render and prepass samples) or discarded",
       .values = {"counted", "discarded"}},
      {.name = "lc_sample_size",
       .flags = "--lc-sample-size",
       .type = T::number,
       .field = &F::lc_sample_size,
       .help = "Light-cache cell size as a fraction of the image width at the point's distance",
       .learning = L::yes,
       .range = {1e-4, 1}},
      {.name = "fps",
       .flags = "--fps",
       .type = T::number,
       .field = &F::fps,
       .help = "Frames per second of --frame and --frames",
       .learning = L::pose,
       .range = {1e-3, 1e4}},
      {.name = "frame",
       .flags = "--frame",
       .type = T::integer,
       .field = &F::frame,
       .help = "Render the scene's animation at frame N (time N / fps)",
       .learning = L::pose,
       .range = {0, 10000000}},
      {.name = "time",
       .flags = "--time",
       .type = T::number,
       .field = &F::time,
       .help = "Render the scene's animation at SECONDS",
       .learning = L::pose,
       .range = {-1e9, 1e9},
       .cli_range = OptionBounds{},
       .excludes = {"frame"},
       .conflict = "give a frame or a time, not both"},
      {.name = "frames",
       .flags = "--frames",
       .type = T::frame_range,
       .field = std::monostate{},
       .help = "Render frames A-B[xSTEP], one EXR each ('#'s in --output: the padded frame number)",
       .learning = L::pose,
       .form = "N, A-B or A-BxSTEP",
       .excludes = {"frame", "time"},
       .conflict = "a range job takes its frames from 'frames'; leave out 'frame' and 'time'"},
  };
}

// Built once: the table's rows, in the job JSON's reading order.
std::vector<RenderOption> make_table() {
  std::vector<RenderOption> rows = camera_and_image_rows();
  for (auto part : {sampler_and_learning_rows(), map_work_and_animation_rows()})
    rows.insert(rows.end(), part.begin(), part.end());
  return rows;
}

json vec3_json(const Vec3& v) { return json::array({v.x, v.y, v.z}); }

// The value of a FrameParams field as JSON: null for an unset optional.
template <class V>
json field_json(const V& v) {
  return v;
}
template <class V>
json field_json(const std::optional<V>& v) {
  if (!v) return nullptr;
  if constexpr (std::is_same_v<V, Vec3>) return vec3_json(*v);
  else return *v;
}

// The grid key's value of a learning input: a size pair as [u, v], else the JSON value (null if unset).
json key_value(const RenderOption& o, const JobRequest& r) {
  if (const auto* pair = std::get_if<SizePairField>(&o.field))
    return json::array({r.frame.*pair->first, r.frame.*pair->second});
  return option_value(o, r);
}

bool in_grid_key(const RenderOption& o, const JobRequest& r) {
  if (o.learning == Learning::yes) return true;
  if (o.learning != Learning::lightcache || r.frame.gi == "brute") return false;
  // Not at the default: the keys of the jobs before it entered the key stay as they were.
  return option_value(o, r) != option_value(o, JobRequest{});
}

}  // namespace

std::string RenderOption::cli_name() const {
  const std::string all = flags;
  return all.substr(0, all.find(','));
}

const std::vector<RenderOption>& render_options() {
  static const std::vector<RenderOption> table = make_table();
  return table;
}

const RenderOption& render_option(const std::string& name) {
  for (const RenderOption& o : render_options())
    if (name == o.name) return o;
  throw std::out_of_range("no render option '" + name + "'");
}

json option_value(const RenderOption& o, const JobRequest& r) {
  if (o.type == OptionType::frame_range) return r.frames ? json(r.frames->text()) : json(nullptr);
  if (const auto* pair = std::get_if<SizePairField>(&o.field))
    return std::to_string(r.frame.*pair->first) + "x" + std::to_string(r.frame.*pair->second);
  return std::visit(
      [&](auto member) -> json {
        if constexpr (std::is_member_object_pointer_v<decltype(member)>) return field_json(r.frame.*member);
        else return nullptr;
      },
      o.field);
}

json grid_key_inputs(const JobRequest& r) {
  std::map<std::string, int> rows_per_key;
  for (const RenderOption& o : render_options()) ++rows_per_key[o.key ? o.key : o.name];
  json k = {{"scene", r.scene.files}, {"main", r.scene.main}, {"env", r.env}};
  for (const RenderOption& o : render_options()) {
    if (!in_grid_key(o, r)) continue;
    const std::string key = o.key ? o.key : o.name;
    if (rows_per_key[key] > 1) k[key].push_back(key_value(o, r));  // an array, in the table's order
    else k[key] = key_value(o, r);
  }
  k["blob_format"] = kGridBlobVersion;
  k["neighbour_weight"] = LearnSettings{}.neighbour_weight;
  k["pool_full_below_hits"] = LearnSettings{}.pool_full_below_hits;
  return k;
}

}  // namespace envgrid
