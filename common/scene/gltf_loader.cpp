// glTF loading: the file read and checked into tinygltf's model, then the Loader (gltf_internal.h) over it.
#include "common/scene/gltf_loader.h"

#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "common/scene/gltf_ignored.h"
#include "common/scene/gltf_internal.h"
#include "common/scene/gltf_uri.h"
#include "common/util/log.h"
#include "common/util/sha256.h"

namespace envgrid {
namespace gltf {

void Loader::load() {
  for (const auto& ext : model_.extensionsRequired)
    if (!kSupportedExtensions.count(ext)) fail("required extension " + ext + " is not supported");
  // Animation first: a bad channel is refused before any work, and node placement needs it.
  animation_ = read_animation();
  load_textures();
  load_materials();
  prototype_of_mesh_.assign(model_.meshes.size(), -2);
  const int scene_index =
      present_index(model_.defaultScene, model_.scenes.size(), "scene", "scenes") ? model_.defaultScene : 0;
  if (!model_.scenes.empty()) {
    const auto& roots = model_.scenes[scene_index].nodes;
    for (size_t r = 0; r < roots.size(); ++r)
      visit(roots[r], Mat4(), 0, "scenes[" + std::to_string(scene_index) + "].nodes[" + std::to_string(r) + "]");
  }
  if (skipped_ > 0) log_warn("skipped non-triangle primitives", {{"file", path_}, {"count", std::to_string(skipped_)}});
}

namespace {

namespace fs = std::filesystem;

// The JSON chunk of a .glb file's bytes ("" when they are not a whole .glb header and chunk).
std::string glb_json_chunk(const std::string& bytes) {
  if (bytes.size() < 20 || bytes.compare(0, 4, "glTF") != 0) return "";
  uint32_t length = 0;
  std::memcpy(&length, bytes.data() + 12, 4);
  return bytes.size() >= 20 + size_t(length) ? bytes.substr(20, length) : std::string();
}

// Reads and checks a glTF file into tinygltf's model (and its JSON, for the ignored extensions);
// `decode_images` false leaves textures undecoded (for reading the animation only).
void read_gltf_model(const std::string& path, const SceneLoadOptions& options, bool decode_images,
                     tinygltf::Model& model, nlohmann::json& doc) {
  if (!fs::exists(path)) throw std::runtime_error(path + ": scene file not found");
  if (fs::is_directory(path)) throw std::runtime_error(path + ": is a directory, not a scene file");
  std::string ext = fs::path(path).extension().string();
  for (auto& c : ext) c = char(std::tolower(c));
  if (ext != ".gltf" && ext != ".glb") throw std::runtime_error(path + ": not a .gltf or .glb file");

  // The JSON part (all of a .gltf, the first chunk of a .glb) is checked before tinygltf reads files, and
  // handed to it with its URIs rewritten (see prepare_json).
  std::string bytes;
  {
    std::ifstream in(path, std::ios::binary);
    bytes.assign((std::istreambuf_iterator<char>(in)), {});
  }
  const std::string json = ext == ".gltf" ? bytes : glb_json_chunk(bytes);
  // Parsed once: for the URIs here and for the extensions the render leaves out below.
  doc = nlohmann::json::parse(json, nullptr, false);
  if (prepare_json(path, doc, options)) {
    if (ext == ".gltf") {
      bytes = doc.dump();
    } else {
      // The same container with the new JSON chunk (padded with spaces to 4 bytes, as the spec asks).
      std::string chunk = doc.dump();
      while (chunk.size() % 4) chunk += ' ';
      std::string rest = bytes.substr(20 + json.size());
      std::string out = bytes.substr(0, 12);
      const uint32_t total = uint32_t(12 + 8 + chunk.size() + rest.size()), length = uint32_t(chunk.size());
      std::memcpy(&out[8], &total, 4);
      out.append(reinterpret_cast<const char*>(&length), 4);
      out.append(bytes, 16, 4);  // the chunk type (JSON)
      out += chunk;
      out += rest;
      bytes = std::move(out);
    }
  }
  tinygltf::TinyGLTF loader;
  if (decode_images) {
    loader.SetImageLoader(decode_image_naming_it, nullptr);
  } else {
    loader.SetImageLoader([](tinygltf::Image*, const int, std::string*, std::string*, int, int, const unsigned char*,
                             int, void*) { return true; },
                          nullptr);
  }
  std::string err, warn;
  bool ok = false;
  const std::string base_dir = fs::path(path).parent_path().string();
  try {
    ok = ext == ".glb"
             ? loader.LoadBinaryFromMemory(&model, &err, &warn, reinterpret_cast<const unsigned char*>(bytes.data()),
                                           unsigned(bytes.size()), base_dir)
             : loader.LoadASCIIFromString(&model, &err, &warn, bytes.data(), unsigned(bytes.size()), base_dir);
  } catch (const std::exception& e) {
    // tinygltf itself throws on some malformed files (found by fuzzing: a .glb whose JSON leaves
    // `buffers` empty reaches a vector::at), so its exceptions become this file's error too.
    ok = false;
    err = std::string("malformed file (tinygltf: ") + e.what() + ")";
  }
  if (!ok) {
    while (!err.empty() && (err.back() == '\n' || err.back() == ' ')) err.pop_back();
    throw std::runtime_error(path + ": cannot load glTF: " + (err.empty() ? std::string("unknown error") : err));
  }
  if (!warn.empty()) {
    while (!warn.empty() && warn.back() == '\n') warn.pop_back();
    log_warn("glTF loader warning", {{"file", path}, {"detail", warn}});
  }
}

}  // namespace
}  // namespace gltf

SceneAnimation load_gltf_animation(const std::string& path, const SceneLoadOptions& options) {
  tinygltf::Model model;
  nlohmann::json doc;
  gltf::read_gltf_model(path, options, false, model, doc);
  Scene unused;
  return gltf::Loader(path, model, unused).animation_only();
}

std::unique_ptr<Scene> load_gltf_scene(const std::string& path, SceneLoadStats* stats,
                                       const SceneLoadOptions& options) {
  tinygltf::Model model;
  nlohmann::json doc;
  gltf::read_gltf_model(path, options, true, model, doc);
  auto scene = std::make_unique<Scene>();
  scene->source_path = path;
  scene->ignored = gltf::ignored_extensions(doc);
  if (!scene->ignored.empty())
    log_warn("glTF extensions the render leaves out", {{"file", path}, {"ignored", ignored_summary(scene->ignored)}});
  gltf::Loader l(path, model, *scene, options.time);
  l.load();
  scene->commit();
  if (!l.lamps_.empty()) {
    const float radius = scene->bounds.empty() ? 1.0f : 0.5f * length(scene->bounds.hi - scene->bounds.lo);
    scene->lamps.build(std::move(l.lamps_), radius);
    log_info("lamps", {{"file", path}, {"count", std::to_string(scene->lamps.lamps().size())}});
  }
  scene->digest = sha256_files(gltf::referenced_files(path, model));
  scene->animation_channels = l.animation_.channels.size();
  if (options.time) {
    // The frame's pose is part of what was rendered: frames with equal poses have equal digests (and
    // share a learned grid), a static scene keeps its files' digest.
    scene->time = options.time;
    scene->pose_digest = l.animation_.pose_digest(*options.time);
    if (!scene->pose_digest.empty()) {
      const std::string both = scene->digest + ":pose:" + scene->pose_digest;
      scene->digest = sha256_hex(both.data(), both.size());
    }
  } else if (!l.animation_.empty()) {
    log_info("scene is animated; without a frame or time the nodes' own transforms render",
             {{"file", path}, {"channels", std::to_string(l.animation_.channels.size())}});
  }
  if (stats) {
    stats->skipped_primitives = l.skipped_;
    stats->instances = scene->instances.size();
    stats->prototypes = scene->meshes.size();
  }
  return scene;
}

}  // namespace envgrid
