// One part of a frame's learning, as the farm moves it (format: proto/learn_part.md): the integer sums of
// LearnPartial for a range of the frame's learning paths, stored sparsely (most cells and tiles learn
// nothing), with the digest of the provenance it was learned for. A merge adds the parts of all paths and
// finishes the grid: the same bits as one pass.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "common/lightgrid/grid_blob.h"
#include "common/lightgrid/learning.h"

namespace envgrid {

constexpr uint32_t kLearnPartVersion = 3;
constexpr size_t kLearnPartHeaderBytes = 192;

std::vector<uint8_t> serialize_learn_part(const LearnPartial& part, const GridProvenance& provenance);

// What a part's header says, checked for consistency (magic, version, sizes, checksum) but not against a
// frame: what the server can check without loading the scene and map.
struct LearnPartInfo {
  uint32_t cells = 0, tiles = 0;
  uint64_t total_paths = 0, path_begin = 0, path_end = 0;
  uint64_t radiance_offset = 0, radiance_bytes = 0;  // the paths' pixel estimates (0 bytes: not kept)
  std::string provenance_digest;
};
LearnPartInfo inspect_learn_part(const std::vector<uint8_t>& bytes, const std::string& name);

// The part's paths' estimates of their pixels (RGB floats, path order; empty when not kept), what the
// server counts in the image; throws naming `name` for a negative or non-finite value.
std::vector<float> learn_part_radiance(const std::vector<uint8_t>& bytes, const LearnPartInfo& info,
                                       const std::string& name);

// Throws std::runtime_error naming `name` and the problem (bad magic or version, truncation, an entry out
// of range or out of order, another frame's provenance, a path range outside the frame's).
LearnPartial parse_learn_part(const std::vector<uint8_t>& bytes, const GridProvenance& expected,
                              const std::string& name);

// The counts a part must match when no provenance is at hand (the server has the job, not the frame).
struct LearnPartShape {
  GridSize grid;
  int tiles = 0;
  uint64_t paths = 0;
  GiMode gi = GiMode::brute;
};
// parse_learn_part without the provenance check: sizes, counts, order and checksum only.
LearnPartial parse_learn_part_sums(const std::vector<uint8_t>& bytes, const LearnPartShape& expected,
                                   const std::string& name);

// Parses and adds serialised parts, in any order, round by round through the stopping rule (LearnRounds):
// the parts must cover the frame's paths from 0 exactly once, each inside one round, at least up to the
// round where learning stops (parts of later rounds are ignored). Throws naming the bad part, the gap or
// overlap, or the round learning had not finished.
LearnRounds merge_learn_parts(const std::vector<std::vector<uint8_t>>& parts, const std::vector<std::string>& names,
                              const GridProvenance& expected, const LearnSettings& settings, const EnvTiles& tiles);

// The server's question after the parts of whole rounds are in: does learning stop there (the same rule,
// on the same integers, as the merge)? Parts must share one provenance; throws as the merge does.
bool learning_stops_after(const std::vector<std::vector<uint8_t>>& parts, const LearnSettings& settings);

}  // namespace envgrid
