#include "common/lightgrid/learn_part_blob.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>
#include <type_traits>

#include "common/util/byte_fields.h"
#include "common/util/sha256.h"

namespace envgrid {
namespace {

constexpr char kMagic[8] = {'E', 'N', 'V', 'G', 'L', 'R', 'N', 'P'};

// Header offsets (proto/learn_part.md).
enum : size_t {
  kOffMagic = 0,
  kOffVersion = 8,
  kOffHeaderBytes = 12,
  kOffCells = 16,
  kOffTiles = 20,
  kOffTotalPaths = 24,
  kOffBegin = 32,
  kOffEnd = 40,
  kOffVertices = 48,
  kOffShadow = 56,
  kOffRays = 64,
  kOffSaturated = 72,
  kOffHitEntries = 80,
  kOffValueEntries = 88,
  kOffSeconds = 96,
  kOffProvenance = 104,
  kOffPayloadDigest = 136,
  kOffCacheBytes = 168,
  kOffRadianceBytes = 176
};
constexpr size_t kRadianceBytesPerPath = 12;  // float32 RGB
constexpr size_t kEntryBytes = 12;            // u32 index, u64 value

// The non-zero entries of v[begin, end), in index order.
template <class Values>
void put_entries(std::vector<uint8_t>& b, size_t& off, const Values& v, size_t begin, size_t end) {
  for (size_t i = begin; i < end; ++i)
    if (v[i]) {
      put_field<uint32_t>(b, off, uint32_t(i));
      put_field<uint64_t>(b, off + 4, v[i]);
      off += kEntryBytes;
    }
}

uint64_t nonzero(const uint64_t* v, size_t n) {
  return uint64_t(std::count_if(v, v + n, [](uint64_t x) { return x != 0; }));
}

// The values' rows of cells with hits (the others hold no values and are not read).
template <class F>
void for_each_hit_row(const LearnPartial& part, F&& row) {
  const size_t T = part.hits.empty() ? 0 : part.values.size() / part.hits.size();
  for (size_t c = 0; c < part.hits.size(); ++c)
    if (part.hits[c] != 0) row(c * T, (c + 1) * T);
}

}  // namespace

std::vector<uint8_t> serialize_learn_part(const LearnPartial& part, const GridProvenance& p) {
  const uint64_t hit_entries = nonzero(part.hits.data(), part.hits.size());
  uint64_t value_entries = 0;
  for_each_hit_row(part, [&](size_t begin, size_t end) { value_entries += nonzero(&part.values[begin], end - begin); });
  std::vector<uint8_t> cache;
  if (p.gi == GiMode::lightcache) append_sums_section(cache, part.cache);
  std::vector<uint8_t> b(kLearnPartHeaderBytes + size_t(hit_entries + value_entries) * kEntryBytes, 0);
  std::memcpy(b.data() + kOffMagic, kMagic, 8);
  put_field<uint32_t>(b, kOffVersion, kLearnPartVersion);
  put_field<uint32_t>(b, kOffHeaderBytes, uint32_t(kLearnPartHeaderBytes));
  put_field<uint32_t>(b, kOffCells, uint32_t(part.hits.size()));
  put_field<uint32_t>(b, kOffTiles, uint32_t(part.hits.empty() ? 0 : part.values.size() / part.hits.size()));
  put_field<uint64_t>(b, kOffTotalPaths, p.learn_paths);
  put_field<uint64_t>(b, kOffBegin, part.path_begin);
  put_field<uint64_t>(b, kOffEnd, part.path_end);
  put_field<uint64_t>(b, kOffVertices, part.vertices);
  put_field<uint64_t>(b, kOffShadow, part.shadow_rays);
  put_field<uint64_t>(b, kOffRays, part.rays);
  put_field<uint64_t>(b, kOffSaturated, part.saturated);
  put_field<uint64_t>(b, kOffHitEntries, hit_entries);
  put_field<uint64_t>(b, kOffValueEntries, value_entries);
  put_field<double>(b, kOffSeconds, part.seconds);
  put_digest_field(b, kOffProvenance, provenance_digest(p));
  size_t off = kLearnPartHeaderBytes;
  put_entries(b, off, part.hits, 0, part.hits.size());
  for_each_hit_row(part, [&](size_t begin, size_t end) { put_entries(b, off, part.values, begin, end); });
  b.insert(b.end(), cache.begin(), cache.end());
  put_field<uint64_t>(b, kOffCacheBytes, uint64_t(cache.size()));
  // Each path's estimate of its pixel, when kept: the server counts them in the image (prepass_pixels.h).
  const size_t radiance_bytes = part.path_radiance.size() * sizeof(float);
  if (radiance_bytes != 0 && radiance_bytes != size_t(part.path_end - part.path_begin) * kRadianceBytesPerPath)
    throw std::invalid_argument("serialize_learn_part: path radiance for " +
                                std::to_string(part.path_radiance.size() / 3) + " paths in a part of " +
                                std::to_string(part.path_end - part.path_begin));
  const size_t radiance_at = b.size();
  b.resize(b.size() + radiance_bytes);
  for (size_t i = 0; i < part.path_radiance.size(); ++i)
    put_field<float>(b, radiance_at + i * sizeof(float), part.path_radiance[i]);
  put_field<uint64_t>(b, kOffRadianceBytes, uint64_t(radiance_bytes));
  put_digest_field(b, kOffPayloadDigest,
                   sha256_hex(b.data() + kLearnPartHeaderBytes, b.size() - kLearnPartHeaderBytes));
  return b;
}

LearnPartInfo inspect_learn_part(const std::vector<uint8_t>& b, const std::string& name) {
  auto fail = [&](const std::string& why) { throw std::runtime_error(name + ": learning part refused: " + why); };
  if (b.size() < kLearnPartHeaderBytes)
    fail("truncated (" + std::to_string(b.size()) + " bytes, the header alone is " +
         std::to_string(kLearnPartHeaderBytes) + ")");
  if (std::memcmp(b.data(), kMagic, 8) != 0) fail("bad magic (not an envgrid learning part)");
  if (get_field<uint32_t>(b, kOffVersion) != kLearnPartVersion)
    fail("format version " + std::to_string(get_field<uint32_t>(b, kOffVersion)) +
         " is not supported (this build reads " + std::to_string(kLearnPartVersion) + ")");
  if (get_field<uint32_t>(b, kOffHeaderBytes) != kLearnPartHeaderBytes) fail("unexpected header size");
  LearnPartInfo info;
  info.cells = get_field<uint32_t>(b, kOffCells);
  info.tiles = get_field<uint32_t>(b, kOffTiles);
  if (info.cells == 0 || info.tiles == 0 || uint64_t(info.cells) * info.tiles > (uint64_t(1) << 28))
    fail("grid or tile counts out of range");
  const uint64_t hit_entries = get_field<uint64_t>(b, kOffHitEntries),
                 value_entries = get_field<uint64_t>(b, kOffValueEntries);
  const uint64_t cache_bytes = get_field<uint64_t>(b, kOffCacheBytes),
                 radiance_bytes = get_field<uint64_t>(b, kOffRadianceBytes);
  if (hit_entries > info.cells || value_entries > uint64_t(info.cells) * info.tiles || cache_bytes > b.size() ||
      radiance_bytes > b.size() ||
      b.size() != kLearnPartHeaderBytes + (hit_entries + value_entries) * kEntryBytes + cache_bytes + radiance_bytes)
    fail("truncated or padded: " + std::to_string(b.size()) + " bytes for " + std::to_string(hit_entries) + " + " +
         std::to_string(value_entries) + " entries, " + std::to_string(cache_bytes) + " bytes of light cache and " +
         std::to_string(radiance_bytes) + " of path radiance");
  if (sha256_hex(b.data() + kLearnPartHeaderBytes, b.size() - kLearnPartHeaderBytes) !=
      get_digest_field(b, kOffPayloadDigest))
    fail("payload checksum mismatch (corrupted)");
  info.total_paths = get_field<uint64_t>(b, kOffTotalPaths);
  info.path_begin = get_field<uint64_t>(b, kOffBegin);
  info.path_end = get_field<uint64_t>(b, kOffEnd);
  if (info.path_begin >= info.path_end || info.path_end > info.total_paths)
    fail("path range [" + std::to_string(info.path_begin) + ", " + std::to_string(info.path_end) +
         ") is not a part of " + std::to_string(info.total_paths) + " learning paths");
  if (radiance_bytes != 0 && radiance_bytes != (info.path_end - info.path_begin) * kRadianceBytesPerPath)
    fail(std::to_string(radiance_bytes) + " bytes of path radiance for " +
         std::to_string(info.path_end - info.path_begin) + " paths (12 bytes each, or none)");
  info.radiance_offset = b.size() - radiance_bytes;
  info.radiance_bytes = radiance_bytes;
  info.provenance_digest = get_digest_field(b, kOffProvenance);
  return info;
}

std::vector<float> learn_part_radiance(const std::vector<uint8_t>& b, const LearnPartInfo& info,
                                       const std::string& name) {
  std::vector<float> radiance(size_t(info.radiance_bytes / sizeof(float)));
  for (size_t i = 0; i < radiance.size(); ++i) {
    radiance[i] = get_field<float>(b, size_t(info.radiance_offset) + i * sizeof(float));
    // A path's estimate is finite and not negative (learning drops a non-finite one).
    if (!(radiance[i] >= 0 && std::isfinite(radiance[i])))
      throw std::runtime_error(name + ": learning part refused: path " + std::to_string(info.path_begin + i / 3) +
                               "'s radiance " + std::to_string(radiance[i]) + " is negative or not finite");
  }
  return radiance;
}

LearnPartial parse_learn_part(const std::vector<uint8_t>& b, const GridProvenance& expected, const std::string& name) {
  if (inspect_learn_part(b, name).provenance_digest != provenance_digest(expected))
    throw std::runtime_error(name +
                             ": learning part refused: learned for another frame (scene, map, camera, image "
                             "size or learning parameters differ)");
  return parse_learn_part_sums(
      b, LearnPartShape{expected.grid, expected.tiles_u * expected.tiles_v, expected.learn_paths, expected.gi}, name);
}

LearnPartial parse_learn_part_sums(const std::vector<uint8_t>& b, const LearnPartShape& expected,
                                   const std::string& name) {
  auto fail = [&](const std::string& why) { throw std::runtime_error(name + ": learning part refused: " + why); };
  const LearnPartInfo info = inspect_learn_part(b, name);
  const uint64_t cells = uint64_t(expected.grid.cells()), tiles = uint64_t(expected.tiles);
  if (info.cells != cells || info.tiles != tiles || info.total_paths != expected.paths)
    fail("grid, tile or path counts differ from the frame's");
  const uint64_t hit_entries = get_field<uint64_t>(b, kOffHitEntries),
                 value_entries = get_field<uint64_t>(b, kOffValueEntries);
  LearnPartial part;
  part.path_begin = info.path_begin;
  part.path_end = info.path_end;
  part.vertices = get_field<uint64_t>(b, kOffVertices);
  part.shadow_rays = get_field<uint64_t>(b, kOffShadow);
  part.rays = get_field<uint64_t>(b, kOffRays);
  part.saturated = get_field<uint64_t>(b, kOffSaturated);
  part.seconds = get_field<double>(b, kOffSeconds);
  if (!(part.seconds >= 0 && part.seconds < 1e9)) fail("seconds out of range");
  part.hits.assign(size_t(cells), 0);
  part.values = ZeroedArray<uint64_t>(size_t(cells * tiles));
  size_t off = kLearnPartHeaderBytes;
  auto read_entries = [&](auto& into, uint64_t n, const char* what) {
    constexpr bool kValues = std::is_same_v<std::decay_t<decltype(into)>, ZeroedArray<uint64_t>>;
    int64_t last = -1;
    for (uint64_t i = 0; i < n; ++i, off += kEntryBytes) {
      const uint32_t index = get_field<uint32_t>(b, off);
      const uint64_t value = get_field<uint64_t>(b, off + 4);
      if (int64_t(index) <= last || index >= into.size() || value == 0)
        fail(std::string(what) + " entry " + std::to_string(i) + " (index " + std::to_string(index) +
             ") is out of range, out of order or zero");
      // Learning adds to a cell's hits with every value it adds: pooling reads only cells with hits.
      if (kValues && part.hits[index / tiles] == 0)
        fail("value entry " + std::to_string(i) + " (index " + std::to_string(index) + ") is in cell " +
             std::to_string(index / tiles) + ", which has no hits");
      into[index] = value;
      last = index;
    }
  };
  read_entries(part.hits, hit_entries, "hit");
  read_entries(part.values, value_entries, "value");
  const uint64_t cache_bytes = get_field<uint64_t>(b, kOffCacheBytes);
  if ((expected.gi == GiMode::lightcache) != (cache_bytes > 0))
    fail(expected.gi == GiMode::lightcache ? "the frame has gi = lightcache but the part carries no light-cache sums"
                                           : "the part carries light-cache sums but the frame has gi = brute");
  if (cache_bytes > 0) {
    try {
      part.cache = parse_sums_section(b.data() + off, size_t(cache_bytes), name);
    } catch (const std::exception& e) {
      fail(e.what());
    }
  }
  part.path_radiance = learn_part_radiance(b, info, name);
  return part;
}

namespace {

// The parts in path order, added round by round through the stopping rule until it stops or the parts
// end (not an error here: the server asks this after every round). parse(i) parses part i.
template <class Parse>
LearnRounds add_up_rounds(const std::vector<std::vector<uint8_t>>& parts, const std::vector<std::string>& names,
                          uint64_t total_paths, const LearnSettings& settings, int tile_count, const Parse& parse,
                          uint64_t* covered_out) {
  if (parts.empty()) throw std::runtime_error("no learning parts to merge");
  auto name_of = [&](size_t i) { return i < names.size() ? names[i] : "part " + std::to_string(i); };
  // Parts in path order; each must lie inside one round (the server splits rounds, never across them).
  std::vector<std::pair<uint64_t, size_t>> order;
  const uint64_t round_paths = learn_round_paths(total_paths);
  for (size_t i = 0; i < parts.size(); ++i) {
    const LearnPartInfo info = inspect_learn_part(parts[i], name_of(i));
    if (round_paths > 0 && info.path_begin / round_paths != (info.path_end - 1) / round_paths)
      throw std::runtime_error(name_of(i) + ": learning part refused: paths [" + std::to_string(info.path_begin) +
                               ", " + std::to_string(info.path_end) + ") span more than one learning round");
    order.push_back({info.path_begin, i});
  }
  std::sort(order.begin(), order.end());
  LearnRounds rounds(settings, tile_count);
  LearnPartial round;
  bool round_open = false;
  uint64_t covered = 0;
  for (size_t k = 0; k < order.size() && !rounds.done(); ++k) {
    const size_t i = order[k].second;
    LearnPartial part = parse(i, name_of(i));
    if (part.path_begin != covered)
      throw std::runtime_error(
          "learning parts do not cover the frame's paths once: " +
          (part.path_begin > covered
               ? "paths [" + std::to_string(covered) + ", " + std::to_string(part.path_begin) + ") are missing"
               : "paths from " + std::to_string(part.path_begin) + " are learned twice"));
    covered = part.path_end;
    if (!round_open) {
      round = std::move(part);
      round_open = true;
    } else {
      round.add(part);  // sums and counters; the range grows by the part
      round.path_end = part.path_end;
    }
    if (round.path_end == learn_round_begin(total_paths, rounds.rounds() + 1)) {
      rounds.add_round(round);
      round_open = false;
    }
  }
  *covered_out = covered;
  return rounds;
}

}  // namespace

LearnRounds merge_learn_parts(const std::vector<std::vector<uint8_t>>& parts, const std::vector<std::string>& names,
                              const GridProvenance& expected, const LearnSettings& settings, const EnvTiles& tiles) {
  uint64_t covered = 0;
  LearnRounds rounds = add_up_rounds(
      parts, names, expected.learn_paths, settings, tiles.count(),
      [&](size_t i, const std::string& name) { return parse_learn_part(parts[i], expected, name); }, &covered);
  if (!rounds.done())
    throw std::runtime_error("learning parts end at path " + std::to_string(covered) + " of " +
                             std::to_string(expected.learn_paths) + ", before learning converged (round " +
                             std::to_string(rounds.rounds()) + " of " +
                             std::to_string(learn_round_count(expected.learn_paths)) + ")");
  return rounds;
}

bool learning_stops_after(const std::vector<std::vector<uint8_t>>& parts, const LearnSettings& settings) {
  const std::string digest = parts.empty() ? "" : inspect_learn_part(parts[0], "part 0").provenance_digest;
  uint64_t covered = 0;
  const LearnPartShape expected{settings.grid, settings.tiles_u * settings.tiles_v, settings.paths, settings.gi};
  const LearnRounds rounds = add_up_rounds(
      parts, {}, settings.paths, settings, expected.tiles,
      [&](size_t i, const std::string& name) {
        if (inspect_learn_part(parts[i], name).provenance_digest != digest)
          throw std::runtime_error(name + ": learning part refused: learned for another frame than part 0");
        return parse_learn_part_sums(parts[i], expected, name);
      },
      &covered);
  return rounds.done();
}

}  // namespace envgrid
