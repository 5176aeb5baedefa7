// glTF URIs: percent-decoding, bundle confinement and the files a scene's digest covers (gltf_uri.h).
#include "common/scene/gltf_uri.h"

#include <filesystem>
#include <stdexcept>

namespace envgrid {

// RFC 3986 percent-decoding of a URI path: "%20" is a space, "+" stays a plus (glTF URIs are URIs, not
// form fields). Malformed escapes are refused, naming the field.
std::string decode_uri_path(const std::string& uri, const std::string& what) {
  auto hex = [](char c) {
    return c >= '0' && c <= '9'   ? c - '0'
           : c >= 'a' && c <= 'f' ? c - 'a' + 10
           : c >= 'A' && c <= 'F' ? c - 'A' + 10
                                  : -1;
  };
  std::string out;
  for (size_t i = 0; i < uri.size(); ++i) {
    if (uri[i] != '%') {
      out += uri[i];
      continue;
    }
    const int hi = i + 2 < uri.size() ? hex(uri[i + 1]) : -1, lo = i + 2 < uri.size() ? hex(uri[i + 2]) : -1;
    if (hi < 0 || lo < 0)
      throw std::runtime_error(what + " '" + uri + "': malformed percent-encoding at character " + std::to_string(i));
    out += char(hi * 16 + lo);
    i += 2;
  }
  return out;
}

namespace gltf {
namespace {

namespace fs = std::filesystem;

// tinygltf 2.7 decodes URIs as form fields ('+' becomes a space, always, with no way to turn it off): a
// decoded path is handed to it with '%' and '+' escaped, so that its decoding gives the path back.
std::string escape_for_tinygltf(const std::string& decoded) {
  std::string out;
  for (char c : decoded) out += c == '%' ? std::string("%25") : c == '+' ? std::string("%2B") : std::string(1, c);
  return out;
}

}  // namespace

std::vector<std::string> referenced_files(const std::string& path, const tinygltf::Model& model) {
  std::vector<std::string> files{path};
  fs::path dir = fs::path(path).parent_path();
  auto add = [&](const std::string& uri) {
    if (uri.empty() || uri.rfind("data:", 0) == 0) return;
    fs::path p = dir / decode_uri_path(uri, path + ": uri");
    if (fs::exists(p)) files.push_back(p.string());
  };
  for (const auto& b : model.buffers) add(b.uri);
  for (const auto& i : model.images) add(i.uri);
  return files;
}

bool prepare_json(const std::string& path, nlohmann::json& j, const SceneLoadOptions& options) {
  if (j.is_discarded() || !j.is_object()) return false;
  bool rewritten = false;
  for (const char* key : {"buffers", "images"}) {
    if (!j.contains(key) || !j[key].is_array()) continue;
    for (size_t i = 0; i < j[key].size(); ++i) {
      auto& e = j[key][i];
      if (!e.is_object() || !e.contains("uri") || !e["uri"].is_string()) continue;
      std::string uri = e["uri"].get<std::string>();
      std::string what = std::string(key) + "[" + std::to_string(i) + "].uri";
      if (uri.rfind("data:", 0) == 0) {
        if (uri.size() > options.max_data_uri_bytes * 4 / 3 + 64)
          throw std::runtime_error(path + ": " + what + ": data URI larger than the limit of " +
                                   std::to_string(options.max_data_uri_bytes) + " bytes");
        continue;
      }
      const std::string decoded = decode_uri_path(uri, path + ": " + what);
      if (decoded.find('\0') != std::string::npos)
        throw std::runtime_error(path + ": " + what + " '" + uri + "' decodes to a path with a NUL byte (refused)");
      if (options.confine_to_folder) {
        bool bad = decoded.empty() || decoded[0] == '/' || decoded.find(':') != std::string::npos ||
                   decoded.find('\\') != std::string::npos;
        for (size_t s = 0; !bad && s <= decoded.size();) {
          size_t e2 = decoded.find('/', s);
          if (e2 == std::string::npos) e2 = decoded.size();
          if (decoded.compare(s, e2 - s, "..") == 0) bad = true;
          s = e2 + 1;
        }
        if (bad)
          throw std::runtime_error(path + ": " + what + " '" + uri + "' refers outside the scene's bundle (refused)");
      }
      const std::string for_tinygltf = escape_for_tinygltf(decoded);
      if (for_tinygltf != uri) {
        e["uri"] = for_tinygltf;
        rewritten = true;
      }
    }
  }
  return rewritten;
}

}  // namespace gltf
}  // namespace envgrid
