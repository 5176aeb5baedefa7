// The render scene: triangle meshes as Embree prototypes, placed by instances (a mesh used by several
// glTF nodes is one prototype and several instances), materials, textures and cameras.
// Hot-path queries (intersect, occluded, surface interaction) read plain arrays only.
#pragma once
#include <embree3/rtcore.h>

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "common/lights/punctual_lights.h"
#include "common/material/material.h"
#include "common/math/vec.h"
#include "common/scene/texture.h"

namespace envgrid {

class Scene;

struct Primitive {
  std::vector<Vec3> positions;  // object space; one extra element of padding for Embree
  std::vector<Vec3> normals;    // empty: flat shading
  std::vector<Vec2> uvs;        // TEXCOORD_0; empty: all (0, 0)
  std::vector<Vec2> uvs1;       // TEXCOORD_1; empty: all (0, 0)
  std::vector<Rgba> colors;     // COLOR_0 (linear RGBA, alpha 1 for VEC3); empty: all white
  const std::vector<Vec2>& uv_set(int set) const { return set == 1 ? uvs1 : uvs; }
  std::vector<Vec3> tangents;  // only when the material has a normal map
  std::vector<float> tangent_signs;
  std::vector<uint32_t> indices;  // triangle list
  int material = -1;              // -1: glTF default material
  const Scene* scene = nullptr;   // for the alpha filter callbacks
  size_t triangle_count() const { return indices.size() / 3; }
};

struct MeshPrototype {
  std::string name;
  std::vector<Primitive> primitives;
  RTCScene rtc = nullptr;
};

struct Instance {
  int mesh = -1;
  Mat4 to_world;
  Mat4 normal_to_world;
};

struct Camera {
  std::string name;
  Vec3 position;
  Vec3 forward{0, 0, -1}, up{0, 1, 0}, right{1, 0, 0};  // orthonormal
  float yfov = 0.8f;                                    // radians, vertical
  static Camera look_at(Vec3 from, Vec3 to, float yfov_radians, Vec3 world_up = {0, 1, 0});
};

struct Bounds {
  Vec3 lo{1e30f, 1e30f, 1e30f}, hi{-1e30f, -1e30f, -1e30f};
  bool empty() const { return lo.x > hi.x; }
  void extend(Vec3 p) {
    lo = vmin(lo, p);
    hi = vmax(hi, p);
  }
};

// What a ray hit, resolved into shading data.
struct SurfaceHit {
  Vec3 position;
  Vec3 geometric_normal;   // unit, world space, as the triangle winds (not flipped)
  Vec3 shading_normal;     // unit, interpolated (or = geometric), normal map applied
  Vec2 uv, uv1;            // TEXCOORD_0 and TEXCOORD_1 (0 where the primitive has none)
  Rgba color{1, 1, 1, 1};  // COLOR_0 (white where the primitive has none): multiplies the base colour
  int material = -1;
  float error_scale = 0;  // magnitude of the position, for the ray offset
  // Smooth (vertex-normal) triangles: the interpolated normal (world, unit, as the vertices give it), and
  // where the hit lies on its triangle, from which shadow_ray_origin computes the shadow-terminator lift
  // when a light sample needs it (most do not, so it is not computed per hit).
  bool smooth = false;
  Vec3 smooth_normal;
  const Primitive* primitive = nullptr;  // the triangle's mesh data (object space) and its instance
  const Instance* instance = nullptr;
  const uint32_t* triangle = nullptr;  // its three vertex indices
  float bary_u = 0, bary_v = 0;
};

// The terminator lift of a smooth hit onto the round surface its vertex normals describe (Hanika's
// parabola, bounded by the vertices' tangent planes), towards the side the normal faces (up) or away.
Vec3 terminator_lift(const SurfaceHit& hit, bool up);

struct RayHit {
  float t = 0;
  float u = 0, v = 0;
  unsigned instance = RTC_INVALID_GEOMETRY_ID, primitive_index = 0, triangle = 0;
};

class Scene {
 public:
  Scene();
  ~Scene();
  Scene(const Scene&) = delete;
  Scene& operator=(const Scene&) = delete;

  // Builds the Embree scenes after meshes/instances/materials/textures are filled in.
  void commit();

  bool intersect(Vec3 origin, Vec3 direction, float tmax, RayHit& hit) const;
  bool occluded(Vec3 origin, Vec3 direction, float tmax) const;
  SurfaceHit surface(const RayHit& hit, Vec3 direction) const;
  const Material& material(int index) const { return index < 0 ? default_material_ : materials[index]; }
  // Coverage in [0, 1] of a primitive's material at a triangle point (alpha mode applied by callers).
  float alpha_at(const Primitive& prim, unsigned triangle, float u, float v) const;

  std::vector<MeshPrototype> meshes;
  std::vector<Instance> instances;
  std::vector<Material> materials;
  std::vector<Texture> textures;
  std::vector<Camera> cameras;
  LampSet lamps;  // KHR_lights_punctual
  Bounds bounds;  // world space
  // Absolute ray offset for coordinates near zero (offset_ray_origin), from the scene's size at commit():
  // the paper's fixed 1/65536 is 4 % of a room modelled in tenths of a millimetre and leaks light.
  float ray_offset_near_zero = 1.0f / 65536.0f;
  std::string source_path;
  // SHA-256 of the scene file and every file it references, in order; for an animated scene loaded at a
  // time, of those and the pose (so that learning is reused only between frames with equal poses).
  std::string digest;
  std::optional<double> time;  // the animation time it was loaded at (seconds), if any
  std::string pose_digest;     // SceneAnimation::pose_digest at `time`; empty: nothing animated
  size_t animation_channels = 0;
  // What the file uses that the render leaves out, one entry per glTF extension
  // ("KHR_materials_sheen: sheen ignored on 3 materials"); written to the EXR as envgrid:ignored.
  std::vector<std::string> ignored;
  size_t triangle_count = 0;

 private:
  RTCDevice device_ = nullptr;
  RTCScene top_ = nullptr;
  Material default_material_;
};

// The origin of a shadow ray towards direction `to_light` from a shading point, as Cycles starts it
// (kernel/light/sample.h, after Hanika, "Hacking the Shadow Terminator", Ray Tracing Gems II, 2021): off
// the side of the facet that the shading normal puts the light on; on a smooth triangle lifted towards
// the round surface its vertex normals describe, fully for light within `terminator_cutoff` (Blender's
// per-object "Shadow Terminator Geometry Offset", 0.1 by default) of grazing and faded out above.
// facing_normal and shading_normal face the viewer (ShadingPoint's).
Vec3 shadow_ray_origin(const SurfaceHit& hit, Vec3 position, Vec3 facing_normal, Vec3 shading_normal, Vec3 to_light,
                       float near_zero_offset, float terminator_cutoff = 0.1f);

// Robust ray origin off a surface (Waechter & Binder, "A Fast and Robust Method for Avoiding
// Self-Intersection", Ray Tracing Gems, 2019): integer ulp offsets along the normal, and an absolute offset
// for coordinates within 2048 x near_zero_offset of zero (pass the scene's ray_offset_near_zero).
Vec3 offset_ray_origin(Vec3 p, Vec3 n, float near_zero_offset);

}  // namespace envgrid
