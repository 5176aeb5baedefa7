#include "common/lightcache/light_cache.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>

#include "common/util/byte_fields.h"

namespace envgrid {

const char* gi_name(GiMode m) { return m == GiMode::lightcache ? "lightcache" : "brute"; }

GiMode parse_gi(const std::string& name) {
  if (name == "brute") return GiMode::brute;
  if (name == "lightcache") return GiMode::lightcache;
  throw std::invalid_argument("gi: '" + name + "' is not one of brute, lightcache");
}

CacheFixedPoint CacheFixedPoint::for_frame(double unit, uint64_t paths, int records_per_path) {
  CacheFixedPoint f;
  f.unit = unit > 0 && std::isfinite(unit) ? unit : 1.0;
  const double max_records = std::max(1.0, double(paths) * double(std::max(1, records_per_path)));
  f.cap = uint64_t(std::min(18446744073709551615.0 / max_records, 9.0e18));
  return f;
}

uint64_t CacheFixedPoint::encode(double v, bool* saturated) const {
  if (!(v > 0)) return 0;
  const double x = v / unit * kScale;
  if (x >= double(cap)) {
    *saturated = true;
    return cap;
  }
  return uint64_t(x);
}

void LightCacheSums::add(const LightCacheSums& o) {
  std::vector<CacheEntry> merged;
  merged.reserve(entries.size() + o.entries.size());
  size_t i = 0, j = 0;
  while (i < entries.size() || j < o.entries.size()) {
    if (j == o.entries.size() || (i < entries.size() && entries[i].key < o.entries[j].key)) {
      merged.push_back(entries[i++]);
    } else if (i == entries.size() || o.entries[j].key < entries[i].key) {
      merged.push_back(o.entries[j++]);
    } else {
      CacheEntry e = entries[i++];
      const CacheEntry& f = o.entries[j++];
      for (int w = 0; w < kCacheWindows; ++w)
        for (int c = 0; c < 3; ++c)
          e.sum[w][c] += f.sum[w][c];  // cannot wrap: every record was capped for the whole run
      e.count += f.count;
      merged.push_back(e);
    }
  }
  entries = std::move(merged);
  records += o.records;
  saturated += o.saturated;
  read_counts.add(o.read_counts);
}

void CacheRecordMap::add(const CacheKey& key, const uint64_t value[kCacheWindows][3]) {
  if (2 * (used_ + 1) > slots_.size()) grow();
  const size_t mask = slots_.size() - 1;
  size_t slot = size_t(key.hash()) & mask;
  while (slots_[slot].count != 0 && !(slots_[slot].key == key)) slot = (slot + 1) & mask;
  CacheEntry& e = slots_[slot];
  if (e.count == 0) {
    e.key = key;
    ++used_;
  }
  for (int w = 0; w < kCacheWindows; ++w)
    for (int c = 0; c < 3; ++c) e.sum[w][c] += value[w][c];
  ++e.count;
  ++records;
}

void CacheRecordMap::grow() {
  std::vector<CacheEntry> old = std::move(slots_);
  slots_.assign(std::max<size_t>(4096, 2 * old.size()), CacheEntry{});
  const size_t mask = slots_.size() - 1;
  for (const CacheEntry& e : old) {
    if (e.count == 0) continue;
    size_t slot = size_t(e.key.hash()) & mask;
    while (slots_[slot].count != 0) slot = (slot + 1) & mask;
    slots_[slot] = e;
  }
}

void CacheRecordMap::drain_into(LightCacheSums& sums) {
  LightCacheSums mine;
  mine.entries.reserve(used_);
  for (const CacheEntry& e : slots_)
    if (e.count != 0) mine.entries.push_back(e);
  std::sort(mine.entries.begin(), mine.entries.end(),
            [](const CacheEntry& a, const CacheEntry& b) { return a.key < b.key; });
  mine.records = records;
  mine.saturated = saturated;
  mine.read_counts = read_counts;
  sums.add(mine);
  slots_.clear();
  slots_.shrink_to_fit();
  used_ = 0;
  records = saturated = 0;
  read_counts = {};
}

LightCache::LightCache(LightCacheSums sums, CacheGeometry geometry, CacheFixedPoint fixed, LightCacheSettings settings)
    : sums_(std::move(sums)), geometry_(geometry), fixed_(fixed), settings_(settings) {
  if (sums_.entries.size() >= (size_t(1) << 31)) throw std::invalid_argument("light cache: too many cells");
  size_t size = 16;
  while (size < 2 * sums_.entries.size()) size *= 2;
  table_.assign(size, 0);
  mask_ = size - 1;
  for (size_t i = 0; i < sums_.entries.size(); ++i) {
    uint64_t slot = sums_.entries[i].key.hash() & mask_;
    while (table_[slot]) slot = (slot + 1) & mask_;
    table_[slot] = uint32_t(i + 1);
  }
}

const CacheEntry* LightCache::find(const CacheKey& key) const {
  if (table_.empty()) return nullptr;
  for (uint64_t slot = key.hash() & mask_;; slot = (slot + 1) & mask_) {
    const uint32_t t = table_[slot];
    if (!t) return nullptr;
    const CacheEntry& e = sums_.entries[t - 1];
    if (e.key == key) return &e;
  }
}

bool LightCache::lookup(const Scene& scene, Vec3 p, Vec3 n, float size, int window, float u1, float u2,
                        Vec3& irradiance, uint64_t* shadow_rays) const {
  if (window < 0 || window >= kCacheWindows) return false;
  const Frame f = Frame::from_normal(n);
  const Vec3 q = p + f.t * ((u1 - 0.5f) * size) + f.b * ((u2 - 0.5f) * size);
  // The side bits as seen from the real point (the jittered one may be inside or behind geometry).
  const CacheKey k = geometry_.with_side(scene, geometry_.key(q, n), p, n, shadow_rays);
  const CacheEntry* e = find(k);
  if (!e || e->count < settings_.min_samples) return false;
  const double inv = 1.0 / double(e->count);
  for (int c = 0; c < 3; ++c) irradiance[c] = float(fixed_.decode(double(e->sum[window][c]) * inv));
  return true;
}

// ---- bytes ----

namespace {

constexpr char kCacheMagic[8] = {'E', 'N', 'V', 'G', 'L', 'C', 'S', '1'};
constexpr char kSumsMagic[8] = {'E', 'N', 'V', 'G', 'L', 'C', 'P', '2'};
constexpr size_t kEntryBytes = 16 + kCacheWindows * 24 + 8;              // key, sums, count: 96
constexpr size_t kCacheHeaderBytes = 8 + 8 + 8 + 5 * 4 + 5 * 4 + 3 * 8;  // 88
constexpr size_t kSumsHeaderBytes = 8 + 5 * 8;

void put_entries(std::vector<uint8_t>& b, size_t off, const std::vector<CacheEntry>& entries) {
  for (const CacheEntry& e : entries) {
    put_field<int32_t>(b, off, e.key.ix);
    put_field<int32_t>(b, off + 4, e.key.iy);
    put_field<int32_t>(b, off + 8, e.key.iz);
    put_field<int16_t>(b, off + 12, e.key.level);
    b[off + 14] = e.key.normal;
    b[off + 15] = e.key.side;
    for (int w = 0; w < kCacheWindows; ++w)
      for (int c = 0; c < 3; ++c) put_field<uint64_t>(b, off + 16 + 24 * w + 8 * c, e.sum[w][c]);
    put_field<uint64_t>(b, off + 16 + 24 * kCacheWindows, e.count);
    off += kEntryBytes;
  }
}

std::vector<CacheEntry> get_entries(const std::vector<uint8_t>& b, size_t off, uint64_t count,
                                    const std::string& name) {
  std::vector<CacheEntry> out(count);
  for (uint64_t i = 0; i < count; ++i, off += kEntryBytes) {
    CacheEntry& e = out[i];
    e.key.ix = get_field<int32_t>(b, off);
    e.key.iy = get_field<int32_t>(b, off + 4);
    e.key.iz = get_field<int32_t>(b, off + 8);
    e.key.level = get_field<int16_t>(b, off + 12);
    e.key.normal = b[off + 14];
    e.key.side = b[off + 15];
    for (int w = 0; w < kCacheWindows; ++w)
      for (int c = 0; c < 3; ++c) e.sum[w][c] = get_field<uint64_t>(b, off + 16 + 24 * w + 8 * c);
    e.count = get_field<uint64_t>(b, off + 16 + 24 * kCacheWindows);
    if (e.key.normal > 5 || e.key.side > 3 || e.count == 0)
      throw std::runtime_error(name + ": light-cache entry " + std::to_string(i) +
                               " is malformed (normal class, side or count)");
    if (i > 0 && !(out[i - 1].key < e.key))
      throw std::runtime_error(name + ": light-cache entries are not in strictly increasing key order at entry " +
                               std::to_string(i));
  }
  return out;
}

// The bytes as a vector, so the field helpers bounds-free memcpy stays inside checked sizes.
std::vector<uint8_t> copy_bytes(const uint8_t* data, size_t size) { return std::vector<uint8_t>(data, data + size); }

}  // namespace

void append_cache_section(std::vector<uint8_t>& out, const LightCache& c) {
  std::vector<uint8_t> b(kCacheHeaderBytes + c.entries().size() * kEntryBytes, 0);
  std::memcpy(b.data(), kCacheMagic, 8);
  const CacheGeometry& g = c.geometry();
  const LightCacheSettings& s = c.settings();
  size_t o = 8;
  put_field<double>(b, o, c.fixed_point().unit), o += 8;
  put_field<uint64_t>(b, o, c.fixed_point().cap), o += 8;
  for (float v : {g.camera_position.x, g.camera_position.y, g.camera_position.z, g.screen_scale, g.min_size})
    put_field<float>(b, o, v), o += 4;
  put_field<float>(b, o, s.sample_size), o += 4;
  put_field<float>(b, o, s.roughness), o += 4;
  put_field<float>(b, o, s.retrace), o += 4;
  put_field<uint32_t>(b, o, s.min_samples), o += 4;
  put_field<uint32_t>(b, o, g.separate ? 1u : 0u), o += 4;
  put_field<uint64_t>(b, o, c.sums().records), o += 8;
  put_field<uint64_t>(b, o, c.sums().saturated), o += 8;
  put_field<uint64_t>(b, o, uint64_t(c.entries().size())), o += 8;
  put_entries(b, o, c.entries());
  out.insert(out.end(), b.begin(), b.end());
}

LightCache parse_cache_section(const uint8_t* data, size_t size, const std::string& name) {
  if (size < kCacheHeaderBytes)
    throw std::runtime_error(name + ": light-cache section truncated (" + std::to_string(size) + " bytes)");
  const std::vector<uint8_t> b = copy_bytes(data, size);
  if (std::memcmp(b.data(), kCacheMagic, 8) != 0)
    throw std::runtime_error(name + ": light-cache section has a bad magic");
  size_t o = 8;
  CacheFixedPoint fp;
  fp.unit = get_field<double>(b, o), o += 8;
  fp.cap = get_field<uint64_t>(b, o), o += 8;
  CacheGeometry g;
  g.camera_position.x = get_field<float>(b, o), o += 4;
  g.camera_position.y = get_field<float>(b, o), o += 4;
  g.camera_position.z = get_field<float>(b, o), o += 4;
  g.screen_scale = get_field<float>(b, o), o += 4;
  g.min_size = get_field<float>(b, o), o += 4;
  LightCacheSettings s;
  s.sample_size = get_field<float>(b, o), o += 4;
  s.roughness = get_field<float>(b, o), o += 4;
  s.retrace = get_field<float>(b, o), o += 4;
  s.min_samples = get_field<uint32_t>(b, o), o += 4;
  const uint32_t flags = get_field<uint32_t>(b, o);
  o += 4;
  if (flags > 1) throw std::runtime_error(name + ": light-cache section has unknown flags " + std::to_string(flags));
  g.separate = flags == 1;
  LightCacheSums sums;
  sums.records = get_field<uint64_t>(b, o), o += 8;
  sums.saturated = get_field<uint64_t>(b, o), o += 8;
  const uint64_t count = get_field<uint64_t>(b, o);
  o += 8;
  if (!(fp.unit > 0) || !std::isfinite(fp.unit) || !(g.screen_scale > 0) || !(g.min_size > 0) || !(s.sample_size > 0))
    throw std::runtime_error(name + ": light-cache section has a non-positive unit, scale or sample size");
  if (count > (size - kCacheHeaderBytes) / kEntryBytes || kCacheHeaderBytes + count * kEntryBytes != size)
    throw std::runtime_error(name + ": light-cache section of " + std::to_string(size) + " bytes does not hold its " +
                             std::to_string(count) + " entries (truncated or padded)");
  sums.entries = get_entries(b, o, count, name);
  return LightCache(std::move(sums), g, fp, s);
}

void append_sums_section(std::vector<uint8_t>& out, const LightCacheSums& sums) {
  std::vector<uint8_t> b(kSumsHeaderBytes + sums.entries.size() * kEntryBytes, 0);
  std::memcpy(b.data(), kSumsMagic, 8);
  put_field<uint64_t>(b, 8, sums.records);
  put_field<uint64_t>(b, 16, sums.saturated);
  put_field<uint64_t>(b, 24, uint64_t(sums.entries.size()));
  put_field<uint64_t>(b, 32, sums.read_counts.first_bounce_hits);
  put_field<uint64_t>(b, 40, sums.read_counts.reads);
  put_entries(b, kSumsHeaderBytes, sums.entries);
  out.insert(out.end(), b.begin(), b.end());
}

LightCacheSums parse_sums_section(const uint8_t* data, size_t size, const std::string& name) {
  if (size < kSumsHeaderBytes)
    throw std::runtime_error(name + ": light-cache sums truncated (" + std::to_string(size) + " bytes)");
  const std::vector<uint8_t> b = copy_bytes(data, size);
  if (std::memcmp(b.data(), kSumsMagic, 8) != 0) throw std::runtime_error(name + ": light-cache sums have a bad magic");
  LightCacheSums s;
  s.records = get_field<uint64_t>(b, 8);
  s.saturated = get_field<uint64_t>(b, 16);
  const uint64_t count = get_field<uint64_t>(b, 24);
  s.read_counts.first_bounce_hits = get_field<uint64_t>(b, 32);
  s.read_counts.reads = get_field<uint64_t>(b, 40);
  if (s.read_counts.reads > s.read_counts.first_bounce_hits)
    throw std::runtime_error(name + ": light-cache sums count " + std::to_string(s.read_counts.reads) +
                             " cache reads, more than its " + std::to_string(s.read_counts.first_bounce_hits) +
                             " paths whose first bounce hit the scene");
  if (count > (size - kSumsHeaderBytes) / kEntryBytes || kSumsHeaderBytes + count * kEntryBytes != size)
    throw std::runtime_error(name + ": light-cache sums of " + std::to_string(size) + " bytes do not hold their " +
                             std::to_string(count) + " entries (truncated or padded)");
  s.entries = get_entries(b, kSumsHeaderBytes, count, name);
  return s;
}

}  // namespace envgrid
