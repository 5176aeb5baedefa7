// The learned light grid as one immutable, versioned blob, named by its SHA-256 (format: proto/lightgrid_blob.md).
// The header says what the grid was learned for, so a worker can refuse a blob that does not match its task.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "common/lightcache/gi_choice.h"
#include "common/lightgrid/learning.h"
#include "common/lightgrid/light_grid.h"

namespace envgrid {

constexpr uint32_t kGridBlobVersion = 7;
constexpr size_t kGridBlobHeaderBytes = 288;

// What a grid was learned for. Two provenances match when every field is equal.
struct GridProvenance {
  GridSize grid;
  int tiles_u = 0, tiles_v = 0;
  int env_width = 0, env_height = 0;
  int image_width = 0, image_height = 0;
  uint64_t learn_paths = 0;
  int learn_max_depth = 0;
  LearnContribution contribution = LearnContribution::bsdf;
  uint64_t learn_seed = 0;
  double classic_fraction = 0, defensive_mix = 0, neighbour_weight = 0, pool_full_below_hits = 0;
  double env_rotation_degrees = 0;
  GiMode gi = GiMode::brute;  // lightcache: the blob also carries the frame's light cache
  float lc_sample_size = 0;   // the cache's sample size (0 with gi = brute)
  bool gi_auto = false;       // the frame asked --gi auto: the prepass chose gi
  GiChoice gi_choice;         // with gi_auto, what the prepass chose and why: an outcome, not compared, not digested
  std::string scene_digest, env_digest, camera_digest;  // 64 hex characters each
};

// SHA-256 of the camera's placement, field of view and the image size, as canonical text.
std::string camera_digest(const Camera& camera, int width, int height);

// SHA-256 of the provenance as the blob header writes it: names "what this was learned for" in one value
// (a learning part carries it, so that parts of different frames are never added together).
std::string provenance_digest(const GridProvenance& provenance);

// With gi = lightcache the cache is a section after the grid (proto/lightgrid_blob.md), covered by the
// payload digest, so the farm broadcasts and caches both as one content-addressed blob.
std::vector<uint8_t> serialize_grid_blob(const LightGrid& grid, const GridProvenance& provenance,
                                         const LightCache* cache = nullptr);
// Throws std::runtime_error naming the problem (bad magic, version, truncation, checksum, inconsistent sizes).
// `cache` receives the light cache when the blob carries one.
LightGrid parse_grid_blob(const std::vector<uint8_t>& bytes, GridProvenance* provenance,
                          const std::string& name = "blob", LightCache* cache = nullptr);
// Throws std::runtime_error naming the first field that differs ("blob was learned for scene X, this render is Y").
void check_provenance(const GridProvenance& blob, const GridProvenance& expected, const std::string& name = "blob");

void write_file_bytes(const std::string& path, const std::vector<uint8_t>& bytes);
std::vector<uint8_t> read_file_bytes(const std::string& path, size_t max_bytes = size_t(1) << 31);

}  // namespace envgrid
