// The report of the glTF extensions a file uses that the render leaves out (Scene::ignored, and the
// EXR's `ignored`), from the file's JSON alone.
#pragma once
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace envgrid::gltf {

// Every extension the file uses (listed in extensionsUsed or found on any object) that the loader does
// not model, with the number of objects of each top-level kind that carry it:
// "KHR_materials_sheen: sheen ignored on 3 materials".
std::vector<std::string> ignored_extensions(const nlohmann::json& j);

}  // namespace envgrid::gltf
