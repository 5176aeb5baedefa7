// Hard geometry (issue: numerical stability): scenes scaled by 1e-4 and 1e4, degenerate triangles, shading
// normals below the surface, grazing views, and a white furnace for every BSDF lobe at roughness 0 and 1.
// Every render goes through fixtures.h's render(), which fails on any NaN or Inf pixel.
#include <gtest/gtest.h>

#include <cstring>

#include "tests/unit/fixtures.h"
#include "tests/unit/stats.h"

using namespace envgrid;
using namespace envgrid::test;

namespace {

MeanEstimate image_mean(const Image& img, int channel = 1) {
  std::vector<double> v;
  for (size_t i = 0; i < img.rgba.size(); i += 4) v.push_back(img.rgba[i + channel]);
  return mean_of(v);
}

// A closed 4 x 3 x 4 room with a 2.4 x 1.6 window in its +X wall and a box on the floor, every coordinate
// multiplied by `s`: light enters only through the window, so a light leak at an edge brightens the image
// and a self-intersection (shadow acne) darkens it.
std::unique_ptr<Scene> scaled_room(const std::string& dir, float s) {
  GltfWriter w;
  int wall = w.add_material({.name = "wall", .base_color = Vec3(0.7f), .specular = 0.0f});
  MeshData m;
  auto q = [&](Vec3 c, Vec3 u, Vec3 v) { append_mesh(m, make_quad(c * s, u * s, v * s)); };
  q({0, 0, 0}, {4, 0, 0}, {0, 0, 4});  // floor
  q({0, 3, 0}, {0, 0, 4}, {4, 0, 0});  // ceiling
  q({0, 0, 0}, {0, 3, 0}, {4, 0, 0});  // z = 0
  q({0, 0, 4}, {4, 0, 0}, {0, 3, 0});  // z = 4
  q({0, 0, 0}, {0, 0, 4}, {0, 3, 0});  // x = 0
  // x = 4 with the window [0.8, 3.2] x [0.8, 2.4] in (z, y)
  q({4, 0, 0}, {0, 0.8f, 0}, {0, 0, 4});
  q({4, 2.4f, 0}, {0, 0.6f, 0}, {0, 0, 4});
  q({4, 0.8f, 0}, {0, 1.6f, 0}, {0, 0, 0.8f});
  q({4, 0.8f, 3.2f}, {0, 1.6f, 0}, {0, 0, 0.8f});
  append_mesh(m, make_box(Vec3(1.5f, 0, 1.5f) * s, Vec3(2.3f, 0.8f, 2.3f) * s));
  w.add_node({.mesh = w.add_mesh(m, wall)});
  w.add_camera_node(w.add_camera(1.2f), Vec3(0.5f, 1.6f, 3.5f) * s, Vec3(3.5f, 1.0f, 1.0f) * s);
  std::string path = temp_dir(dir) / "room.gltf";
  w.write(path);
  return load_gltf_scene(path);
}

std::unique_ptr<Scene> furnace_sphere(const std::string& dir, const MaterialDesc& mat) {
  GltfWriter w;
  int m = w.add_material(mat);
  w.add_node({.mesh = w.add_mesh(make_sphere({0, 0, 0}, 1.0f, 64, 128), m)});
  w.add_camera_node(w.add_camera(0.5f), {0, 0, 4}, {0, 0, 0});
  std::string path = temp_dir(dir) / "sphere.gltf";
  w.write(path);
  return load_gltf_scene(path);
}

}  // namespace

TEST(HardGeometry, RoomScaledByTenThousandthAndTenThousandRendersTheSame) {
  // A bright sky only: the interior is lit through the window, by up to 4 bounces. The images are compared
  // pixel by pixel (independent seeds): the mean of the differences must be zero within its noise.
  auto env = constant_map(Vec3(4.0f), 64, 32);
  auto reference_scene = scaled_room("scale_1", 1.0f);
  Image reference = render(*reference_scene, reference_scene->cameras[0], env, 48, 32, 128, 4, 1);
  const double ref_mean = image_mean(reference).mean;
  ASSERT_GT(ref_mean, 0.05) << "the window lets light in";
  for (float s : {1e-4f, 1e4f}) {
    auto scene = scaled_room("scale_" + std::to_string(s), s);
    Image img = render(*scene, scene->cameras[0], env, 48, 32, 128, 4, 2);
    for (int qy = -1; qy < 2; ++qy)
      for (int qx = 0; qx < 2; ++qx) {
        // qy = -1: the whole image; otherwise one of its four quarters.
        std::vector<double> d;
        for (int y = 0; y < 32; ++y)
          for (int x = 0; x < 48; ++x)
            if (qy < 0 || (y / 16 == qy && x / 24 == qx)) d.push_back(img.pixel(x, y)[1] - reference.pixel(x, y)[1]);
        MeanEstimate m = mean_of(d);
        if (qy < 0) {
          ASSERT_LT(m.standard_error, 0.015 * ref_mean) << "the test resolves a 7 % difference";
        }
        EXPECT_NEAR(m.mean, 0.0, 4.5 * m.standard_error)
            << "scale " << s << " region " << qx << "," << qy << " (reference mean " << ref_mean << ")";
        if (qy < 0) break;
      }
  }
}

