// glTF URIs and bundle confinement: what the loader checks of a file's buffer and image URIs before
// tinygltf opens anything (decode_uri_path is in gltf_loader.h), and the files a scene's digest covers.
#pragma once
#include <tiny_gltf.h>

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "common/scene/gltf_loader.h"

namespace envgrid::gltf {

// Checks the URIs of buffers and images of the parsed file `j` before tinygltf opens anything
// (confinement is checked on the decoded path, so "%2e%2e" is ".." too) and rewrites each for tinygltf;
// true when one was rewritten. A document that did not parse is left to tinygltf, which names the error.
bool prepare_json(const std::string& path, nlohmann::json& j, const SceneLoadOptions& options);

// The scene file and the files its buffers and images name: what its digest covers.
std::vector<std::string> referenced_files(const std::string& path, const tinygltf::Model& model);

}  // namespace envgrid::gltf
