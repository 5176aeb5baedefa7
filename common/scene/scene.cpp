#include "common/scene/scene.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <stdexcept>

#include "common/sampling/rng.h"
#include "common/util/log.h"

namespace envgrid {
namespace {

// Embree calls this from C code: log, never throw through it.
void embree_error(void*, RTCError code, const char* str) {
  log_error("embree error", {{"code", std::to_string(int(code))}, {"detail", str ? str : ""}});
}

// Alpha cut-outs and stochastic blend coverage, for both closest-hit and shadow queries.
void alpha_filter(const RTCFilterFunctionNArguments* args) {
  const Primitive* prim = static_cast<const Primitive*>(args->geometryUserPtr);
  const Scene* scene = prim->scene;
  const Material& m = scene->material(prim->material);
  for (unsigned i = 0; i < args->N; ++i) {
    if (args->valid[i] != -1) continue;
    unsigned tri = RTCHitN_primID(args->hit, args->N, i);
    float u = RTCHitN_u(args->hit, args->N, i), v = RTCHitN_v(args->hit, args->N, i);
    float alpha = scene->alpha_at(*prim, tri, u, v);
    bool keep;
    if (m.alpha_mode == AlphaMode::mask) {
      keep = alpha >= m.alpha_cutoff;
    } else {
      // Blend: coverage decided by a hash of the ray and hit point, so it is deterministic.
      uint64_t key = mix64((uint64_t(std::bit_cast<uint32_t>(RTCRayN_dir_x(args->ray, args->N, i))) << 32) ^
                           std::bit_cast<uint32_t>(RTCRayN_org_y(args->ray, args->N, i)));
      key = mix64(key ^ (uint64_t(tri) << 32) ^ std::bit_cast<uint32_t>(u) ^
                  (uint64_t(std::bit_cast<uint32_t>(v)) << 16));
      keep = float(key >> 40) * 0x1.0p-24f < alpha;
    }
    if (!keep) args->valid[i] = 0;
  }
}

}  // namespace

Camera Camera::look_at(Vec3 from, Vec3 to, float yfov_radians, Vec3 world_up) {
  Camera c;
  c.position = from;
  c.forward = normalize(to - from);
  if (length(cross(c.forward, world_up)) < 1e-6f)
    world_up = std::abs(c.forward.z) < 0.9f ? Vec3(0, 0, 1) : Vec3(1, 0, 0);
  c.right = normalize(cross(c.forward, world_up));
  c.up = cross(c.right, c.forward);
  c.yfov = yfov_radians;
  return c;
}

Scene::Scene() {
  device_ = rtcNewDevice(nullptr);
  if (!device_) throw std::runtime_error("cannot create the Embree device");
  rtcSetDeviceErrorFunction(device_, embree_error, nullptr);
  default_material_.name = "glTF default";
}

Scene::~Scene() {
  for (auto& m : meshes)
    if (m.rtc) rtcReleaseScene(m.rtc);
  if (top_) rtcReleaseScene(top_);
  if (device_) rtcReleaseDevice(device_);
}

void Scene::commit() {
  triangle_count = 0;
  for (auto& mesh : meshes) {
    mesh.rtc = rtcNewScene(device_);
    rtcSetSceneFlags(mesh.rtc, RTC_SCENE_FLAG_ROBUST);
    for (unsigned p = 0; p < mesh.primitives.size(); ++p) {
      Primitive& prim = mesh.primitives[p];
      prim.scene = this;
      const size_t vertex_count = prim.positions.size();
      prim.positions.push_back(Vec3());  // Embree may read 16 bytes of the last vertex
      RTCGeometry g = rtcNewGeometry(device_, RTC_GEOMETRY_TYPE_TRIANGLE);
      rtcSetSharedGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, prim.positions.data(), 0,
                                 sizeof(Vec3), vertex_count);
      rtcSetSharedGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, prim.indices.data(), 0,
                                 3 * sizeof(uint32_t), prim.triangle_count());
      const Material& m = material(prim.material);
      if (m.alpha_mode != AlphaMode::opaque) {
        rtcSetGeometryUserData(g, &prim);
        rtcSetGeometryIntersectFilterFunction(g, alpha_filter);
        rtcSetGeometryOccludedFilterFunction(g, alpha_filter);
      }
      rtcCommitGeometry(g);
      rtcAttachGeometryByID(mesh.rtc, g, p);
      rtcReleaseGeometry(g);
    }
    rtcCommitScene(mesh.rtc);
  }
  top_ = rtcNewScene(device_);
  rtcSetSceneFlags(top_, RTC_SCENE_FLAG_ROBUST);
  for (unsigned i = 0; i < instances.size(); ++i) {
    const Instance& inst = instances[i];
    RTCGeometry g = rtcNewGeometry(device_, RTC_GEOMETRY_TYPE_INSTANCE);
    rtcSetGeometryInstancedScene(g, meshes[inst.mesh].rtc);
    rtcSetGeometryTransform(g, 0, RTC_FORMAT_FLOAT4X4_COLUMN_MAJOR, inst.to_world.m);
    rtcCommitGeometry(g);
    rtcAttachGeometryByID(top_, g, i);
    rtcReleaseGeometry(g);
    for (const auto& prim : meshes[inst.mesh].primitives) {
      triangle_count += prim.triangle_count();
      for (size_t k = 0; k + 1 < prim.positions.size(); ++k) bounds.extend(inst.to_world.point(prim.positions[k]));
    }
  }
  rtcCommitScene(top_);
  float extent = 0;
  if (!bounds.empty())
    for (int c = 0; c < 3; ++c) extent = std::max({extent, std::abs(bounds.lo[c]), std::abs(bounds.hi[c])});
  // The paper's 1/65536, or 2^-18 of the largest coordinate when that is smaller (a scene smaller than 4):
  // larger scenes keep the paper's value, which the ulp offsets take over from at 1/32.
  if (extent > 0 && std::isfinite(extent))
    ray_offset_near_zero = std::clamp(extent * 3.814697265625e-6f, 1e-30f, 1.0f / 65536.0f);
}

