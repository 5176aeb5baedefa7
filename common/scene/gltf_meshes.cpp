// The glTF loader's meshes: each one's triangle primitives (lists, strips, fans) with their attributes,
// loaded once as a prototype that every node using it instances, tangents made for normal maps.
#include <cmath>

#include "common/scene/gltf_internal.h"

namespace envgrid::gltf {
namespace {

std::vector<uint32_t> to_triangle_list(const std::vector<uint32_t>& idx, int mode) {
  std::vector<uint32_t> out;
  if (mode == TINYGLTF_MODE_TRIANGLES) {
    out.assign(idx.begin(), idx.begin() + (idx.size() / 3) * 3);
  } else if (mode == TINYGLTF_MODE_TRIANGLE_STRIP) {
    for (size_t i = 2; i < idx.size(); ++i) {
      if (i % 2 == 0) out.insert(out.end(), {idx[i - 2], idx[i - 1], idx[i]});
      else out.insert(out.end(), {idx[i - 1], idx[i - 2], idx[i]});
    }
  } else {
    for (size_t i = 2; i < idx.size(); ++i) out.insert(out.end(), {idx[0], idx[i - 1], idx[i]});
  }
  return out;
}

// Per-vertex tangents from UV derivatives (glTF asks for MikkTSpace when TANGENT is absent; this is
// the same construction without MikkTSpace's splitting rules).
// From the normal map's uvs as it samples them (its set, through its transform: a rotated map turns
// its tangent frame with it).
void compute_tangents(Primitive& prim, const TextureSlot& normal) {
  size_t nv = prim.positions.size();
  std::vector<Vec2> uvs = prim.uv_set(normal.texcoord);
  for (Vec2& uv : uvs) uv = normal.apply(uv);
  std::vector<Vec3> tan(nv), bit(nv);
  for (size_t t = 0; t + 2 < prim.indices.size(); t += 3) {
    uint32_t a = prim.indices[t], b = prim.indices[t + 1], c = prim.indices[t + 2];
    Vec3 e1 = prim.positions[b] - prim.positions[a], e2 = prim.positions[c] - prim.positions[a];
    float du1 = uvs[b].x - uvs[a].x, dv1 = uvs[b].y - uvs[a].y;
    float du2 = uvs[c].x - uvs[a].x, dv2 = uvs[c].y - uvs[a].y;
    float det = du1 * dv2 - du2 * dv1;
    if (std::abs(det) < 1e-20f) continue;
    float r = 1.0f / det;
    // glTF uv has v pointing down the image; the tangent frame's bitangent follows +v of the texture.
    Vec3 tt = (e1 * dv2 - e2 * dv1) * r, bb = (e2 * du1 - e1 * du2) * r;
    for (uint32_t v : {a, b, c}) {
      tan[v] += tt;
      bit[v] += bb;
    }
  }
  prim.tangents.resize(nv);
  prim.tangent_signs.resize(nv);
  for (size_t v = 0; v < nv; ++v) {
    Vec3 n = prim.normals.empty() ? Vec3(0, 0, 1) : prim.normals[v];
    Vec3 t = normalize(tan[v] - n * dot(n, tan[v]));
    prim.tangents[v] = t;
    // glTF normal maps: green = +v of the uv (up in the texture is -v), so flip the handedness.
    prim.tangent_signs[v] = dot(cross(n, t), bit[v]) < 0 ? 1.0f : -1.0f;
  }
}

}  // namespace

int Loader::prototype(int mesh_index) {
  if (prototype_of_mesh_[mesh_index] != -2) return prototype_of_mesh_[mesh_index];
  const auto& gm = model_.meshes[mesh_index];
  MeshPrototype proto;
  proto.name = gm.name;
  for (size_t p = 0; p < gm.primitives.size(); ++p) {
    const auto& gp = gm.primitives[p];
    std::string what = "mesh " + std::to_string(mesh_index) + " '" + gm.name + "' primitive " + std::to_string(p);
    const std::string prim_path = "meshes[" + std::to_string(mesh_index) + "].primitives[" + std::to_string(p) + "]";
    if (gp.mode < -1 || gp.mode > TINYGLTF_MODE_TRIANGLE_FAN)
      fail(prim_path + ".mode = " + std::to_string(gp.mode) + " is not a glTF primitive mode (0 to 6)");
    present_index(gp.material, model_.materials.size(), prim_path + ".material", "materials");
    present_index(gp.indices, model_.accessors.size(), prim_path + ".indices", "accessors");
    for (const auto& [name, index] : gp.attributes)
      present_index(index, model_.accessors.size(), prim_path + ".attributes." + name, "accessors");
    int mode = gp.mode < 0 ? TINYGLTF_MODE_TRIANGLES : gp.mode;
    if (mode != TINYGLTF_MODE_TRIANGLES && mode != TINYGLTF_MODE_TRIANGLE_STRIP && mode != TINYGLTF_MODE_TRIANGLE_FAN) {
      ++skipped_;
      continue;
    }
    auto pos_it = gp.attributes.find("POSITION");
    if (pos_it == gp.attributes.end()) fail(what + ": no POSITION attribute");
    Primitive prim;
    auto pos = read_floats(pos_it->second, 3, what + " POSITION");
    size_t nv = pos.size() / 3;
    prim.positions.resize(nv);
    for (size_t i = 0; i < nv; ++i) {
      prim.positions[i] = Vec3(pos[3 * i], pos[3 * i + 1], pos[3 * i + 2]);
      if (!is_finite(prim.positions[i])) fail(what + ": POSITION " + std::to_string(i) + " is not finite");
    }
    if (auto it = gp.attributes.find("NORMAL"); it != gp.attributes.end()) {
      auto n = read_floats(it->second, 3, what + " NORMAL");
      if (n.size() / 3 != nv) fail(what + ": NORMAL count differs from POSITION count");
      prim.normals.resize(nv);
      for (size_t i = 0; i < nv; ++i) prim.normals[i] = Vec3(n[3 * i], n[3 * i + 1], n[3 * i + 2]);
    }
    if (auto it = gp.attributes.find("TEXCOORD_0"); it != gp.attributes.end()) {
      auto t = read_floats(it->second, 2, what + " TEXCOORD_0");
      if (t.size() / 2 != nv) fail(what + ": TEXCOORD_0 count differs from POSITION count");
      prim.uvs.resize(nv);
      for (size_t i = 0; i < nv; ++i) prim.uvs[i] = Vec2{t[2 * i], t[2 * i + 1]};
    }
    if (auto it = gp.attributes.find("COLOR_0"); it != gp.attributes.end()) {
      // VEC3 or VEC4, float or normalised unsigned byte / short (read_floats normalises), linear.
      const int components = it->second >= 0 && it->second < int(model_.accessors.size())
                                 ? tinygltf::GetNumComponentsInType(model_.accessors[it->second].type)
                                 : 0;
      if (components != 3 && components != 4) fail(what + ": COLOR_0 is not VEC3 or VEC4");
      auto c = read_floats(it->second, components, what + " COLOR_0");
      if (c.size() / components != nv) fail(what + ": COLOR_0 count differs from POSITION count");
      prim.colors.resize(nv);
      for (size_t i = 0; i < nv; ++i) {
        const float* v = &c[i * components];
        prim.colors[i] = {v[0], v[1], v[2], components == 4 ? v[3] : 1.0f};
        for (int k = 0; k < components; ++k)
          if (!(v[k] >= 0 && v[k] <= 1)) fail(what + ": COLOR_0 " + std::to_string(i) + " is outside [0, 1]");
      }
    }
    if (auto it = gp.attributes.find("TEXCOORD_1"); it != gp.attributes.end()) {
      auto t = read_floats(it->second, 2, what + " TEXCOORD_1");
      if (t.size() / 2 != nv) fail(what + ": TEXCOORD_1 count differs from POSITION count");
      prim.uvs1.resize(nv);
      for (size_t i = 0; i < nv; ++i) prim.uvs1[i] = Vec2{t[2 * i], t[2 * i + 1]};
    }
    std::vector<uint32_t> idx;
    if (gp.indices >= 0) {
      idx = read_indices(gp.indices, what + " indices");
    } else {
      idx.resize(nv);
      for (size_t i = 0; i < nv; ++i) idx[i] = uint32_t(i);
    }
    for (size_t i = 0; i < idx.size(); ++i)
      if (idx[i] >= nv)
        fail(what + ": index " + std::to_string(idx[i]) + " at position " + std::to_string(i) +
             " is past the vertex count " + std::to_string(nv));
    prim.indices = to_triangle_list(idx, mode);
    if (prim.indices.empty()) continue;
    prim.material = gp.material;  // checked above: -1 (absent: the default material) or one of the file's
    if (const TextureSlot& normal = scene_.material(prim.material).normal_texture;
        normal.texture >= 0 && !prim.uv_set(normal.texcoord).empty())
      compute_tangents(prim, normal);
    proto.primitives.push_back(std::move(prim));
  }
  int result = -1;
  if (!proto.primitives.empty()) {
    scene_.meshes.push_back(std::move(proto));
    result = int(scene_.meshes.size()) - 1;
  }
  prototype_of_mesh_[mesh_index] = result;
  return result;
}

}  // namespace envgrid::gltf
