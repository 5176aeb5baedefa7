// Agreement with Blender Cycles (tests/reference: scenes, two 4096-spp Cycles renders per case with
// different seeds, made by tests/reference/render_references.sh). Region means of our image and of the
// reference must agree within their combined noise, estimated from seed pairs on both sides.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>

#include "common/farm/frame.h"
#include "tests/unit/fixtures.h"

using namespace envgrid;
namespace fs = std::filesystem;

namespace {

struct Case {
  const char* scene;
  const char* env;
  int depth;
  const char* reference = nullptr;  // the Cycles case's scene name when it differs from `scene`
};

// A scene, its map and the two Cycles renders (seeds 1 and 2) it is compared with.
struct Paths {
  std::string scene, env, name;  // name: the Cycles case, for messages
  fs::path cycles_seed1, cycles_seed2;
  int depth;
};

// Returns the GI the render used (what gi = auto chose).
GiMode expect_agrees_with_cycles(const Paths& c, const std::string& sampler, const std::string& gi,
                                 double relative_floor, int spp, uint64_t learn_paths = 100000) {
  const std::string& name = c.name;
  Image a = read_image(c.cycles_seed1.string());
  Image b = read_image(c.cycles_seed2.string());
  FrameParams p;
  p.width = a.width;
  p.height = a.height;
  p.spp = spp;
  p.max_depth = c.depth;
  p.sampler = sampler;
  p.learn_paths = learn_paths;
  p.gi = gi;
  LoadedFrame f = LoadedFrame::load(c.scene, c.env, p);
  if (f.needs_prepass()) f.learn(2);
  Image o[2];
  for (int k = 0; k < 2; ++k) {
    RenderJob job = f.job();
    job.seed = 100 + k;
    o[k] = test::checked_render_frame(job, 16, 2);
    test::check_no_nan(o[k]);
  }
  const int cols = 4, rows = 3, R = cols * rows + 1;
  for (int ch = 0; ch < 3; ++ch) {
    std::vector<double> mo(R, 0), mr(R, 0), vo(R, 0), vr(R, 0), n(R, 0);
    for (int y = 0; y < a.height; ++y)
      for (int x = 0; x < a.width; ++x) {
        double o1 = o[0].pixel(x, y)[ch], o2 = o[1].pixel(x, y)[ch];
        double r1 = a.pixel(x, y)[ch], r2 = b.pixel(x, y)[ch];
        for (int r : {(y * rows / a.height) * cols + x * cols / a.width, R - 1}) {
          mo[r] += 0.5 * (o1 + o2);
          mr[r] += 0.5 * (r1 + r2);
          vo[r] += (o1 - o2) * (o1 - o2) / 4;
          vr[r] += (r1 - r2) * (r1 - r2) / 4;
          n[r] += 1;
        }
      }
    for (int r = 0; r < R; ++r) {
      mo[r] /= n[r];
      mr[r] /= n[r];
      // Floor of 0.5 % for the known tiny differences (Cycles looks the map up bilinearly, we nearest).
      double sigma = std::sqrt(vo[r] / (n[r] * n[r]) + vr[r] / (n[r] * n[r]) + std::pow(relative_floor * mr[r], 2));
      // Equal means (black regions: sky of a map without light) agree whatever the noise estimate.
      double z = mo[r] == mr[r] ? 0.0 : (mo[r] - mr[r]) / sigma;
      EXPECT_LT(std::abs(z), 4.5) << name << " " << sampler << " gi " << gi << " channel " << ch << " region " << r
                                  << ": ours " << mo[r] << " cycles " << mr[r];
    }
  }
  return f.lightcache() ? GiMode::lightcache : GiMode::brute;
}

GiMode expect_agrees_with_cycles(const Case& c, const std::string& sampler, const std::string& gi = "brute",
                                 double relative_floor = 0.005, int spp = 128) {
  fs::path ref = fs::path(ENVGRID_SOURCE_DIR) / "tests" / "reference";
  std::string name = std::string(c.reference ? c.reference : c.scene) + "_" + c.env + "_d" + std::to_string(c.depth);
  return expect_agrees_with_cycles(
      {(ref / "scenes" / (std::string(c.scene) + ".gltf")).string(),
       (ref / "scenes" / (std::string(c.env) + ".exr")).string(), name, ref / "cycles" / (name + "_seed1.exr"),
       ref / "cycles" / (name + "_seed2.exr"), c.depth},
      sampler, gi, relative_floor, spp);
}

}  // namespace