bool Scene::intersect(Vec3 o, Vec3 d, float tmax, RayHit& hit) const {
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  RTCRayHit rh;
  rh.ray.org_x = o.x;
  rh.ray.org_y = o.y;
  rh.ray.org_z = o.z;
  rh.ray.dir_x = d.x;
  rh.ray.dir_y = d.y;
  rh.ray.dir_z = d.z;
  rh.ray.tnear = 0;
  rh.ray.tfar = tmax;
  rh.ray.time = 0;
  rh.ray.mask = 0xffffffffu;
  rh.ray.id = 0;
  rh.ray.flags = 0;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(top_, &ctx, &rh);
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return false;
  hit.t = rh.ray.tfar;
  hit.u = rh.hit.u;
  hit.v = rh.hit.v;
  hit.instance = rh.hit.instID[0];
  hit.primitive_index = rh.hit.geomID;
  hit.triangle = rh.hit.primID;
  return true;
}

bool Scene::occluded(Vec3 o, Vec3 d, float tmax) const {
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  RTCRay r;
  r.org_x = o.x;
  r.org_y = o.y;
  r.org_z = o.z;
  r.dir_x = d.x;
  r.dir_y = d.y;
  r.dir_z = d.z;
  r.tnear = 0;
  r.tfar = tmax;
  r.time = 0;
  r.mask = 0xffffffffu;
  r.id = 0;
  r.flags = 0;
  rtcOccluded1(top_, &ctx, &r);
  return r.tfar < 0;
}

namespace {

// A uv set at barycentrics (u, v) of the triangle with vertices idx; (0, 0) where the set is absent.
Vec2 interpolate(const std::vector<Vec2>& uvs, const uint32_t* idx, float u, float v) {
  if (uvs.empty()) return {0, 0};
  const Vec2 a = uvs[idx[0]], b = uvs[idx[1]], c = uvs[idx[2]];
  const float w = 1 - u - v;
  return {w * a.x + u * b.x + v * c.x, w * a.y + u * b.y + v * c.y};
}

// COLOR_0 likewise; white where absent.
Rgba interpolate(const std::vector<Rgba>& colors, const uint32_t* idx, float u, float v) {
  if (colors.empty()) return {};
  const Rgba &a = colors[idx[0]], &b = colors[idx[1]], &c = colors[idx[2]];
  const float w = 1 - u - v;
  return {w * a.r + u * b.r + v * c.r, w * a.g + u * b.g + v * c.g, w * a.b + u * b.b + v * c.b,
          w * a.a + u * b.a + v * c.a};
}

}  // namespace

