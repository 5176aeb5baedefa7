// The table of render options: each option of a frame declared once, with its job JSON field, its CLI
// flags, type, bounds or allowed values, help and whether it is a learning input. The table drives the
// CLI of `envgrid-worker render` (worker/render_command.cpp), the job JSON's parse, validation and print
// (frame_params.cpp) and the learning inputs of the farm's grid key (grid_key_inputs below). The contract,
// proto/openapi.yaml (schema JobRequest), is checked against it by tests/unit/test_render_options.cpp.
// Defaults are FrameParams's own (frame_params.h), so that they too are written once.
#pragma once
#include <cstdint>
#include <limits>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <variant>
#include <vector>

#include "common/farm/frame_params.h"

namespace envgrid {

enum class OptionType {
  integer,      // an int, uint64_t or std::optional<int> field
  number,       // a float, double or std::optional<double> field (finite)
  text,         // a string field (in JSON the camera also takes an index)
  choice,       // a string field, one of `values`
  size_pair,    // "UxV" on the CLI and in JSON, two int fields
  vec3,         // "X,Y,Z" on the CLI, [x, y, z] in JSON: a std::optional<Vec3> field
  frame_range,  // "A-BxSTEP": the job's frames (JobRequest::frames), not a FrameParams field
};

// What an option feeds besides the render itself.
enum class Learning {
  no,          // the render only: jobs that differ in it share one learned grid
  yes,         // the light grid / light-cache prepass: part of the grid key
  lightcache,  // the light cache's radiance only: in the grid key with gi = lightcache, when not the default
  pose,        // the scene's pose: the server's frame_grid_keys adds the pose digest to the key
};

struct SizePairField {
  int FrameParams::*first;
  int FrameParams::*second;
};
using OptionField =
    std::variant<std::monostate, int FrameParams::*, uint64_t FrameParams::*, float FrameParams::*,
                 double FrameParams::*, std::string FrameParams::*, std::optional<int> FrameParams::*,
                 std::optional<double> FrameParams::*, std::optional<Vec3> FrameParams::*, SizePairField>;

constexpr double kUnbounded = std::numeric_limits<double>::infinity();
struct OptionBounds {
  double lo = -kUnbounded, hi = kUnbounded;  // inclusive; infinite: no bound on that side
};

struct RenderOption {
  const char* name;   // the job's JSON field (proto/openapi.yaml, JobRequest)
  const char* flags;  // the CLI's names, as CLI11 takes them ("--lc-paths,--learn-paths")
  OptionType type;
  OptionField field;  // where FrameParams keeps it (monostate: frame_range, which JobRequest keeps)
  const char* help;   // the CLI's help
  Learning learning = Learning::no;
  OptionBounds range = {};                // integer / number: the job's and the schema's bounds
  std::optional<OptionBounds> cli_range;  // the CLI's where they differ; OptionBounds{}: none
  std::vector<std::string> values;        // choice: the allowed values, in the schema's order
  const char* form = nullptr;             // size_pair / frame_range: the text's form in messages ("UxV")
  const char* key = nullptr;              // the grid key's name when not `name`; rows sharing one form an array
  std::vector<std::string> excludes;      // names of options it may not be given with
  const char* conflict = nullptr;         // the job's message when it is (the CLI's is CLI11's)
  double cli_default = std::numeric_limits<double>::quiet_NaN();  // the CLI's own default, where it differs
  bool cli_float = false;  // the CLI reads it as a float (a double field then holds the float's value)
  uint64_t (*derived_default)(const FrameParams&) = nullptr;  // when not given: computed from earlier fields

  std::string cli_name() const;  // the first CLI name, as messages name the option ("--lc-paths")
  OptionBounds cli_bounds() const { return cli_range ? *cli_range : range; }
};

// Every option, in the order the job JSON is read (and validated: the first bad field is the one named).
const std::vector<RenderOption>& render_options();
// The option of JSON field `name`; throws std::out_of_range for none.
const RenderOption& render_option(const std::string& name);

// The option's value as the job JSON writes it; null when unset (an absent optional, no frame range).
nlohmann::json option_value(const RenderOption& o, const JobRequest& r);

// What the grid key hashes (server/http_api.cpp): the bundle, the map and the learning inputs, with the
// light grid's code constants, so that equal inputs share one learned grid.
nlohmann::json grid_key_inputs(const JobRequest& r);

}  // namespace envgrid
