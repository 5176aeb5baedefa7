// The table of render options (common/farm/render_options.h) against what it drives and the contract:
// every job option is a CLI option and a job JSON field (a value given either way reads the same and
// prints back), proto/openapi.yaml has each with the same bounds, allowed values and default, and has no
// option the table lacks; the grid key changes with each learning input and with nothing else (the light
// grid's provenance and the light cache's scale, computed on the demo scene, tell what learning reads).
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <map>
#include <regex>
#include <sstream>

#include "common/farm/frame.h"
#include "common/farm/render_options.h"
#include "common/lightgrid/grid_blob.h"
#include "common/scene/demo_scene.h"
#include "common/util/sha256.h"
#include "tests/unit/fixtures.h"
#include "worker/render_command.h"

using namespace envgrid;
using json = nlohmann::json;

namespace {

json minimal() { return envgrid::test::minimal_job_json(); }

// A valid value of the option other than the one `from` has: 3/8 of the way through its bounds (exact
// in a float for [0, 1]), another allowed value, or a value of its form.
json changed_value(const RenderOption& o, const JobRequest& from = {}) {
  switch (o.type) {
    case OptionType::integer:
    case OptionType::number: {
      const double lo = o.range.lo, hi = std::isfinite(o.range.hi) ? o.range.hi : lo + 56;
      const double v = lo + (hi - lo) * 0.375;
      if (o.type == OptionType::number) return v;
      return std::holds_alternative<uint64_t FrameParams::*>(o.field) ? json(uint64_t(v)) : json(int64_t(v));
    }
    case OptionType::choice:
      for (const std::string& v : o.values)
        if (json(v) != option_value(o, from)) return v;
      return nullptr;
    case OptionType::text: return "main";
    case OptionType::size_pair: return "7x5";
    case OptionType::vec3: return json::array({1.5, 2, -3});
    case OptionType::frame_range: return "1-3";
  }
  return nullptr;
}

// The same value as the CLI writes it.
std::string cli_text(const json& v) {
  if (v.is_string()) return v.get<std::string>();
  if (v.is_array()) return v[0].dump() + "," + v[1].dump() + "," + v[2].dump();
  return v.dump();
}

JobRequest from_cli(const std::string& args) {
  RenderOptions o;
  CLI::App app;
  add_render_options(app, o);
  app.parse("a.gltf --env b.exr -o c.exr " + args, false);
  JobRequest r;
  r.frame = frame_params_from(o);
  if (!o.frames.empty()) r.frames = parse_frame_range(o.frames, "--frames");
  return r;
}

// As the server reads a request: from its text (a number there is unsigned when not negative).
JobRequest parse(const json& j) { return job_request_from_json(json::parse(j.dump())); }

json with(json j, const std::string& key, const json& value) {
  j[key] = value;
  return j;
}

// The JobRequest schema's properties in proto/openapi.yaml: name -> (keyword -> text), the keywords
// directly under each property (type, minimum, maximum, enum, default, $ref...).
std::map<std::string, std::map<std::string, std::string>> job_request_schema() {
  std::ifstream in(std::string(ENVGRID_SOURCE_DIR) + "/proto/openapi.yaml");
  EXPECT_TRUE(in.good()) << "proto/openapi.yaml not found";
  std::map<std::string, std::map<std::string, std::string>> props;
  const std::regex property("^        ([a-z_]+):\\s*$"), keyword("^          ([$a-zA-Z_]+):\\s*(.*?)\\s*$");
  std::string line, current;
  bool in_schema = false, in_properties = false;
  while (std::getline(in, line)) {
    if (line == "    JobRequest:") in_schema = true;
    else if (in_schema && line == "      properties:") in_properties = true;
    else if (in_properties && !line.empty() && line.find_first_not_of(' ') <= 6) break;
    std::smatch m;
    if (!in_properties) continue;
    if (std::regex_match(line, m, property)) current = m[1];
    else if (!current.empty() && std::regex_match(line, m, keyword)) props[current][m[1]] = m[2];
  }
  return props;
}

std::vector<std::string> enum_values(std::string text) {
  std::vector<std::string> out;
  text = text.substr(1, text.size() - 2);  // "[a, b]"
  std::stringstream ss(text);
  for (std::string v; std::getline(ss, v, ',');) out.push_back(v.substr(v.find_first_not_of(' ')));
  return out;
}

// The bound the schema gives (absent: unbounded on that side).
double schema_bound(const std::map<std::string, std::string>& p, const std::string& keyword, double unbounded) {
  const auto it = p.find(keyword);
  return it == p.end() ? unbounded : std::stod(it->second);
}

}  // namespace