float Scene::alpha_at(const Primitive& prim, unsigned tri, float u, float v) const {
  const Material& m = material(prim.material);
  const uint32_t* idx = &prim.indices[3 * tri];
  float alpha = m.base_alpha;
  if (!prim.colors.empty()) alpha *= interpolate(prim.colors, idx, u, v).a;
  if (m.base_color_texture.texture >= 0) {
    const Vec2 uv = interpolate(prim.uv_set(m.base_color_texture.texcoord), idx, u, v);
    alpha *= textures[m.base_color_texture.texture].sample(m.base_color_texture.apply(uv)).a;
  }
  return alpha;
}

SurfaceHit Scene::surface(const RayHit& hit, Vec3 direction) const {
  const Instance& inst = instances[hit.instance];
  const Primitive& prim = meshes[inst.mesh].primitives[hit.primitive_index];
  const uint32_t* idx = &prim.indices[3 * hit.triangle];
  const float u = hit.u, v = hit.v, w = 1 - u - v;
  Vec3 p0 = inst.to_world.point(prim.positions[idx[0]]);
  Vec3 p1 = inst.to_world.point(prim.positions[idx[1]]);
  Vec3 p2 = inst.to_world.point(prim.positions[idx[2]]);
  SurfaceHit s;
  s.position = p0 * w + p1 * u + p2 * v;
  s.error_scale = max_component(vmax(
      vmax(Vec3(std::abs(p0.x), std::abs(p0.y), std::abs(p0.z)), Vec3(std::abs(p1.x), std::abs(p1.y), std::abs(p1.z))),
      Vec3(std::abs(p2.x), std::abs(p2.y), std::abs(p2.z))));
  Vec3 ng = cross(p1 - p0, p2 - p0);
  float len = length(ng);
  // Degenerate triangle: any normal facing the ray keeps shading finite.
  s.geometric_normal = len > 0 && std::isfinite(len) ? ng / len : -normalize(direction);
  s.material = prim.material;
  s.uv = interpolate(prim.uvs, idx, u, v);
  s.uv1 = interpolate(prim.uvs1, idx, u, v);
  s.color = interpolate(prim.colors, idx, u, v);
  Vec3 ns = s.geometric_normal;
  if (!prim.normals.empty()) {
    const Vec3 n0 = prim.normals[idx[0]], n1 = prim.normals[idx[1]], n2 = prim.normals[idx[2]];
    const Vec3 n_obj = n0 * w + n1 * u + n2 * v;
    Vec3 n = normalize(inst.normal_to_world.vector(n_obj));
    if (length(n) > 0.5f && is_finite(n)) {
      ns = n;
      s.smooth = true;
      s.smooth_normal = n;
      s.primitive = &prim;
      s.instance = &inst;
      s.triangle = idx;
      s.bary_u = u;
      s.bary_v = v;
    }
  }
  const Material& m = material(prim.material);
  // Tangents exist only where the normal map's uv set does (the loader built them from those uvs).
  if (m.normal_texture.texture >= 0 && !prim.tangents.empty()) {
    Vec3 t = prim.tangents[idx[0]] * w + prim.tangents[idx[1]] * u + prim.tangents[idx[2]] * v;
    t = inst.to_world.vector(t);
    t = normalize(t - ns * dot(ns, t));
    if (length(t) > 0.5f) {
      float sign = prim.tangent_signs[idx[0]];
      Vec3 b = cross(ns, t) * sign;
      Rgba tex = textures[m.normal_texture.texture].sample(m.normal_texture.uv(s.uv, s.uv1));
      Vec3 tn((2 * tex.r - 1) * m.normal_scale, (2 * tex.g - 1) * m.normal_scale, 2 * tex.b - 1);
      Vec3 mapped = normalize(t * tn.x + b * tn.y + ns * tn.z);
      if (length(mapped) > 0.5f && is_finite(mapped)) ns = mapped;
    }
  }
  s.shading_normal = ns;
  return s;
}

