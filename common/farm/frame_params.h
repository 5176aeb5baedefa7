// The parameters of one frame, as the render command and the farm's job requests both give them.
// JSON in and out, with validation that names the field: unknown fields, wrong types and out-of-range
// values are refused (the contract is proto/openapi.yaml, schema JobRequest).
#pragma once
#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "common/lightgrid/learning.h"

namespace envgrid {

// Each field is an option of the table in render_options.h (its JSON field, CLI flags, bounds, help,
// learning or not); the defaults are these. A new field needs its row there and its property in
// proto/openapi.yaml (tests/unit/test_render_options.cpp checks that they agree).
struct FrameParams {
  // Camera: a scene camera (name or index), or look_from/look_at, or automatic framing.
  std::string camera;
  std::optional<Vec3> look_from, look_at;
  float fov = 50;
  int width = 640, height = 480, spp = 16, max_depth = 8;
  // Per-pixel adaptive sampling (RenderJob::noise_threshold): unset renders spp everywhere.
  std::optional<double> noise_threshold;
  int min_spp = 0;
  uint64_t seed = 0;
  std::string sampler = "adaptive";  // classic | adaptive
  int tiles_u = 32, tiles_v = 16, grid_x = 100, grid_y = 50;
  uint64_t learn_paths = 1000000;
  std::string learn_contribution = "bsdf";
  double learn_classic_fraction = 0.5, learn_mix = 0.2;
  float env_rotation = 0, env_intensity = 1;
  int bucket = 64;
  // Secondary GI: brute (path tracing everywhere), lightcache (the prepass's cache answers the bounces
  // after the first, docs/method/lightcache.md) or auto (the light-cache prepass, whose cache is kept
  // only where it pays: common/lightcache/gi_choice.h); learn_paths is then the prepass size of all.
  std::string gi = "auto";
  double lc_sample_size = 0.02;
  // The prepass's camera paths: counted in the image (common/render/prepass_pixels.h) or discarded.
  // Counted only in the frame whose prepass ran (not one that reused or cached its grid).
  std::string prepass_samples = "counted";
  // Animation (common/scene/animation.h): a frame number (time = frame / fps) or a time in seconds;
  // neither: the scene's rest pose. A frame range is the job's (JobRequest::frames).
  std::optional<int> frame;
  std::optional<double> time;
  double fps = 24;

  LearnSettings learn_settings() const;
  std::optional<double> animation_time() const;
};

// Empty, or why min_spp cannot be: above spp while a noise threshold is given (the caller names the field).
std::string min_spp_refusal(const FrameParams& f);

// Frames first..last every step (Deadline's "1-120x2"); a job over a range renders each as a frame.
struct FrameRange {
  int first = 0, last = 0, step = 1;
  std::vector<int> frames() const;
  std::string text() const;  // "1-120x2"
};
// Parses "N", "A-B" or "A-BxS" (A <= B, S >= 1, at most kMaxFrames frames); throws std::invalid_argument
// naming `field`.
FrameRange parse_frame_range(const std::string& text, const std::string& field);
constexpr int kMaxFramesPerJob = 100000;
// A frame's output file: the first run of '#' in `pattern` becomes the frame number zero-padded to its
// length ("out.####.exr" -> "out.0007.exr"); without one, ".NNNN" goes before the extension.
std::string frame_output_path(const std::string& pattern, int frame);
// The EXR metadata of a frame's animation time ("frame", "fps", "time"), empty for a still: the local
// render and the farm's assembly write the same.
std::vector<std::pair<std::string, std::string>> animation_metadata(const FrameParams& params);
// The EXR metadata of per-pixel adaptive sampling ("noiseThreshold", "minSpp": spp is then the most a
// pixel takes), empty without a threshold; the local render and the farm's assembly write the same.
std::vector<std::pair<std::string, std::string>> adaptive_sampling_metadata(const FrameParams& params);

struct SceneBundle {
  std::string main;                          // file name of the .gltf/.glb inside the bundle
  std::map<std::string, std::string> files;  // relative path -> SHA-256
};

struct JobRequest {
  SceneBundle scene;
  std::string env;       // SHA-256 of the map
  std::string env_name;  // file name, for display and its extension
  FrameParams frame;
  std::optional<FrameRange> frames;  // unset: one frame (frame.frame / frame.time, or the rest pose)
  int priority = 0;
  // The frame numbers the job renders, in order; a still job renders one, numbered 0.
  std::vector<int> frame_numbers() const { return frames ? frames->frames() : std::vector<int>{0}; }
  // The frame's parameters: frame.frame = `number` for a range job, the request's own for a still.
  FrameParams frame_params(int number) const;
};

// A request that its schema (proto/openapi.yaml) admits but that cannot be carried out: a bundle path
// that leaves the bundle, a main file that is not among the files, a range out of order. The server
// answers 422 for these and 400 for what the schema itself refuses, so the two agree.
struct UnprocessableRequest : std::invalid_argument {
  using std::invalid_argument::invalid_argument;
};

// Throws std::invalid_argument with a message naming the field ("spp: must be in [1, 1048576], got 0"),
// UnprocessableRequest where the schema admits the value.
JobRequest job_request_from_json(const nlohmann::json& j);
nlohmann::json to_json(const JobRequest& r);
// A relative path that stays inside its bundle: no absolute path, no '..', no backslash, no scheme.
bool is_safe_bundle_path(const std::string& path);
bool is_sha256_hex(const std::string& s);
// Parses "AxB" (positive integers); throws std::invalid_argument naming `field`.
std::pair<int, int> parse_size_pair(const std::string& text, const std::string& field);

}  // namespace envgrid