TEST(RenderOptions, EveryJobOptionIsACliOptionAndAJsonFieldThatRoundTrips) {
  const JobRequest defaults;
  for (const RenderOption& o : render_options()) {
    SCOPED_TRACE(o.name);
    const json v = changed_value(o);
    const JobRequest by_json = parse(with(minimal(), o.name, v));
    EXPECT_NE(option_value(o, by_json), option_value(o, defaults)) << "the job JSON does not read it";
    const JobRequest back = parse(to_json(by_json));
    EXPECT_EQ(option_value(o, back), option_value(o, by_json)) << "parse then print does not round-trip";
    JobRequest by_cli;
    ASSERT_NO_THROW(by_cli = from_cli(o.cli_name() + " " + cli_text(v))) << o.cli_name() << " " << cli_text(v);
    EXPECT_EQ(option_value(o, by_cli), option_value(o, by_json)) << "the CLI reads it otherwise";
  }
}

TEST(RenderOptions, OpenApiJobRequestHasEveryOptionWithTheSameBoundsValuesAndDefault) {
  const auto schema = job_request_schema();
  ASSERT_FALSE(schema.empty());
  const JobRequest defaults;
  for (const RenderOption& o : render_options()) {
    SCOPED_TRACE(o.name);
    if (!schema.count(o.name)) {
      ADD_FAILURE() << "not in proto/openapi.yaml";
      continue;
    }
    const auto& p = schema.at(o.name);
    const auto type = p.count("type") ? p.at("type") : "";
    if (o.type == OptionType::integer || o.type == OptionType::number) {
      EXPECT_EQ(type, o.type == OptionType::integer ? "integer" : "number");
      EXPECT_EQ(schema_bound(p, "minimum", -kUnbounded), o.range.lo);
      EXPECT_EQ(schema_bound(p, "maximum", kUnbounded), o.range.hi);
    }
    if (o.type == OptionType::choice) {
      EXPECT_EQ(type, "string");
      ASSERT_TRUE(p.count("enum"));
      EXPECT_EQ(enum_values(p.at("enum")), o.values);
    }
    if (o.type == OptionType::size_pair || o.type == OptionType::frame_range) {
      EXPECT_EQ(type, "string");
    }
    if (o.type == OptionType::vec3) {
      EXPECT_EQ(p.count("$ref") ? p.at("$ref") : "", "\"#/components/schemas/Vec3\"");
    }
    // A default in the schema is FrameParams's; none where the value is derived, optional or empty.
    const json d = option_value(o, defaults);
    const bool has_default = !o.derived_default && !d.is_null() && d != json("");
    EXPECT_EQ(p.count("default") == 1, has_default) << "a default in one and not the other";
    if (!has_default || !p.count("default")) continue;
    if (d.is_number()) EXPECT_EQ(std::stod(p.at("default")), d.get<double>());
    else EXPECT_EQ(p.at("default"), d.get<std::string>());
  }
  // And the schema has no option the table lacks.
  for (const auto& [name, p] : schema) {
    if (name == "scene" || name == "env" || name == "env_name" || name == "priority") continue;
    EXPECT_NO_THROW(render_option(name)) << name << " is in proto/openapi.yaml but not in the table";
  }
}

