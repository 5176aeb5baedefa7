#include "common/scene/gltf_writer.h"

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "common/image/image.h"
#include "common/scene/scene.h"

namespace envgrid {

MeshData make_quad(Vec3 c, Vec3 eu, Vec3 ev) {
  MeshData m;
  Vec3 n = normalize(cross(eu, ev));
  m.positions = {c, c + eu, c + eu + ev, c + ev};
  m.normals = {n, n, n, n};
  m.uvs = {{0, 1}, {1, 1}, {1, 0}, {0, 0}};
  m.indices = {0, 1, 2, 0, 2, 3};
  return m;
}

void append_mesh(MeshData& into, const MeshData& add) {
  uint32_t base = uint32_t(into.positions.size());
  into.positions.insert(into.positions.end(), add.positions.begin(), add.positions.end());
  into.normals.insert(into.normals.end(), add.normals.begin(), add.normals.end());
  into.uvs.insert(into.uvs.end(), add.uvs.begin(), add.uvs.end());
  for (uint32_t i : add.indices) into.indices.push_back(base + i);
}

MeshData make_box(Vec3 lo, Vec3 hi, bool inward) {
  MeshData m;
  Vec3 d = hi - lo;
  Vec3 ex(d.x, 0, 0), ey(0, d.y, 0), ez(0, 0, d.z);
  // Six outward faces: corner, two edges with cross(edge_u, edge_v) pointing out.
  const Vec3 corners[6][3] = {{lo, ey, ez},      {lo + ex, ez, ey}, {lo, ez, ex},
                              {lo + ey, ex, ez}, {lo, ex, ey},      {lo + ez, ey, ex}};
  for (auto& f : corners) {
    if (inward) append_mesh(m, make_quad(f[0], f[2], f[1]));
    else append_mesh(m, make_quad(f[0], f[1], f[2]));
  }
  return m;
}

MeshData make_sphere(Vec3 center, float radius, int rings, int segments) {
  MeshData m;
  for (int r = 0; r <= rings; ++r) {
    float theta = kPi * float(r) / float(rings);
    for (int s = 0; s <= segments; ++s) {
      float phi = 2 * kPi * float(s) / float(segments);
      Vec3 n(std::sin(theta) * std::cos(phi), std::cos(theta), std::sin(theta) * std::sin(phi));
      m.positions.push_back(center + n * radius);
      m.normals.push_back(n);
      m.uvs.push_back({float(s) / float(segments), float(r) / float(rings)});
    }
  }
  for (int r = 0; r < rings; ++r)
    for (int s = 0; s < segments; ++s) {
      uint32_t a = uint32_t(r * (segments + 1) + s), b = a + uint32_t(segments + 1);
      if (r != 0) m.indices.insert(m.indices.end(), {a, a + 1, b});
      if (r != rings - 1) m.indices.insert(m.indices.end(), {a + 1, b + 1, b});
    }
  return m;
}

int GltfWriter::add_material(const MaterialDesc& m) {
  materials_.push_back(m);
  return int(materials_.size()) - 1;
}
int GltfWriter::add_mesh(const MeshData& mesh, int material, const std::string& name) {
  meshes_.push_back({mesh, material, name});
  return int(meshes_.size()) - 1;
}
int GltfWriter::add_camera(float yfov, const std::string& name) {
  cameras_.push_back({yfov, name});
  return int(cameras_.size()) - 1;
}
int GltfWriter::add_node(const NodeDesc& node, bool root) {
  nodes_.push_back(node);
  int i = int(nodes_.size()) - 1;
  if (root) roots_.push_back(i);
  return i;
}

std::array<float, 4> look_at_rotation(Vec3 from, Vec3 to) {
  Camera c = Camera::look_at(from, to, 1.0f);
  // Rotation matrix columns: right, up, -forward (camera looks down -Z).
  Vec3 x = c.right, y = c.up, z = -c.forward;
  float m00 = x.x, m11 = y.y, m22 = z.z;
  float tr = m00 + m11 + m22;
  std::array<float, 4> q;
  if (tr > 0) {
    float s = std::sqrt(tr + 1) * 2;
    q = {(y.z - z.y) / s, (z.x - x.z) / s, (x.y - y.x) / s, 0.25f * s};
  } else if (m00 > m11 && m00 > m22) {
    float s = std::sqrt(1 + m00 - m11 - m22) * 2;
    q = {0.25f * s, (y.x + x.y) / s, (z.x + x.z) / s, (y.z - z.y) / s};
  } else if (m11 > m22) {
    float s = std::sqrt(1 + m11 - m00 - m22) * 2;
    q = {(y.x + x.y) / s, 0.25f * s, (z.y + y.z) / s, (z.x - x.z) / s};
  } else {
    float s = std::sqrt(1 + m22 - m00 - m11) * 2;
    q = {(z.x + x.z) / s, (z.y + y.z) / s, 0.25f * s, (x.y - y.x) / s};
  }
  return q;
}

int GltfWriter::add_camera_node(int camera, Vec3 from, Vec3 to, const std::string& name) {
  const std::array<float, 4> q = look_at_rotation(from, to);
  NodeDesc n;
  n.name = name;
  n.camera = camera;
  n.translation = from;
  n.rotation = q;
  return add_node(n);
}

namespace {
using json = nlohmann::json;

struct BinBuilder {
  std::vector<unsigned char> bytes;
  json views = json::array(), accessors = json::array();
  int add(const void* data, size_t size, int count, const char* type, int component, int target, json minv = nullptr,
          json maxv = nullptr) {
    while (bytes.size() % 4) bytes.push_back(0);
    size_t offset = bytes.size();
    bytes.resize(offset + size);
    std::memcpy(bytes.data() + offset, data, size);
    views.push_back({{"buffer", 0}, {"byteOffset", offset}, {"byteLength", size}});
    if (target != 0) views.back()["target"] = target;
    json acc = {{"bufferView", int(views.size()) - 1}, {"componentType", component}, {"count", count}, {"type", type}};
    if (!minv.is_null()) acc["min"] = minv;
    if (!maxv.is_null()) acc["max"] = maxv;
    accessors.push_back(acc);
    return int(accessors.size()) - 1;
  }
};
}  // namespace

int GltfWriter::add_animation(const AnimationDesc& animation) {
  animations_.push_back(animation);
  return int(animations_.size()) - 1;
}

void GltfWriter::write(const std::string& gltf_path) const {
  namespace fs = std::filesystem;
  fs::path path(gltf_path);
  std::string bin_name = path.stem().string() + ".bin";
  BinBuilder bin;
  json j;
  j["asset"] = {{"version", "2.0"}, {"generator", "envgrid gltf_writer"}};
  bool uses_specular = false;
  json mats = json::array(), images = json::array(), textures = json::array();
  for (const auto& m : materials_) {
    json jm = {{"name", m.name},
               {"pbrMetallicRoughness",
                {{"baseColorFactor", {m.base_color.x, m.base_color.y, m.base_color.z, 1.0}},
                 {"metallicFactor", m.metallic},
                 {"roughnessFactor", m.roughness}}},
               {"doubleSided", m.double_sided}};
    if (!m.base_color_texture_uri.empty()) {
      images.push_back({{"uri", m.base_color_texture_uri}});
      textures.push_back({{"source", int(images.size()) - 1}});
      jm["pbrMetallicRoughness"]["baseColorTexture"] = {{"index", int(textures.size()) - 1}};
    }
    if (!is_black(m.emissive)) jm["emissiveFactor"] = {m.emissive.x, m.emissive.y, m.emissive.z};
    json ext = json::object();
    if (m.specular) {
      ext["KHR_materials_specular"] = {{"specularFactor", *m.specular}};
      uses_specular = true;
    }
    if (m.emissive_strength != 1) ext["KHR_materials_emissive_strength"] = {{"emissiveStrength", m.emissive_strength}};
    if (m.transmission > 0) ext["KHR_materials_transmission"] = {{"transmissionFactor", m.transmission}};
    if (!ext.empty()) jm["extensions"] = ext;
    mats.push_back(jm);
  }
  json meshes = json::array();
  for (const auto& mr : meshes_) {
    const MeshData& md = mr.data;
    Vec3 lo(1e30f), hi(-1e30f);
    for (auto p : md.positions) {
      lo = vmin(lo, p);
      hi = vmax(hi, p);
    }
    json attrs;
    attrs["POSITION"] = bin.add(md.positions.data(), md.positions.size() * 12, int(md.positions.size()), "VEC3", 5126,
                                34962, {lo.x, lo.y, lo.z}, {hi.x, hi.y, hi.z});
    if (!md.normals.empty())
      attrs["NORMAL"] = bin.add(md.normals.data(), md.normals.size() * 12, int(md.normals.size()), "VEC3", 5126, 34962);
    if (!md.uvs.empty())
      attrs["TEXCOORD_0"] = bin.add(md.uvs.data(), md.uvs.size() * 8, int(md.uvs.size()), "VEC2", 5126, 34962);
    json prim = {{"attributes", attrs}, {"mode", 4}};
    if (!md.indices.empty())
      prim["indices"] =
          bin.add(md.indices.data(), md.indices.size() * 4, int(md.indices.size()), "SCALAR", 5125, 34963);
    if (mr.material >= 0) prim["material"] = mr.material;
    meshes.push_back({{"name", mr.name}, {"primitives", json::array({prim})}});
  }
  json cams = json::array();
  for (const auto& [yfov, name] : cameras_)
    cams.push_back({{"name", name}, {"type", "perspective"}, {"perspective", {{"yfov", yfov}, {"znear", 0.01}}}});
  json nodes = json::array();
  for (const auto& n : nodes_) {
    json jn = {{"name", n.name},
               {"translation", {n.translation.x, n.translation.y, n.translation.z}},
               {"rotation", {n.rotation[0], n.rotation[1], n.rotation[2], n.rotation[3]}},
               {"scale", {n.scale.x, n.scale.y, n.scale.z}}};
    if (n.mesh >= 0) jn["mesh"] = n.mesh;
    if (n.camera >= 0) jn["camera"] = n.camera;
    if (!n.children.empty()) jn["children"] = n.children;
    nodes.push_back(jn);
  }
  json animations = json::array();
  for (const auto& a : animations_) {
    json channels = json::array(), samplers = json::array();
    for (const auto& c : a.channels) {
      const char* type = c.path == "rotation" ? "VEC4" : "VEC3";
      const int components = c.path == "rotation" ? 4 : 3;
      const float t_lo = c.times.empty() ? 0.0f : c.times.front(), t_hi = c.times.empty() ? 0.0f : c.times.back();
      const int input =
          bin.add(c.times.data(), c.times.size() * 4, int(c.times.size()), "SCALAR", 5126, 0, {t_lo}, {t_hi});
      const int output =
          bin.add(c.values.data(), c.values.size() * 4, int(c.values.size()) / components, type, 5126, 0);
      samplers.push_back({{"input", input}, {"output", output}, {"interpolation", c.interpolation}});
      channels.push_back({{"sampler", int(samplers.size()) - 1}, {"target", {{"node", c.node}, {"path", c.path}}}});
    }
    animations.push_back({{"name", a.name}, {"channels", channels}, {"samplers", samplers}});
  }
  if (!animations.empty()) j["animations"] = animations;
  if (uses_specular) j["extensionsUsed"].push_back("KHR_materials_specular");
  for (const auto& m : materials_) {
    if (m.emissive_strength != 1 && !j["extensionsUsed"].contains("KHR_materials_emissive_strength"))
      j["extensionsUsed"].push_back("KHR_materials_emissive_strength");
    if (m.transmission > 0 && !j["extensionsUsed"].contains("KHR_materials_transmission"))
      j["extensionsUsed"].push_back("KHR_materials_transmission");
  }
  j["scene"] = 0;
  j["scenes"] = json::array({{{"nodes", roots_}}});
  j["nodes"] = nodes;
  if (!meshes.empty()) j["meshes"] = meshes;
  if (!mats.empty()) j["materials"] = mats;
  if (!cams.empty()) j["cameras"] = cams;
  if (!images.empty()) {
    j["images"] = images;
    j["textures"] = textures;
  }
  if (!bin.bytes.empty()) {
    j["buffers"] = json::array({{{"uri", bin_name}, {"byteLength", bin.bytes.size()}}});
    j["bufferViews"] = bin.views;
    j["accessors"] = bin.accessors;
    std::ofstream b(path.parent_path() / bin_name, std::ios::binary);
    b.write(reinterpret_cast<const char*>(bin.bytes.data()), std::streamsize(bin.bytes.size()));
    if (!b) throw std::runtime_error((path.parent_path() / bin_name).string() + ": write failed");
  }
  std::ofstream f(path);
  f << j.dump(1);
  if (!f) throw std::runtime_error(gltf_path + ": write failed");
}

void write_env_exr(const std::string& path, int width, int height, const std::vector<Vec3>& texels) {
  Image img(width, height);
  for (size_t i = 0; i < texels.size(); ++i) {
    img.rgba[i * 4 + 0] = texels[i].x;
    img.rgba[i * 4 + 1] = texels[i].y;
    img.rgba[i * 4 + 2] = texels[i].z;
    img.rgba[i * 4 + 3] = 1.0f;
  }
  write_exr(path, img, {});
}

}  // namespace envgrid
