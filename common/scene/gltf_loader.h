// glTF 2.0 (.gltf / .glb) -> Scene, through tinygltf. Loads what the shared scenes use and no more:
// triangle primitives (lists, strips, fans; any index type or none; attributes quantised or sparse),
// node hierarchy (matrix or TRS) posed by its animations at a time, perspective cameras, metallic-roughness materials
// with the extensions in material.h, textures (with KHR_texture_transform and two uv sets), vertex colours. Every
// failure throws std::runtime_error naming the file and the problem.
#pragma once
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "common/scene/animation.h"
#include "common/scene/scene.h"

namespace envgrid {

struct SceneLoadStats {
  size_t skipped_primitives = 0;  // non-triangle primitives
  size_t instances = 0, prototypes = 0;
};

// Farm scenes are untrusted: every URI must stay inside the scene's folder (no absolute paths, no '..',
// no URLs) and data URIs are size-limited.
struct SceneLoadOptions {
  bool confine_to_folder = false;
  size_t max_data_uri_bytes = size_t(64) << 20;
  // Seconds into the file's animations (common/scene/animation.h); unset: the nodes' own transforms.
  std::optional<double> time;
};

// The extensions a glTF file (.gltf text or .glb bytes) uses that the render leaves out, one line each
// ("KHR_materials_sheen: sheen ignored on 3 materials"); what Scene::ignored holds after loading it.
// The farm's server reads them from the scene's main file for the assembled EXR: only its JSON is read
// (the header and JSON chunk of a .glb, not its binary chunk).
std::vector<std::string> ignored_gltf_extensions_in_file(const std::string& path);
// Those lines as one metadata value, separated by "; ".
std::string ignored_summary(const std::vector<std::string>& ignored);

// RFC 3986 percent-decoding of a URI path ("%20" is a space, "+" stays a plus); a malformed escape
// throws std::runtime_error starting with `what`.
std::string decode_uri_path(const std::string& uri, const std::string& what);

// The file's animation channels, checked as load_gltf_scene checks them (textures are not decoded): the
// farm's server reads it to find the frames of a range whose poses are equal.
SceneAnimation load_gltf_animation(const std::string& path, const SceneLoadOptions& options = {});

std::unique_ptr<Scene> load_gltf_scene(const std::string& path, SceneLoadStats* stats = nullptr,
                                       const SceneLoadOptions& options = {});

}  // namespace envgrid
