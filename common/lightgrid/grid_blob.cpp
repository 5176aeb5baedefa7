#include "common/lightgrid/grid_blob.h"

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <stdexcept>

#include "common/util/byte_fields.h"
#include "common/util/sha256.h"

namespace envgrid {
namespace {

constexpr char kMagic[8] = {'E', 'N', 'V', 'G', 'R', 'I', 'D', 'B'};

// Header offsets (see proto/lightgrid_blob.md).
enum : size_t {
  kOffMagic = 0,
  kOffVersion = 8,
  kOffHeaderBytes = 12,
  kOffGridX = 16,
  kOffGridY = 20,
  kOffTilesU = 24,
  kOffTilesV = 28,
  kOffEnvW = 32,
  kOffEnvH = 36,
  kOffImageW = 40,
  kOffImageH = 44,
  kOffPaths = 48,
  kOffDepth = 56,
  kOffContribution = 60,
  kOffSeed = 64,
  kOffClassicFraction = 72,
  kOffMix = 80,
  kOffRotation = 88,
  kOffSceneDigest = 96,
  kOffEnvDigest = 128,
  kOffCameraDigest = 160,
  kOffPayloadBytes = 192,
  kOffPayloadDigest = 200,
  kOffNeighbourWeight = 232,
  kOffPoolHits = 240,
  kOffGi = 248,
  kOffCacheSampleSize = 252,
  kOffAutoFirstBounceHits = 256,
  kOffAutoAnsweredRecords = 264,
  kOffAutoAnswersPerSample = 272
};
constexpr uint32_t kGiAutoBit = 0x100;  // in the gi field: the frame asked gi = auto

}  // namespace

std::string camera_digest(const Camera& c, int width, int height) {
  char text[512];
  std::snprintf(text, sizeof text,
                "pos=%.9g,%.9g,%.9g fwd=%.9g,%.9g,%.9g up=%.9g,%.9g,%.9g right=%.9g,%.9g,%.9g yfov=%.9g size=%dx%d",
                c.position.x, c.position.y, c.position.z, c.forward.x, c.forward.y, c.forward.z, c.up.x, c.up.y, c.up.z,
                c.right.x, c.right.y, c.right.z, c.yfov, width, height);
  return sha256_hex(text, std::strlen(text));
}

namespace {

// The header's provenance fields (everything but the payload's size and digest).
void write_provenance(std::vector<uint8_t>& b, const GridProvenance& p) {
  std::memcpy(b.data() + kOffMagic, kMagic, 8);
  put_field<uint32_t>(b, kOffVersion, kGridBlobVersion);
  put_field<uint32_t>(b, kOffHeaderBytes, uint32_t(kGridBlobHeaderBytes));
  put_field<uint32_t>(b, kOffGridX, uint32_t(p.grid.x));
  put_field<uint32_t>(b, kOffGridY, uint32_t(p.grid.y));
  put_field<uint32_t>(b, kOffTilesU, uint32_t(p.tiles_u));
  put_field<uint32_t>(b, kOffTilesV, uint32_t(p.tiles_v));
  put_field<uint32_t>(b, kOffEnvW, uint32_t(p.env_width));
  put_field<uint32_t>(b, kOffEnvH, uint32_t(p.env_height));
  put_field<uint32_t>(b, kOffImageW, uint32_t(p.image_width));
  put_field<uint32_t>(b, kOffImageH, uint32_t(p.image_height));
  put_field<uint64_t>(b, kOffPaths, p.learn_paths);
  put_field<uint32_t>(b, kOffDepth, uint32_t(p.learn_max_depth));
  put_field<uint32_t>(b, kOffContribution, uint32_t(p.contribution));
  put_field<uint64_t>(b, kOffSeed, p.learn_seed);
  put_field<double>(b, kOffClassicFraction, p.classic_fraction);
  put_field<double>(b, kOffMix, p.defensive_mix);
  put_field<double>(b, kOffNeighbourWeight, p.neighbour_weight);
  put_field<double>(b, kOffPoolHits, p.pool_full_below_hits);
  put_field<double>(b, kOffRotation, p.env_rotation_degrees);
  put_field<uint32_t>(b, kOffGi, uint32_t(p.gi) | (p.gi_auto ? kGiAutoBit : 0));
  put_field<float>(b, kOffCacheSampleSize, p.lc_sample_size);
  put_digest_field(b, kOffSceneDigest, p.scene_digest);
  put_digest_field(b, kOffEnvDigest, p.env_digest);
  put_digest_field(b, kOffCameraDigest, p.camera_digest);
}

}  // namespace

std::string provenance_digest(const GridProvenance& p) {
  std::vector<uint8_t> b(kGridBlobHeaderBytes, 0);
  write_provenance(b, p);
  return sha256_hex(b.data(), b.size());
}

std::vector<uint8_t> serialize_grid_blob(const LightGrid& grid, const GridProvenance& p, const LightCache* cache) {
  if ((p.gi == GiMode::lightcache) != (cache != nullptr))
    throw std::invalid_argument("light-grid blob: a light cache must be given exactly when gi = lightcache");
  const size_t cells = size_t(grid.grid().cells());
  std::vector<uint8_t> section;
  if (cache) append_cache_section(section, *cache);
  // Modes, then the learned cells' CDF rows only (the others sample classic and have none).
  const std::vector<uint32_t>& rows = grid.cdf();
  const size_t payload = cells + rows.size() * 4 + section.size();
  std::vector<uint8_t> b(kGridBlobHeaderBytes + payload, 0);
  write_provenance(b, p);
  if (p.gi_auto) {
    if (p.gi_choice.mode != p.gi) throw std::invalid_argument("light-grid blob: gi differs from the auto choice");
    put_field<double>(b, kOffAutoFirstBounceHits, p.gi_choice.first_bounce_hits);
    put_field<double>(b, kOffAutoAnsweredRecords, p.gi_choice.answered_records);
    put_field<double>(b, kOffAutoAnswersPerSample, p.gi_choice.answers_per_sample);
  }
  put_field<uint32_t>(b, kOffGridX, uint32_t(grid.grid().x));
  put_field<uint32_t>(b, kOffGridY, uint32_t(grid.grid().y));
  put_field<uint64_t>(b, kOffPayloadBytes, uint64_t(payload));
  uint8_t* out = b.data() + kGridBlobHeaderBytes;
  std::memcpy(out, grid.modes().data(), cells);
  if (!rows.empty()) std::memcpy(out + cells, rows.data(), rows.size() * 4);
  if (!section.empty()) std::memcpy(out + cells + rows.size() * 4, section.data(), section.size());
  put_digest_field(b, kOffPayloadDigest, sha256_hex(b.data() + kGridBlobHeaderBytes, payload));
  return b;
}

LightGrid parse_grid_blob(const std::vector<uint8_t>& b, GridProvenance* out, const std::string& name,
                          LightCache* cache) {
  auto fail = [&](const std::string& why) -> void {
    throw std::runtime_error(name + ": light-grid blob refused: " + why);
  };
  if (b.size() < kGridBlobHeaderBytes)
    fail("truncated (" + std::to_string(b.size()) + " bytes, the header alone is " +
         std::to_string(kGridBlobHeaderBytes) + ")");
  if (std::memcmp(b.data(), kMagic, 8) != 0) fail("bad magic (not an envgrid light-grid blob)");
  const uint32_t version = get_field<uint32_t>(b, kOffVersion);
  if (version != kGridBlobVersion)
    fail("format version " + std::to_string(version) + " is not supported (this build reads " +
         std::to_string(kGridBlobVersion) + ")");
  if (get_field<uint32_t>(b, kOffHeaderBytes) != kGridBlobHeaderBytes) fail("unexpected header size");
  GridProvenance p;
  p.grid = {int(get_field<uint32_t>(b, kOffGridX)), int(get_field<uint32_t>(b, kOffGridY))};
  p.tiles_u = int(get_field<uint32_t>(b, kOffTilesU));
  p.tiles_v = int(get_field<uint32_t>(b, kOffTilesV));
  if (p.grid.x <= 0 || p.grid.y <= 0 || p.grid.x > 4096 || p.grid.y > 4096 || p.tiles_u <= 0 || p.tiles_v <= 0 ||
      p.tiles_u > 4096 || p.tiles_v > 4096)
    fail("grid or tile counts out of range");
  const uint64_t cells = uint64_t(p.grid.cells()), tiles = uint64_t(p.tiles_u) * uint64_t(p.tiles_v);
  const uint32_t gi_field = get_field<uint32_t>(b, kOffGi), gi = gi_field & ~kGiAutoBit;
  if (gi > 1) fail("unknown gi mode " + std::to_string(gi_field));
  const uint64_t payload = get_field<uint64_t>(b, kOffPayloadBytes);
  if (b.size() != kGridBlobHeaderBytes + payload)
    fail("truncated or padded: " + std::to_string(b.size()) + " bytes, expected " +
         std::to_string(kGridBlobHeaderBytes) + " + payload_bytes " + std::to_string(payload));
  if (payload < cells) fail("payload size " + std::to_string(payload) + " is smaller than the grid's cell modes");
  if (sha256_hex(b.data() + kGridBlobHeaderBytes, payload) != get_digest_field(b, kOffPayloadDigest))
    fail("payload checksum mismatch (corrupted)");
  // The modes say how many CDF rows follow: one per learned cell.
  const uint8_t* modes_at = b.data() + kGridBlobHeaderBytes;
  const uint64_t learned_cells = uint64_t(std::count(modes_at, modes_at + cells, uint8_t(CellMode::learned)));
  const uint64_t grid_payload = cells + learned_cells * tiles * 4;
  if (gi == 0 ? payload != grid_payload : payload <= grid_payload)
    fail("payload size " + std::to_string(payload) + " does not match the grid's " + std::to_string(cells) +
         " cells of which " + std::to_string(learned_cells) + " learned, x " + std::to_string(tiles) + " tiles" +
         (gi == 1 ? ", and a light-cache section" : ""));
  p.env_width = int(get_field<uint32_t>(b, kOffEnvW));
  p.env_height = int(get_field<uint32_t>(b, kOffEnvH));
  p.image_width = int(get_field<uint32_t>(b, kOffImageW));
  p.image_height = int(get_field<uint32_t>(b, kOffImageH));
  p.learn_paths = get_field<uint64_t>(b, kOffPaths);
  p.learn_max_depth = int(get_field<uint32_t>(b, kOffDepth));
  uint32_t contribution = get_field<uint32_t>(b, kOffContribution);
  if (contribution > 2) fail("unknown contribution mode " + std::to_string(contribution));
  p.contribution = LearnContribution(contribution);
  p.learn_seed = get_field<uint64_t>(b, kOffSeed);
  p.classic_fraction = get_field<double>(b, kOffClassicFraction);
  p.defensive_mix = get_field<double>(b, kOffMix);
  p.neighbour_weight = get_field<double>(b, kOffNeighbourWeight);
  p.pool_full_below_hits = get_field<double>(b, kOffPoolHits);
  p.env_rotation_degrees = get_field<double>(b, kOffRotation);
  p.gi = GiMode(gi);
  p.lc_sample_size = get_field<float>(b, kOffCacheSampleSize);
  p.gi_auto = (gi_field & kGiAutoBit) != 0;
  if (p.gi_auto) {
    p.gi_choice =
        gi_choice_from(get_field<double>(b, kOffAutoFirstBounceHits), get_field<double>(b, kOffAutoAnsweredRecords),
                       get_field<double>(b, kOffAutoAnswersPerSample));
    if (p.gi_choice.mode != p.gi)
      fail(std::string("gi ") + gi_name(p.gi) + " is not what its recorded auto choice gives (" + p.gi_choice.reason +
           ")");
  }
  p.scene_digest = get_digest_field(b, kOffSceneDigest);
  p.env_digest = get_digest_field(b, kOffEnvDigest);
  p.camera_digest = get_digest_field(b, kOffCameraDigest);
  std::vector<uint8_t> modes(modes_at, modes_at + cells);
  std::vector<uint32_t> rows(learned_cells * tiles);
  if (!rows.empty()) std::memcpy(rows.data(), modes_at + cells, rows.size() * 4);
  if (gi == 1) {
    try {
      LightCache parsed =
          parse_cache_section(b.data() + kGridBlobHeaderBytes + grid_payload, payload - grid_payload, name);
      if (cache) *cache = std::move(parsed);
    } catch (const std::exception& e) {
      fail(e.what());
    }
  }
  if (out) *out = p;
  try {
    return LightGrid(p.grid, int(tiles), std::move(modes), std::move(rows));
  } catch (const std::exception& e) {
    fail(e.what());
  }
  throw std::logic_error("unreachable");
}

void check_provenance(const GridProvenance& b, const GridProvenance& e, const std::string& name) {
  auto differ = [&](const std::string& field, const std::string& blob_value, const std::string& render_value) {
    throw std::runtime_error(name + ": light-grid blob refused: it was learned for " + field + " " + blob_value +
                             ", this render has " + render_value);
  };
  auto num = [](auto v) { return std::to_string(v); };
  if (b.scene_digest != e.scene_digest) differ("scene", b.scene_digest, e.scene_digest);
  if (b.env_digest != e.env_digest) differ("environment map", b.env_digest, e.env_digest);
  if (b.camera_digest != e.camera_digest)
    differ("camera (placement, fov, image size)", b.camera_digest, e.camera_digest);
  if (b.env_rotation_degrees != e.env_rotation_degrees)
    differ("env rotation", num(b.env_rotation_degrees), num(e.env_rotation_degrees));
  if (b.grid.x != e.grid.x || b.grid.y != e.grid.y)
    differ("grid", num(b.grid.x) + "x" + num(b.grid.y), num(e.grid.x) + "x" + num(e.grid.y));
  if (b.tiles_u != e.tiles_u || b.tiles_v != e.tiles_v)
    differ("tiles", num(b.tiles_u) + "x" + num(b.tiles_v), num(e.tiles_u) + "x" + num(e.tiles_v));
  if (b.env_width != e.env_width || b.env_height != e.env_height)
    differ("map size", num(b.env_width) + "x" + num(b.env_height), num(e.env_width) + "x" + num(e.env_height));
  if (b.image_width != e.image_width || b.image_height != e.image_height)
    differ("image size", num(b.image_width) + "x" + num(b.image_height),
           num(e.image_width) + "x" + num(e.image_height));
  if (b.learn_max_depth != e.learn_max_depth) differ("max depth", num(b.learn_max_depth), num(e.learn_max_depth));
  // A frame with gi = auto takes either choice, made for it (the blob says auto).
  if (b.gi_auto != e.gi_auto) differ("gi", b.gi_auto ? "auto" : gi_name(b.gi), e.gi_auto ? "auto" : gi_name(e.gi));
  if (!e.gi_auto && b.gi != e.gi) differ("gi", gi_name(b.gi), gi_name(e.gi));
  if (b.gi == GiMode::lightcache && b.lc_sample_size != e.lc_sample_size)
    differ("light-cache sample size", num(b.lc_sample_size), num(e.lc_sample_size));
  if (b.learn_paths != e.learn_paths) differ("prepass paths", num(b.learn_paths), num(e.learn_paths));
}

void write_file_bytes(const std::string& path, const std::vector<uint8_t>& bytes) {
  // Write to a temporary name and rename, so that a crash never leaves a half-written blob under the name.
  std::string tmp = path + ".tmp";
  {
    std::ofstream f(tmp, std::ios::binary);
    f.write(reinterpret_cast<const char*>(bytes.data()), std::streamsize(bytes.size()));
    if (!f) throw std::runtime_error(path + ": write failed");
  }
  std::filesystem::rename(tmp, path);
}

std::vector<uint8_t> read_file_bytes(const std::string& path, size_t max_bytes) {
  std::error_code ec;
  auto size = std::filesystem::file_size(path, ec);
  if (ec) throw std::runtime_error(path + ": cannot read (" + ec.message() + ")");
  if (size > max_bytes) throw std::runtime_error(path + ": file of " + std::to_string(size) + " bytes is too large");
  std::vector<uint8_t> b(size);
  std::ifstream f(path, std::ios::binary);
  f.read(reinterpret_cast<char*>(b.data()), std::streamsize(size));
  if (!f) throw std::runtime_error(path + ": read failed");
  return b;
}

}  // namespace envgrid