TEST(HardGeometry, DegenerateTrianglesChangeNothing) {
  auto env = constant_map(Vec3(1.0f), 32, 16);
  auto make = [&](bool with_degenerates) {
    GltfWriter w;
    int m = w.add_material({.name = "grey", .base_color = Vec3(0.5f)});
    MeshData mesh = make_quad({-1, -1, 0}, {2, 0, 0}, {0, 2, 0});
    append_mesh(mesh, make_box({-0.3f, -0.3f, 0}, {0.3f, 0.3f, 0.6f}));
    if (with_degenerates) {
      // Zero-area triangles on the quad's own vertices (repeated index, collinear points) and loose ones.
      const uint32_t base = uint32_t(mesh.positions.size());
      mesh.positions.push_back({-0.5f, 0.2f, 0.3f});
      mesh.positions.push_back({0.0f, 0.2f, 0.3f});
      mesh.positions.push_back({0.5f, 0.2f, 0.3f});
      if (!mesh.normals.empty()) mesh.normals.resize(mesh.positions.size(), Vec3(0, 0, 1));
      if (!mesh.uvs.empty()) mesh.uvs.resize(mesh.positions.size(), Vec2{0, 0});
      for (uint32_t i : {0u, 0u, 1u, 0u, 1u, 1u, 2u, 2u, 2u, base, base + 1, base + 2, base + 2, base, base + 1})
        mesh.indices.push_back(i);
    }
    w.add_node({.mesh = w.add_mesh(mesh, m)});
    w.add_camera_node(w.add_camera(0.9f), {0.4f, -2.0f, 2.5f}, {0, 0, 0.2f});
    std::string path = temp_dir(with_degenerates ? "degenerate" : "clean") / "s.gltf";
    w.write(path);
    return load_gltf_scene(path);
  };
  auto clean = make(false), dirty = make(true);
  Image a = render(*clean, clean->cameras[0], env, 32, 32, 8, 4, 3);
  Image b = render(*dirty, dirty->cameras[0], env, 32, 32, 8, 4, 3);
  EXPECT_EQ(0, std::memcmp(a.rgba.data(), b.rgba.data(), a.rgba.size() * sizeof(float)))
      << "zero-area triangles are never hit: the image is bit-identical";
}

TEST(HardGeometry, ShadingNormalsBelowTheSurfaceStayFiniteAndCreateNoEnergy) {
  // A white Lambert sphere in a unit furnace whose vertex normals are tilted 80 degrees, or point inward
  // (below the geometric surface). The render checks finiteness; energy may be lost but not created
  // beyond noise (shading normals are not energy-conserving, but this renderer evaluates the cosine on
  // the geometric side only).
  auto env = constant_map(Vec3(1.0f), 32, 16);
  for (const char* kind : {"tilted", "inward"}) {
    GltfWriter w;
    int m = w.add_material({.name = "white", .base_color = Vec3(1.0f), .specular = 0.0f});
    MeshData sphere = make_sphere({0, 0, 0}, 1.0f, 32, 64);
    sphere.normals.resize(sphere.positions.size());
    for (size_t i = 0; i < sphere.positions.size(); ++i) {
      Vec3 n = normalize(sphere.positions[i]);
      if (std::string(kind) == "inward") {
        sphere.normals[i] = -n;
      } else {
        Vec3 t = normalize(cross(n, std::abs(n.y) < 0.9f ? Vec3(0, 1, 0) : Vec3(1, 0, 0)));
        sphere.normals[i] = normalize(n * std::cos(1.396f) + t * std::sin(1.396f));
      }
    }
    w.add_node({.mesh = w.add_mesh(sphere, m)});
    w.add_camera_node(w.add_camera(0.5f), {0, 0, 4}, {0, 0, 0});
    std::string path = temp_dir(std::string("normals_") + kind) / "s.gltf";
    w.write(path);
    auto scene = load_gltf_scene(path);
    Image img = render(*scene, scene->cameras[0], env, 24, 24, 32, 6, 4);
    std::vector<double> on_sphere;
    for (int y = 8; y < 16; ++y)
      for (int x = 8; x < 16; ++x) on_sphere.push_back(img.pixel(x, y)[1]);
    for (float v : img.rgba) ASSERT_GE(v, 0.0f) << kind;
    MeanEstimate e = mean_of(on_sphere);
    EXPECT_LT(e.mean, 1.0 + 4 * e.standard_error + 1e-6) << kind;
    EXPECT_GT(e.mean, 0.2) << kind << ": the surface must not turn black";
  }
}