Vec3 terminator_lift(const SurfaceHit& hit, bool up) {
  // In object space, where the normals are given.
  const Primitive& prim = *hit.primitive;
  const uint32_t* idx = hit.triangle;
  const float u = hit.bary_u, v = hit.bary_v, w = 1 - u - v;
  const Vec3 n0 = prim.normals[idx[0]], n1 = prim.normals[idx[1]], n2 = prim.normals[idx[2]];
  const Vec3 n_obj = n0 * w + n1 * u + n2 * v;
  const Vec3 v0 = prim.positions[idx[0]], v1 = prim.positions[idx[1]], v2 = prim.positions[idx[2]];
  const Vec3 p = v0 * w + v1 * u + v2 * v;
  const float a = dot(n2 - n0, v0 - v2), b = dot(n2 - n1, v1 - v2), c = dot(n1 - n0, v1 - v0);
  const float parabola = a * w * (w - 1) + (a + b + c) * w * u + b * u * (u - 1);
  const float side = up ? 1.0f : -1.0f;
  auto envelope = [&](Vec3 vi, Vec3 vj, Vec3 vk, Vec3 ni) {
    const float reach = std::max(std::max(side * dot(vj - vi, ni), side * dot(vk - vi, ni)), 0.0f);
    return std::max(side * dot(vi - p, ni) + reach, 0.0f);
  };
  const float bound = std::min(std::min(envelope(v0, v1, v2, n0), envelope(v1, v0, v2, n1)), envelope(v2, v0, v1, n2));
  const Vec3 lift = hit.instance->to_world.vector(
      n_obj * (up ? std::max(bound, 0.5f * parabola) : std::min(-bound, 0.5f * parabola)));
  return is_finite(lift) ? lift : Vec3(0, 0, 0);  // a broken lift leaves the point where it is
}

Vec3 shadow_ray_origin(const SurfaceHit& hit, Vec3 position, Vec3 facing_normal, Vec3 shading_normal, Vec3 to_light,
                       float near_zero_offset, float terminator_cutoff) {
  const float nl = dot(shading_normal, to_light);
  const Vec3 ng = nl < 0 ? -facing_normal : facing_normal;
  Vec3 p = position;
  if (hit.smooth && terminator_cutoff > 0) {
    const float ngl = dot(ng, to_light);
    const float amount = nl < terminator_cutoff ? std::clamp(2 - (ngl + nl) / terminator_cutoff, 0.0f, 1.0f)
                                                : std::clamp(1 - ngl / terminator_cutoff, 0.0f, 1.0f);
    if (amount > 0) p = p + terminator_lift(hit, dot(hit.smooth_normal, ng) > 0) * amount;
  }
  // Cycles' shadow rays also skip their own triangle; emulating that by starting past the facet
  // leaked light through thin smooth surfaces (grey_white_room made Lambert: +2.5 % in a quarter of the
  // image against Cycles), while this start agrees with it there and on the coarse sphere.
  return offset_ray_origin(p, ng, near_zero_offset);
}

Vec3 offset_ray_origin(Vec3 p, Vec3 n, float near_zero_offset) {
  // The paper's constants (1/32, 1/65536) are for scenes of size ~1; ours scale with the scene.
  constexpr float int_scale = 256.0f;
  const float float_scale = near_zero_offset, origin = 2048.0f * near_zero_offset;
  Vec3 out;
  for (int i = 0; i < 3; ++i) {
    int of_i = int(int_scale * n[i]);
    int32_t bits = std::bit_cast<int32_t>(p[i]);
    float p_i = std::bit_cast<float>(bits + (p[i] < 0 ? -of_i : of_i));
    out[i] = std::abs(p[i]) < origin ? p[i] + float_scale * n[i] : p_i;
  }
  return out;
}

}  // namespace envgrid
