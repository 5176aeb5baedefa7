#include "server/job_admission.h"

#include <cstring>
#include <filesystem>

#include "common/farm/render_options.h"
#include "common/scene/animation.h"
#include "common/scene/gltf_loader.h"
#include "common/util/sha256.h"
#include "server/job_store.h"

namespace envgrid {

using json = nlohmann::json;
namespace fs = std::filesystem;

namespace {

// Files a .gltf or .glb names (buffers, images), read from its JSON.
std::vector<std::string> referenced_uris(const std::vector<uint8_t>& bytes, bool glb) {
  std::string text(bytes.begin(), bytes.end());
  if (glb) {
    if (text.size() < 20 || text.compare(0, 4, "glTF") != 0) throw std::runtime_error("not a binary glTF (bad magic)");
    uint32_t len;
    std::memcpy(&len, text.data() + 12, 4);
    if (size_t(len) + 20 > text.size()) throw std::runtime_error("binary glTF truncated");
    text = text.substr(20, len);
  }
  json j = json::parse(text, nullptr, false);
  if (j.is_discarded() || !j.is_object()) throw std::runtime_error("malformed glTF JSON");
  std::vector<std::string> out;
  for (const char* key : {"buffers", "images"})
    if (j.contains(key) && j[key].is_array())
      for (const auto& e : j[key])
        if (e.is_object() && e.contains("uri") && e["uri"].is_string()) out.push_back(e["uri"].get<std::string>());
  return out;
}

std::string parent_of(const std::string& p) {
  auto k = p.find_last_of('/');
  return k == std::string::npos ? "" : p.substr(0, k + 1);
}

// The scene's animation, read from its bundle laid out (hard links, or copies) in a scratch folder.
SceneAnimation bundle_animation(const JobRequest& r, const AssetStore& assets, const std::string& state_dir) {
  const fs::path dir = fs::path(state_dir) / "tmp" / ("bundle-" + random_hex(8));
  SceneAnimation animation;
  try {
    for (const auto& [path, digest] : r.scene.files) {
      const fs::path to = dir / path;
      fs::create_directories(to.parent_path());
      std::error_code ec;
      fs::create_hard_link(assets.path(digest), to, ec);
      if (ec) fs::copy_file(assets.path(digest), to);
    }
    SceneLoadOptions options;
    options.confine_to_folder = true;
    animation = load_gltf_animation((dir / r.scene.main).string(), options);
  } catch (...) {
    std::error_code ec;
    fs::remove_all(dir, ec);
    throw;
  }
  std::error_code ec;
  fs::remove_all(dir, ec);
  return animation;
}

}  // namespace

std::string check_bundle(const JobRequest& r, const AssetStore& assets, const BundleLimits& limits) {
  for (const auto& [path, digest] : r.scene.files)
    if (!assets.has(digest)) return "scene.files." + path + ": asset " + digest + " has not been uploaded";
  if (!assets.has(r.env)) return "env: asset " + r.env + " has not been uploaded";
  bool glb = r.scene.main.size() > 4 && r.scene.main.substr(r.scene.main.size() - 4) == ".glb";
  std::vector<std::string> uris;
  try {
    uris = referenced_uris(assets.read(r.scene.files.at(r.scene.main), limits.max_asset_bytes), glb);
  } catch (const std::exception& e) {
    return "scene.main " + r.scene.main + ": " + e.what();
  }
  const std::string base = parent_of(r.scene.main);
  for (const auto& uri : uris) {
    if (uri.rfind("data:", 0) == 0) {
      if (uri.size() > limits.max_data_uri_bytes * 4 / 3 + 64)
        return "scene " + r.scene.main + ": a data URI exceeds the size limit";
      continue;
    }
    std::string full = base + uri;
    if (!is_safe_bundle_path(uri) || !is_safe_bundle_path(full))
      return "scene " + r.scene.main + " references '" + uri +
             "', which is outside its bundle (absolute, '..' or a URL): refused";
    if (!r.scene.files.count(full))
      return "scene " + r.scene.main + " references '" + uri + "', which is not in scene.files";
  }
  return "";
}

std::string grid_key(const JobRequest& r) {
  const std::string s = grid_key_inputs(r).dump();
  return sha256_hex(s.data(), s.size());
}

std::vector<std::string> frame_grid_keys(const JobRequest& r, const AssetStore& assets, const std::string& state_dir) {
  const std::string base = grid_key(r);
  const std::vector<int> frames = r.frame_numbers();
  const bool posed = r.frames || r.frame.frame || r.frame.time;
  if (!posed) return std::vector<std::string>(frames.size(), base);
  const SceneAnimation animation = bundle_animation(r, assets, state_dir);
  std::vector<std::string> keys;
  for (int f : frames) {
    const std::string pose = animation.pose_digest(*r.frame_params(f).animation_time());
    const std::string both = base + ":pose:" + pose;
    keys.push_back(pose.empty() ? base : sha256_hex(both.data(), both.size()));
  }
  return keys;
}

}  // namespace envgrid
