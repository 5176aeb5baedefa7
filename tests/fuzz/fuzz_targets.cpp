// libFuzzer targets for every parser of untrusted bytes. One binary per target, chosen at compile time
// (ENVGRID_FUZZ_TARGET): grid_blob, tile_result, job_request, gltf, learn_part.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "common/farm/frame_params.h"
#include "common/farm/tile_result.h"
#include "common/lightgrid/grid_blob.h"
#include "common/lightgrid/learn_part_blob.h"
#include "common/scene/gltf_loader.h"
#include "common/util/log.h"

using namespace envgrid;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static bool quiet = [] {
    set_log_level(LogLevel::error);
    return true;
  }();
  (void)quiet;
  std::vector<uint8_t> bytes(data, data + size);
#if ENVGRID_FUZZ_TARGET == 1
  try {
    GridProvenance p;
    parse_grid_blob(bytes, &p);
  } catch (const std::runtime_error&) {
  }
#elif ENVGRID_FUZZ_TARGET == 2
  try {
    parse_tile(bytes);
  } catch (const std::runtime_error&) {
  }
#elif ENVGRID_FUZZ_TARGET == 3
  auto j = nlohmann::json::parse(bytes.begin(), bytes.end(), nullptr, false);
  if (!j.is_discarded()) {
    try {
      JobRequest r = job_request_from_json(j);
      job_request_from_json(to_json(r));  // what we write we must read back
    } catch (const std::invalid_argument&) {
    }
  }
#elif ENVGRID_FUZZ_TARGET == 4
  // The loader reads files: the input becomes a .gltf (or .glb, by its first byte) in a private folder.
  static const std::string dir = [] {
    auto d = std::filesystem::temp_directory_path() / ("envgrid-fuzz-" + std::to_string(::getpid()));
    std::filesystem::remove_all(d);  // a folder left by an earlier run with the same PID holds files a URI could name
    std::filesystem::create_directories(d);
    return d.string();
  }();
  const bool glb = size >= 4 && data[0] == 'g' && data[1] == 'l' && data[2] == 'T' && data[3] == 'F';
  std::string path = dir + (glb ? "/in.glb" : "/in.gltf");
  {
    std::ofstream f(path, std::ios::binary);
    f.write(reinterpret_cast<const char*>(data), std::streamsize(size));
  }
  try {
    SceneLoadOptions opts;
    opts.confine_to_folder = true;
    opts.max_data_uri_bytes = 1 << 20;
    opts.time = 0.37;  // between keys of the animated seed: every interpolation runs
    load_gltf_scene(path, nullptr, opts);
  } catch (const std::runtime_error&) {
  }
#elif ENVGRID_FUZZ_TARGET == 5
  // What the server checks of an uploaded part, then the worker's merge against the frame the seeds
  // (tests/fuzz/make_seeds.py) were learned for, so that mutations get past the provenance check.
  static const GridProvenance frame = [] {
    GridProvenance p;
    parse_grid_blob(read_file_bytes(ENVGRID_SOURCE_DIR "/tests/fuzz/corpus/grid_blob/valid.blob"), &p);
    return p;
  }();
  static const EnvironmentMap map(frame.env_width, frame.env_height,
                                  std::vector<Vec3>(size_t(frame.env_width) * size_t(frame.env_height), Vec3(1)));
  static const EnvTiles tiles(map, frame.tiles_u, frame.tiles_v);
  static const LearnSettings settings = [] {
    LearnSettings s;
    s.paths = frame.learn_paths;
    s.max_depth = frame.learn_max_depth;
    s.grid = frame.grid;
    s.tiles_u = frame.tiles_u;
    s.tiles_v = frame.tiles_v;
    return s;
  }();
  try {
    inspect_learn_part(bytes, "part");
    parse_learn_part(bytes, frame, "part");
    merge_learn_parts({bytes}, {"part"}, frame, settings, tiles);
  } catch (const std::runtime_error&) {
  }
#endif
  return 0;
}
