// The report of glTF extensions the render leaves out (gltf_ignored.h).
#include "common/scene/gltf_ignored.h"

#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <set>
#include <stdexcept>

#include "common/scene/gltf_internal.h"
#include "common/scene/gltf_loader.h"

namespace envgrid {
namespace gltf {
namespace {

// What a renderer that leaves an extension out loses, in a few words (the default: "the extension").
std::string ignored_feature(const std::string& ext) {
  static const std::map<std::string, std::string> kFeatures = {
      {"KHR_materials_clearcoat", "clearcoat"},
      {"KHR_materials_sheen", "sheen"},
      {"KHR_materials_volume", "volume absorption"},
      {"KHR_materials_iridescence", "iridescence"},
      {"KHR_materials_anisotropy", "anisotropy"},
      {"KHR_materials_unlit", "unlit shading"},
      {"KHR_materials_variants", "material variants (the default materials render)"},
      {"KHR_materials_dispersion", "dispersion"},
      {"KHR_materials_diffuse_transmission", "diffuse transmission"},
      {"KHR_materials_pbrSpecularGlossiness", "specular-glossiness materials"},
      {"KHR_xmp_json_ld", "XMP metadata"},
      {"KHR_animation_pointer", "animations"},
  };
  auto it = kFeatures.find(ext);
  return it != kFeatures.end() ? it->second : "the extension";
}

}  // namespace

std::vector<std::string> ignored_extensions(const nlohmann::json& j) {
  if (j.is_discarded() || !j.is_object()) return {};
  std::map<std::string, std::map<std::string, std::set<size_t>>> users;  // extension -> kind -> indices
  std::set<std::string> used;
  if (j.contains("extensionsUsed") && j["extensionsUsed"].is_array())
    for (const auto& e : j["extensionsUsed"])
      if (e.is_string()) used.insert(e.get<std::string>());
  std::function<void(const nlohmann::json&, const std::string&, size_t)> walk =
      [&](const nlohmann::json& v, const std::string& kind, size_t index) {
        if (v.is_object()) {
          for (auto it = v.begin(); it != v.end(); ++it) {
            if (it.key() == "extensions" && it.value().is_object())
              for (auto e = it.value().begin(); e != it.value().end(); ++e) {
                used.insert(e.key());
                users[e.key()][kind].insert(index);
              }
            walk(it.value(), kind, index);
          }
        } else if (v.is_array()) {
          for (const auto& x : v) walk(x, kind, index);
        }
      };
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (it.key() == "extensions" && it.value().is_object()) {
      for (auto e = it.value().begin(); e != it.value().end(); ++e) used.insert(e.key());
    } else if (it.value().is_array()) {
      for (size_t i = 0; i < it.value().size(); ++i) walk(it.value()[i], it.key(), i);
    }
  }
  std::vector<std::string> out;
  for (const std::string& ext : used) {
    if (kSupportedExtensions.count(ext)) continue;
    std::string on;
    for (const auto& [kind, indices] : users[ext]) {
      std::string noun = kind;
      if (indices.size() == 1 && noun.size() > 1 && noun.back() == 's') noun.pop_back();  // "1 material"
      on += (on.empty() ? "" : ", ") + std::to_string(indices.size()) + " " + noun;
    }
    out.push_back(ext + ": " + ignored_feature(ext) + " ignored" + (on.empty() ? "" : " on " + on));
  }
  // Animation channels the loader skips: morph-target weights, and targets without a node.
  size_t skipped_channels = 0;
  if (j.contains("animations") && j["animations"].is_array())
    for (const auto& a : j["animations"])
      if (a.is_object() && a.contains("channels") && a["channels"].is_array())
        for (const auto& c : a["channels"]) {
          if (!c.is_object() || !c.contains("target") || !c["target"].is_object()) continue;
          const auto& t = c["target"];
          if (!t.contains("node") || (t.contains("path") && t["path"] == "weights")) ++skipped_channels;
        }
  if (skipped_channels > 0)
    out.push_back("animations: morph-target weights ignored on " + std::to_string(skipped_channels) + " channel" +
                  (skipped_channels == 1 ? "" : "s"));
  return out;
}

}  // namespace gltf

std::vector<std::string> ignored_gltf_extensions_in_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(path + ": cannot open for reading");
  std::string header(20, '\0');
  in.read(header.data(), 20);
  header.resize(size_t(in.gcount()));
  std::string json;
  if (header.size() == 20 && header.compare(0, 4, "glTF") == 0) {
    uint32_t length = 0;
    std::memcpy(&length, header.data() + 12, 4);
    std::error_code ec;
    const auto size = std::filesystem::file_size(path, ec);
    if (ec || length > size - 20) return {};  // a chunk longer than the file: the workers reported it already
    json.resize(length);
    in.read(json.data(), std::streamsize(length));
    if (size_t(in.gcount()) != length) return {};  // truncated: the workers reported it already
  } else {
    json = header + std::string((std::istreambuf_iterator<char>(in)), {});
  }
  return gltf::ignored_extensions(nlohmann::json::parse(json, nullptr, false));
}

std::string ignored_summary(const std::vector<std::string>& ignored) {
  std::string out;
  for (const std::string& i : ignored) out += (out.empty() ? "" : "; ") + i;
  return out;
}

}  // namespace envgrid
