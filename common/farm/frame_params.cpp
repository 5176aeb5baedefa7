// The job JSON of frame_params.h: read, validated and written from the table of render options
// (render_options.h), and the frame ranges, output names and bundle paths that go with it.
#include "common/farm/frame_params.h"

#include <cstdio>
#include <limits>
#include <regex>
#include <set>
#include <stdexcept>

#include "common/farm/render_options.h"
#include "common/util/utf8.h"

namespace envgrid {

using json = nlohmann::json;

LearnSettings FrameParams::learn_settings() const {
  LearnSettings ls;
  ls.paths = learn_paths;
  ls.max_depth = max_depth;
  ls.seed = seed;
  ls.contribution = parse_contribution(learn_contribution);
  ls.classic_fraction = float(learn_classic_fraction);
  ls.defensive_mix = learn_mix;
  ls.grid = {grid_x, grid_y};
  ls.tiles_u = tiles_u;
  ls.tiles_v = tiles_v;
  ls.gi_auto = gi == "auto";
  ls.gi = ls.gi_auto ? GiMode::lightcache : parse_gi(gi);
  ls.cache.sample_size = float(lc_sample_size);
  return ls;
}

std::optional<double> FrameParams::animation_time() const {
  if (time) return time;
  if (frame) return double(*frame) / fps;
  return std::nullopt;
}

std::vector<int> FrameRange::frames() const {
  std::vector<int> out;
  for (int64_t f = first; f <= last; f += step) out.push_back(int(f));
  return out;
}

std::string FrameRange::text() const {
  std::string s = std::to_string(first);
  if (last != first || step != 1) {
    s += '-';
    s += std::to_string(last);
  }
  if (step != 1) {
    s += 'x';
    s += std::to_string(step);
  }
  return s;
}

FrameRange parse_frame_range(const std::string& text, const std::string& field) {
  FrameRange r;
  long long a = 0, b = 0, step = 1;
  char dash = 0, x = 0, extra = 0;
  const char* t = text.c_str();
  int n = std::sscanf(t, "%lld%c%lld%c%lld%c", &a, &dash, &b, &x, &step, &extra);
  bool ok = false;
  if (n == 1) {
    b = a;
    ok = true;
  } else if (n == 3 && dash == '-') {
    ok = true;
  } else if (n == 5 && dash == '-' && (x == 'x' || x == 'X')) {
    ok = true;
  }
  // sscanf accepts a sign after the dash ("1--5"); a range is written with plain numbers.
  if (ok && text.find_first_not_of("0123456789-xX") != std::string::npos) ok = false;
  if (!ok)
    throw std::invalid_argument(field + ": expected a frame range N, A-B or A-BxSTEP (e.g. 1-120x2), got '" + text +
                                "'");
  if (a < 0 || b < a || b > 10000000)
    throw std::invalid_argument(field + ": frames must satisfy 0 <= first <= last <= 10000000, got '" + text + "'");
  if (step < 1) throw std::invalid_argument(field + ": step must be at least 1, got '" + text + "'");
  if ((b - a) / step + 1 > kMaxFramesPerJob)
    throw std::invalid_argument(field + ": '" + text + "' is more than " + std::to_string(kMaxFramesPerJob) +
                                " frames; split it into several jobs");
  r.first = int(a);
  r.last = int(b);
  r.step = int(step);
  return r;
}

std::string frame_output_path(const std::string& pattern, int frame) {
  const size_t slash = pattern.find_last_of('/');
  const size_t name = slash == std::string::npos ? 0 : slash + 1;
  const size_t hash = pattern.find('#', name);
  char number[32];
  if (hash != std::string::npos) {
    size_t end = hash;
    while (end < pattern.size() && pattern[end] == '#') ++end;
    std::snprintf(number, sizeof number, "%0*d", int(end - hash), frame);
    return pattern.substr(0, hash) + number + pattern.substr(end);
  }
  std::snprintf(number, sizeof number, ".%04d", frame);
  const size_t dot = pattern.find_last_of('.');
  if (dot == std::string::npos || dot < name) return pattern + number;
  return pattern.substr(0, dot) + number + pattern.substr(dot);
}

std::vector<std::pair<std::string, std::string>> animation_metadata(const FrameParams& p) {
  std::vector<std::pair<std::string, std::string>> m;
  char buf[64];
  if (p.frame) {
    m.push_back({"frame", std::to_string(*p.frame)});
    std::snprintf(buf, sizeof buf, "%.9g", p.fps);
    m.push_back({"fps", buf});
  }
  if (const auto t = p.animation_time()) {
    std::snprintf(buf, sizeof buf, "%.17g", *t);
    m.push_back({"time", buf});
  }
  return m;
}

FrameParams JobRequest::frame_params(int number) const {
  FrameParams p = frame;
  if (frames) p.frame = number;
  return p;
}

bool is_sha256_hex(const std::string& s) {
  if (s.size() != 64) return false;
  for (char c : s)
    if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
  return true;
}

bool is_safe_bundle_path(const std::string& p) {
  if (p.empty() || p.size() > 1024 || p[0] == '/' || p.find('\\') != std::string::npos ||
      p.find(':') != std::string::npos)
    return false;
  size_t start = 0;
  while (start <= p.size()) {
    size_t end = p.find('/', start);
    if (end == std::string::npos) end = p.size();
    std::string part = p.substr(start, end - start);
    if (part.empty() || part == "." || part == "..") return false;
    start = end + 1;
  }
  for (unsigned char c : p)
    if (c < 0x20) return false;
  return true;
}

std::pair<int, int> parse_size_pair(const std::string& text, const std::string& field) {
  int a = 0, b = 0;
  char x = 0, extra;
  if (std::sscanf(text.c_str(), "%d%c%d%c", &a, &x, &b, &extra) != 3 || (x != 'x' && x != 'X') || a <= 0 || b <= 0 ||
      a > 4096 || b > 4096)
    throw std::invalid_argument(field + ": expected AxB with integers in [1, 4096], got '" + text + "'");
  return {a, b};
}

std::vector<std::pair<std::string, std::string>> adaptive_sampling_metadata(const FrameParams& params) {
  if (!params.noise_threshold) return {};
  return {{"noiseThreshold", std::to_string(*params.noise_threshold)}, {"minSpp", std::to_string(params.min_spp)}};
}

std::string min_spp_refusal(const FrameParams& f) {
  if (!f.noise_threshold || f.min_spp <= f.spp) return "";
  return std::to_string(f.min_spp) + " samples before the first check is more than spp " + std::to_string(f.spp) +
         ", the most a pixel takes";
}

namespace {

[[noreturn]] void bad(const std::string& field, const std::string& why) {
  throw std::invalid_argument(field + ": " + why);
}
[[noreturn]] void unprocessable(const std::string& field, const std::string& why) {
  throw UnprocessableRequest(field + ": " + why);
}
// A value the schema's pattern admits, parsed by a parser whose own refusals (ranges, order) are then
// the schema-valid kind.
template <class Parse>
auto parsed(const std::string& field, const std::string& value, const std::regex& pattern, const std::string& form,
            Parse parse) {
  if (!std::regex_match(value, pattern)) bad(field, "expected " + form + ", got '" + value + "'");
  try {
    return parse();
  } catch (const std::invalid_argument& e) {
    throw UnprocessableRequest(e.what());
  }
}

void only_fields(const json& j, const std::string& where, const std::set<std::string>& allowed) {
  if (!j.is_object()) bad(where.empty() ? "request" : where, "must be a JSON object");
  for (const auto& [k, v] : j.items())
    if (!allowed.count(k)) bad((where.empty() ? "" : where + ".") + k, "unknown field");
}

template <class T>
T integer(const json& j, const std::string& key, T lo, T hi, T fallback) {
  if (!j.contains(key)) return fallback;
  const json& v = j[key];
  if (!v.is_number_integer()) bad(key, "must be an integer, got " + v.dump());
  if (v.is_number_unsigned()) {
    uint64_t u = v.get<uint64_t>();
    if (u > uint64_t(hi) || (lo > 0 && u < uint64_t(lo)))
      bad(key, "must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "], got " + v.dump());
    return T(u);
  }
  int64_t x = v.get<int64_t>();
  if (x < int64_t(lo) || (hi >= 0 && x > int64_t(hi)))
    bad(key, "must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "], got " + v.dump());
  return T(x);
}

double number(const json& j, const std::string& key, double lo, double hi, double fallback) {
  if (!j.contains(key)) return fallback;
  const json& v = j[key];
  if (!v.is_number()) bad(key, "must be a number, got " + v.dump());
  double x = v.get<double>();
  if (!(x >= lo && x <= hi))
    bad(key, "must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "], got " + v.dump());
  return x;
}

std::string text(const json& j, const std::string& key, const std::string& fallback, size_t max_len = 256) {
  if (!j.contains(key)) return fallback;
  const json& v = j[key];
  if (!v.is_string()) bad(key, "must be a string, got " + v.dump());
  std::string s = v.get<std::string>();
  if (utf8_length(s) > max_len) bad(key, "longer than " + std::to_string(max_len) + " characters");
  return s;
}

std::string one_of(const json& j, const std::string& key, const std::set<std::string>& values,
                   const std::string& fallback) {
  std::string s = text(j, key, fallback);
  if (!values.count(s)) {
    std::string list;
    for (const auto& v : values) list += (list.empty() ? "" : ", ") + v;
    bad(key, "must be one of " + list + ", got '" + s + "'");
  }
  return s;
}

std::optional<Vec3> vec3(const json& j, const std::string& key) {
  if (!j.contains(key)) return std::nullopt;
  const json& v = j[key];
  if (!v.is_array() || v.size() != 3) bad(key, "must be an array of 3 numbers");
  Vec3 out;
  for (int i = 0; i < 3; ++i) {
    if (!v[i].is_number()) bad(key, "must be an array of 3 numbers");
    out[i] = v[i].get<float>();
  }
  if (!is_finite(out)) bad(key, "must be finite");
  return out;
}

// An integer field within its option's bounds; an unbounded maximum is the type's.
template <class T>
T bounded_integer(const json& j, const RenderOption& o, T fallback) {
  const T hi = o.range.hi == kUnbounded ? std::numeric_limits<T>::max() : T(o.range.hi);
  return integer<T>(j, o.name, T(o.range.lo), hi, fallback);
}

// An integer or number option; an absent one keeps the field's value (its default), or is derived.
void read_scalar(const json& j, const RenderOption& o, FrameParams& f) {
  const std::string key = o.name;
  std::visit(
      [&](auto member) {
        using M = decltype(member);
        if constexpr (std::is_same_v<M, int FrameParams::*>) {
          f.*member = bounded_integer<int>(j, o, f.*member);
        } else if constexpr (std::is_same_v<M, uint64_t FrameParams::*>) {
          if (!j.contains(key) && o.derived_default) f.*member = o.derived_default(f);
          else f.*member = bounded_integer<uint64_t>(j, o, f.*member);
        } else if constexpr (std::is_same_v<M, std::optional<int> FrameParams::*>) {
          if (j.contains(key)) f.*member = bounded_integer<int>(j, o, 0);
        } else if constexpr (std::is_same_v<M, float FrameParams::*>) {
          f.*member = float(number(j, key, o.range.lo, o.range.hi, f.*member));
        } else if constexpr (std::is_same_v<M, double FrameParams::*>) {
          f.*member = number(j, key, o.range.lo, o.range.hi, f.*member);
          // A share the CLI reads as a float holds the float's value in a job too, given or not: a job
          // that leaves it out is the CLI's render that leaves it out, bit for bit (tested through the
          // Python client).
          if (o.cli_float) f.*member = double(float(f.*member));
        } else if constexpr (std::is_same_v<M, std::optional<double> FrameParams::*>) {
          if (j.contains(key)) f.*member = number(j, key, o.range.lo, o.range.hi, 0);
        } else {
          throw std::logic_error(key + ": not an integer or number field");
        }
      },
      o.field);
}

// A camera by name or by index (the schema's oneOf): an index becomes its decimal text, as the CLI's.
void read_text(const json& j, const RenderOption& o, FrameParams& f) {
  const std::string key = o.name;
  std::string& s = f.*std::get<std::string FrameParams::*>(o.field);
  if (j.contains(key) && j[key].is_number_integer()) s = std::to_string(integer<uint64_t>(j, key, 0, UINT64_MAX, 0));
  else s = text(j, key, s);
  if (j.contains(key) && s.empty()) bad(key, "must not be empty");
}

void read_option(const json& j, const RenderOption& o, JobRequest& r) {
  static const std::regex size_pair("[1-9][0-9]*x[1-9][0-9]*"), range("[0-9]+(-[0-9]+(x[1-9][0-9]*)?)?");
  const std::string key = o.name;
  FrameParams& f = r.frame;
  switch (o.type) {
    case OptionType::integer:
    case OptionType::number: read_scalar(j, o, f); break;
    case OptionType::text: read_text(j, o, f); break;
    case OptionType::choice: {
      std::string& s = f.*std::get<std::string FrameParams::*>(o.field);
      s = one_of(j, key, std::set<std::string>(o.values.begin(), o.values.end()), s);
      break;
    }
    case OptionType::size_pair: {
      // Every pair's text is read before any is parsed, as the job JSON always has (a grid that is no
      // string is named before a tiles text that is no pair).
      for (const RenderOption& p : render_options())
        if (p.type == OptionType::size_pair) text(j, p.name, "");
      const auto& pair = std::get<SizePairField>(o.field);
      const std::string t = text(j, key, option_value(o, r).get<std::string>());
      std::tie(f.*pair.first, f.*pair.second) =
          parsed(key, t, size_pair, o.form, [&] { return parse_size_pair(t, key); });
      break;
    }
    case OptionType::vec3: f.*std::get<std::optional<Vec3> FrameParams::*>(o.field) = vec3(j, key); break;
    case OptionType::frame_range:
      if (j.contains(key)) {
        const std::string t = text(j, key, "");
        r.frames = parsed(key, t, range, o.form, [&] { return parse_frame_range(t, key); });
      }
      break;
  }
}

// Options given together that may not be (frame and time, frames and either).
void refuse_conflicts(const json& j) {
  for (const RenderOption& o : render_options())
    for (const std::string& other : o.excludes)
      if (j.contains(o.name) && j.contains(other)) bad(o.name, o.conflict);
}

}  // namespace

JobRequest job_request_from_json(const json& j) {
  std::set<std::string> allowed = {"scene", "env", "env_name", "priority"};
  for (const RenderOption& o : render_options()) allowed.insert(o.name);
  only_fields(j, "", allowed);
  JobRequest r;
  if (!j.contains("scene")) bad("scene", "required");
  const json& sc = j["scene"];
  only_fields(sc, "scene", {"main", "files"});
  if (!sc.contains("main") || !sc["main"].is_string()) bad("scene.main", "required string");
  r.scene.main = sc["main"].get<std::string>();
  if (!sc.contains("files") || !sc["files"].is_object() || sc["files"].empty() || sc["files"].size() > 10000)
    bad("scene.files", "required object of 1 to 10000 path -> sha256 entries");
  for (const auto& [path, digest] : sc["files"].items()) {
    if (!is_safe_bundle_path(path))
      unprocessable("scene.files", "path '" + path + "' leaves the bundle (absolute, '..', or a URL)");
    if (!digest.is_string() || !is_sha256_hex(digest.get<std::string>()))
      bad("scene.files." + path, "must be a 64-character lowercase hex SHA-256");
    r.scene.files[path] = digest.get<std::string>();
  }
  if (!r.scene.files.count(r.scene.main))
    unprocessable("scene.main", "'" + r.scene.main + "' is not one of scene.files");
  const size_t dot = r.scene.main.find_last_of('.');
  std::string ext = dot == std::string::npos || dot == 0 ? "" : r.scene.main.substr(dot + 1);
  if (ext != "gltf" && ext != "glb") unprocessable("scene.main", "must name a .gltf or .glb file");
  if (!j.contains("env")) bad("env", "required");
  r.env = text(j, "env", "");
  if (!is_sha256_hex(r.env)) bad("env", "must be a 64-character lowercase hex SHA-256");
  r.env_name = text(j, "env_name", "env.exr");
  if (!is_safe_bundle_path(r.env_name) || r.env_name.find('/') != std::string::npos)
    unprocessable("env_name", "must be a plain file name");
  for (const RenderOption& o : render_options()) read_option(j, o, r);
  refuse_conflicts(j);
  if (const std::string why = min_spp_refusal(r.frame); !why.empty()) unprocessable("min_spp", why);
  r.priority = integer<int>(j, "priority", -100, 100, 0);
  return r;
}

json to_json(const JobRequest& r) {
  json j = {{"scene", {{"main", r.scene.main}, {"files", r.scene.files}}},
            {"env", r.env},
            {"env_name", r.env_name},
            {"priority", r.priority}};
  for (const RenderOption& o : render_options()) {
    json v = option_value(o, r);
    // Unset (no camera, an absent optional): absent, as the request that had none.
    if (v.is_null() || (o.type == OptionType::text && v.get<std::string>().empty())) continue;
    j[o.name] = std::move(v);
  }
  return j;
}

}  // namespace envgrid