namespace {

// What the prepass reads, as the demo scene's frame has it: the light grid's provenance and, with the
// light cache, the cache's scale (which holds the map's intensity).
std::string learning_oracle(const FrameParams& f) {
  static const std::string scene = write_demo_scene(test::temp_dir("render_options_demo").string());
  const std::string env = (std::filesystem::path(scene).parent_path() / "sky.exr").string();
  const LoadedFrame frame = LoadedFrame::load(scene, env, f);
  std::string s = provenance_digest(frame.expected_provenance());
  if (f.gi == "lightcache")
    s += ":" + std::to_string(cache_fixed_point(*frame.scene, *frame.env, f.learn_settings()).unit);
  return s;
}

std::string key_of(const JobRequest& r) { return grid_key_inputs(r).dump(); }

}  // namespace

TEST(RenderOptions, GridKeyChangesWithEachLearningInputAndNothingElse) {
  for (const std::string gi : {"brute", "lightcache"}) {
    // learn_paths given, so that spp does not move it.
    const json base = with(with(minimal(), "gi", gi), "learn_paths", 20000);
    const JobRequest b = parse(base);
    for (const RenderOption& o : render_options()) {
      SCOPED_TRACE(std::string(o.name) + " with gi " + gi);
      const JobRequest c = parse(with(base, o.name, changed_value(o, b)));
      const bool learning = o.learning == Learning::yes || (o.learning == Learning::lightcache && gi == "lightcache");
      if (learning) {
        EXPECT_NE(key_of(c), key_of(b)) << "a learning input that the grid key leaves out";
        continue;
      }
      EXPECT_EQ(key_of(c), key_of(b)) << "not a learning input, yet in the grid key";
      if (o.type != OptionType::frame_range) {
        EXPECT_EQ(learning_oracle(c.frame), learning_oracle(b.frame)) << "the prepass reads it: a learning input";
      }
    }
  }
}

// The key's value for jobs from before the table (computed by the grid_key of commit c7f8096, with the
// blob format since raised to 7: a cached blob of an older format cannot be read, so its key must not
// match): the farm's grid cache still answers them.
TEST(RenderOptions, GridKeyIsTheKeyOfBeforeTheTable) {
  auto key = [](const json& j) {
    const std::string s = grid_key_inputs(parse(j)).dump();
    return sha256_hex(s.data(), s.size());
  };
  json full = minimal();
  const json settings = {{"camera", "main"},
                         {"look_from", {1.5, 2, -3}},
                         {"look_at", {0, 0.5, 0}},
                         {"fov", 40},
                         {"width", 320},
                         {"height", 200},
                         {"spp", 8},
                         {"max_depth", 4},
                         {"seed", 9},
                         {"sampler", "classic"},
                         {"tiles", "16x8"},
                         {"grid", "50x25"},
                         {"learn_paths", 50000},
                         {"learn_contribution", "cosine"},
                         {"learn_classic_fraction", 0.25},
                         {"learn_mix", 0.1},
                         {"env_rotation", 30},
                         {"env_intensity", 1},
                         {"bucket", 16},
                         {"gi", "lightcache"},
                         {"lc_sample_size", 0.05},
                         {"fps", 30},
                         {"frame", 3}};
  for (const auto& [k, v] : settings.items()) full[k] = v;
  // (gi brute: the default before gi auto.) The digests changed once since the table, on purpose: a job's
  // learning shares hold their float values as the CLI's do (a job that leaves them out is the CLI's
  // render bit for bit), so a key made before that no longer matches.
  EXPECT_EQ(key(with(minimal(), "gi", "brute")), "8a8e190e0da6d5029be44bfcff209fbb2882c9c3b40b363603bd3b79dbfb4925");
  EXPECT_EQ(key(full), "371a99f2f19f3800fae8778c313ef618f9d0285c09214a2653f365d415778774");
  EXPECT_EQ(key(with(with(full, "gi", "brute"), "env_intensity", 2)),
            "e0a6b425184af4e459b137a12850e8547d74de47741630c032e3733489e0468b");
  // The light cache's radiance scales with the map's intensity: in the key, with gi = lightcache.
  EXPECT_NE(key(with(full, "env_intensity", 2)), key(full));
}