TEST(HardGeometry, GrazingViewOfALambertPlaneIsItsAlbedo) {
  // A 2 km plane of albedo 0.5 under a unit sky (and a black ground): radiance 0.5 seen from any angle,
  // here from 89.5 and 89.95 degrees off the normal.
  std::vector<Vec3> t(64 * 32, Vec3(1.0f));
  for (int y = 16; y < 32; ++y)
    for (int x = 0; x < 64; ++x) t[y * 64 + x] = Vec3(0);
  EnvironmentMap env(64, 32, t);
  GltfWriter w;
  int m = w.add_material({.name = "plane", .base_color = Vec3(0.5f), .specular = 0.0f});
  w.add_node({.mesh = w.add_mesh(make_quad({-1000, 0, 1000}, {2000, 0, 0}, {0, 0, -2000}), m)});
  for (float deg : {89.5f, 89.95f}) {
    const float h = 2.0f * std::tan((90.0f - deg) * kPi / 180.0f);  // eye height that sees the point 2 m ahead at `deg`
    w.add_camera_node(w.add_camera(0.0005f), {0, h, 0}, {0, 0, -2});  // +-0.014 deg: all below the horizon
  }
  std::string path = temp_dir("grazing") / "plane.gltf";
  w.write(path);
  auto scene = load_gltf_scene(path);
  for (size_t c = 0; c < scene->cameras.size(); ++c) {
    Image img = render(*scene, scene->cameras[c], env, 16, 16, 64, 3, 5);
    MeanEstimate e = image_mean(img);
    EXPECT_NEAR(e.mean, 0.5, 4 * e.standard_error + 1e-4) << "camera " << c;
    EXPECT_LT(e.standard_error, 0.01);
  }
}

// A sphere of each lobe in a unit white furnace, at roughness 0 and 1. Energy-conserving lobes must give
// exactly 1 (to the noise); lossy ones (single-scattering GGX) at most 1 and not far below.
TEST(HardGeometry, WhiteFurnacePerLobeAtRoughnessZeroAndOne) {
  auto env = constant_map(Vec3(1.0f), 32, 16);
  struct Case {
    const char* name;
    MaterialDesc mat;
    double lo, hi;
  };
  const double exact = 1.0;
  std::vector<Case> cases = {
      {"lambert", {.base_color = Vec3(1), .metallic = 0, .roughness = 1, .specular = 0.0f}, exact, exact},
      {"mirror metal (roughness 0)", {.base_color = Vec3(1), .metallic = 1, .roughness = 0}, exact, exact},
      // Single-scattering GGX loses energy: at alpha = 1 and normal incidence its albedo is
      // (1/2) int_0^1 G1(mu) dmu = 1 - ln 2 = 0.307 (D = 1/pi, G1 = 2 mu / (1 + mu)); the pixels average
      // over incidence angles around that.
      {"rough metal (roughness 1)", {.base_color = Vec3(1), .metallic = 1, .roughness = 1}, 0.26, 0.36},
      {"smooth dielectric over white", {.base_color = Vec3(1), .metallic = 0, .roughness = 0}, 0.85, 1.0},
      {"rough dielectric over white", {.base_color = Vec3(1), .metallic = 0, .roughness = 1}, 0.85, 1.0},
      {"smooth glass", {.base_color = Vec3(1), .metallic = 0, .roughness = 0, .transmission = 1}, exact, exact},
  };
  for (const Case& c : cases) {
    auto scene = furnace_sphere(std::string("lobe_") + std::to_string(&c - cases.data()), c.mat);
    Image img = render(*scene, scene->cameras[0], env, 24, 24, 48, 48, 6);
    std::vector<double> on_sphere;  // the central 12 x 12 pixels see only the sphere
    for (int y = 6; y < 18; ++y)
      for (int x = 6; x < 18; ++x) on_sphere.push_back(img.pixel(x, y)[1]);
    MeanEstimate e = mean_of(on_sphere);
    const double bound = 4 * e.standard_error + 2e-4;
    if (c.lo == c.hi) {
      EXPECT_NEAR(e.mean, c.lo, bound) << c.name;
    } else {
      EXPECT_LT(e.mean, c.hi + bound) << c.name;
      EXPECT_GT(e.mean, c.lo) << c.name;
    }
    std::printf("[furnace] %-30s %.5f +- %.5f\n", c.name, e.mean, e.standard_error);
  }
}