TEST(CyclesReference, LambertRoomDirectLight) { expect_agrees_with_cycles({"room", "sky", 0}, "classic"); }
TEST(CyclesReference, LambertRoomThreeBouncesAdaptive) { expect_agrees_with_cycles({"room", "sky", 3}, "adaptive"); }
TEST(CyclesReference, OpenSphereThreeBouncesClassic) { expect_agrees_with_cycles({"open", "sky", 3}, "classic"); }
// --gi auto: the closed room keeps the light cache, the sphere on its open ground stays brute force, and
// both agree with Cycles.
TEST(CyclesReference, GiAutoKeepsTheCacheInTheRoom) {
  EXPECT_EQ(expect_agrees_with_cycles({"room", "sky", 3}, "adaptive", "auto"), GiMode::lightcache);
}
TEST(CyclesReference, GiAutoStaysBruteForceOnTheOpenScene) {
  EXPECT_EQ(expect_agrees_with_cycles({"open", "sky", 3}, "adaptive", "auto"), GiMode::brute);
}
TEST(CyclesReference, LambertRoomSoftSkyAdaptive) { expect_agrees_with_cycles({"room", "soft", 3}, "adaptive"); }
// The light cache against Cycles (brute force there): its bias must stay within the same bound.
TEST(CyclesReference, LambertRoomThreeBouncesLightCache) {
  expect_agrees_with_cycles({"room", "sky", 3}, "adaptive", "lightcache");
}
TEST(CyclesReference, LambertRoomSoftSkyLightCache) {
  expect_agrees_with_cycles({"room", "soft", 3}, "classic", "lightcache");
}
// Lamps (KHR_lights_punctual: a point lamp, a spot, a sun through the window) beside the sky, against
// Cycles after Blender's import in Standard mode with the lamps made punctual
// (tests/reference/render_cycles_punctual.py): units, the spot's cone and the lamps' shadows.
TEST(CyclesReference, LambertRoomLampsClassic) { expect_agrees_with_cycles({"room_lamps", "soft", 3}, "classic"); }
TEST(CyclesReference, LambertRoomLampsAdaptive) { expect_agrees_with_cycles({"room_lamps", "soft", 3}, "adaptive"); }
// With the light cache (its prepass records carry lamp light as the render's paths do).
TEST(CyclesReference, LambertRoomLampsLightCache) {
  expect_agrees_with_cycles({"room_lamps", "soft", 3}, "adaptive", "lightcache");
}
// The shadow terminator: a coarse smooth sphere under a low sun (lamp), direct light and two bounces, with
// a floor of 0.1 % (the images are nearly noise-free): shading normals as Cycles evaluates them (the
// shading normal alone decides what a light sample reaches) and its terminator offset for shadow rays.
// Before them the sphere's image was 0.8 % darker and 1.7 % in whole regions.
TEST(CyclesReference, SmoothLowPolySphereTerminatorDirect) {
  expect_agrees_with_cycles({"lowpoly", "black", 0}, "classic", "brute", 0.001);
}
TEST(CyclesReference, SmoothLowPolySphereTerminatorTwoBounces) {
  expect_agrees_with_cycles({"lowpoly", "black", 2}, "classic", "brute", 0.001);
}
// A scene as an artist makes it: built in Blender 5.0.1 (tests/reference/make_blender_export.py: a textured
// floor through a Mapping node, a smooth sphere, walls, a point lamp, a spot and a sun) and exported by
// Blender's own glTF exporter (KHR_texture_transform, KHR_lights_punctual, KHR_materials_specular),
// against Cycles rendering the same scene from Blender's data (render_blender_scene.py), not through glTF.
// A smooth interior lit by a sun: the reference room's walls with a coarse smooth sphere, a column and a
// torus (tests/reference/make_smooth_interior_scene.py) under a sun lamp through the window, two bounces,
// floor 0.1 %. The shading before Cycles' conventions (commit 2e7bb13) was 0.9 % darker overall and 3.8 %
// on the torus here (z 12 at this spp), as the issue found on an artist's interior (0.84 %).
TEST(CyclesReference, SmoothInteriorLitBySunTwoBounces) {
  expect_agrees_with_cycles({"smooth_room", "black", 2}, "classic", "brute", 0.001, 512);
}
TEST(CyclesReference, BlenderExportedRoomTwoBounces) {
  expect_agrees_with_cycles({"blender_room", "black", 2}, "classic");
}
// The same Blender scene through the exporter's gltfpack option (KHR_mesh_quantization: 14-bit normalized
// positions dequantised by the node's transform, 8-bit normals, 12-bit texture coordinates rescaled by
// KHR_texture_transform), against the same Cycles renders.
TEST(CyclesReference, BlenderExportedQuantizedRoomTwoBounces) {
  expect_agrees_with_cycles({"blender_room_quantized", "black", 2, "blender_room"}, "classic");
}

// A shared interior (../shared/scenes, not committed: skipped when absent): grey_white_room made Lambert by
// tests/reference/make_lambert_copy.py, noon_grass_1k, 120 x 68, depth 8, against Cycles' 2 x 1024 spp
// (the committed references; command in tests/reference/README.md), with each GI mode: the light cache
// agrees region by region as brute force does (docs/lightcache.md, "gi auto"), and auto keeps it.
TEST(CyclesReferenceShared, GreyWhiteRoomAgreesWithEitherGi) {
  const fs::path shared = fs::path(ENVGRID_SOURCE_DIR) / ".." / "shared" / "scenes";
  const fs::path scene = shared / "grey_white_room" / "grey_white_room.gltf";
  const fs::path map = shared / "envmaps" / "noon_grass_1k.hdr";
  if (!fs::exists(scene) || !fs::exists(map)) GTEST_SKIP() << "no shared scenes at " << shared;
  const fs::path dir = test::temp_dir("shared_gwr_lambert");
  const std::string command = "python3 '" + std::string(ENVGRID_SOURCE_DIR) +
                              "/tests/reference/make_lambert_copy.py' '" + scene.string() + "' '" + dir.string() +
                              "' > /dev/null";
  ASSERT_EQ(std::system(command.c_str()), 0) << command;
  const fs::path cycles = fs::path(ENVGRID_SOURCE_DIR) / "tests" / "reference" / "cycles";
  const Paths c{(dir / "grey_white_room_lambert.gltf").string(),
                map.string(),
                "shared_grey_white_room_noon_d8",
                cycles / "shared_grey_white_room_noon_d8_seed1.exr",
                cycles / "shared_grey_white_room_noon_d8_seed2.exr",
                8};
  EXPECT_EQ(expect_agrees_with_cycles(c, "classic", "brute", 0.005, 256), GiMode::brute);
  EXPECT_EQ(expect_agrees_with_cycles(c, "classic", "lightcache", 0.005, 256, 400000), GiMode::lightcache);
  EXPECT_EQ(expect_agrees_with_cycles(c, "adaptive", "auto", 0.005, 256, 400000), GiMode::lightcache);
}
