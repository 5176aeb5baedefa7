// The parameters of one frame, as the render command and the farm's job requests both give them.
// JSON in and out, with validation that names the field: unknown fields, wrong types and out-of-range
// values are refused (the contract is proto/openapi.yaml, schema JobRequest).
#pragma once
#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "common/lightgrid/learning.h"

namespace envgrid {

struct FrameParams {
  // Camera: a scene camera (name or index), or look_from/look_at, or automatic framing.
  std::string camera;
  std::optional<Vec3> look_from, look_at;
  float fov = 50;
  int width = 640, height = 480, spp = 16, max_depth = 8;
  uint64_t seed = 0;
  std::string sampler = "adaptive";  // classic | adaptive
  int tiles_u = 32, tiles_v = 16, grid_x = 100, grid_y = 50;
  uint64_t learn_paths = 1000000;
  std::string learn_contribution = "bsdf";
  double learn_classic_fraction = 0.5, learn_mix = 0.2;
  float env_rotation = 0, env_intensity = 1;
  int bucket = 64;
  // Secondary GI: brute (path tracing everywhere) or lightcache (the prepass's cache answers the bounces
  // after the first, LIGHTCACHE.md); learn_paths is then the prepass size of both.
  std::string gi = "brute";
  double lc_sample_size = 0.02;

  LearnSettings learn_settings() const;
};

struct SceneBundle {
  std::string main;                          // file name of the .gltf/.glb inside the bundle
  std::map<std::string, std::string> files;  // relative path -> SHA-256
};

struct JobRequest {
  SceneBundle scene;
  std::string env;       // SHA-256 of the map
  std::string env_name;  // file name, for display and its extension
  FrameParams frame;
  int priority = 0;
};

// Throws std::invalid_argument with a message naming the field ("spp: must be in [1, 1048576], got 0").
JobRequest job_request_from_json(const nlohmann::json& j);
nlohmann::json to_json(const JobRequest& r);
// A relative path that stays inside its bundle: no absolute path, no '..', no backslash, no scheme.
bool is_safe_bundle_path(const std::string& path);
bool is_sha256_hex(const std::string& s);
// Parses "AxB" (positive integers); throws std::invalid_argument naming `field`.
std::pair<int, int> parse_size_pair(const std::string& text, const std::string& field);

}  // namespace envgrid
