// glTF animation: interpolation against hand-computed values, the loader's checks of channels, and an
// animated camera's first and last frames against stills from the same poses.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>

#include "common/farm/frame.h"
#include "common/scene/animation.h"
#include "tests/unit/fixtures.h"

namespace envgrid {
namespace {

using json = nlohmann::json;

AnimationChannel channel(AnimatedProperty p, Interpolation i, std::vector<float> times, std::vector<float> values) {
  AnimationChannel c;
  c.name = "test";
  c.node = 0;
  c.property = p;
  c.interpolation = i;
  c.times = std::move(times);
  c.values = std::move(values);
  return c;
}

std::vector<double> at(const AnimationChannel& c, double t) {
  double v[4] = {0, 0, 0, 0};
  sample_channel(c, t, v);
  return std::vector<double>(v, v + c.components());
}

void expect_near(const std::vector<double>& got, const std::vector<double>& want, double tol = 1e-6) {
  ASSERT_EQ(got.size(), want.size());
  for (size_t i = 0; i < got.size(); ++i) EXPECT_NEAR(got[i], want[i], tol) << "component " << i;
}

TEST(Animation, StepHoldsEachKeyUntilTheNext) {
  auto c = channel(AnimatedProperty::translation, Interpolation::step, {0, 1, 2}, {1, 2, 3, 4, 5, 6, 7, 8, 9});
  expect_near(at(c, -1), {1, 2, 3});
  expect_near(at(c, 0.999), {1, 2, 3});
  expect_near(at(c, 1.0), {4, 5, 6});
  expect_near(at(c, 1.5), {4, 5, 6});
  expect_near(at(c, 7), {7, 8, 9});
}

TEST(Animation, LinearTranslationAndScale) {
  auto c = channel(AnimatedProperty::translation, Interpolation::linear, {1, 3}, {0, 0, 0, 4, 8, -4});
  expect_near(at(c, 1.5), {1, 2, -1});  // s = 0.25
  expect_near(at(c, 0), {0, 0, 0});     // clamped before the first key
  expect_near(at(c, 9), {4, 8, -4});    // and after the last
  auto s = channel(AnimatedProperty::scale, Interpolation::linear, {0, 1}, {1, 1, 1, 3, 1, 0.5f});
  expect_near(at(s, 0.5), {2, 1, 0.75});
}

TEST(Animation, LinearRotationIsSlerpAlongTheShorterArc) {
  const double h = std::sqrt(0.5);  // 90 degrees about +Y: (0, sin 45, 0, cos 45)
  const double s22 = std::sin(M_PI / 8), c22 = std::cos(M_PI / 8);
  auto c = channel(AnimatedProperty::rotation, Interpolation::linear, {0, 1}, {0, 0, 0, 1, 0, float(h), 0, float(h)});
  expect_near(at(c, 0.5), {0, s22, 0, c22});  // 45 degrees
  // A third of the way: 30 degrees (slerp, not a normalised lerp, which gives 28.0 degrees).
  expect_near(at(c, 1.0 / 3), {0, std::sin(M_PI / 12), 0, std::cos(M_PI / 12)});
  // The second key written as -q: the same rotation, so the same half-way rotation (up to sign), not
  // the long way round through 225 degrees.
  auto flipped =
      channel(AnimatedProperty::rotation, Interpolation::linear, {0, 1}, {0, 0, 0, 1, 0, -float(h), 0, -float(h)});
  expect_near(at(flipped, 0.5), {0, s22, 0, c22});
  // Interpolated rotations are unit quaternions even from unnormalised keys.
  auto loose = channel(AnimatedProperty::rotation, Interpolation::linear, {0, 1}, {0, 0, 0, 2, 0, 3, 0, 3});
  auto q = at(loose, 0.3);
  EXPECT_NEAR(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3], 1.0, 1e-12);
}

TEST(Animation, CubicSplineUsesTheHermiteBasisWithTangentsPerSecond) {
  // Keys at 0 s and 2 s. Per key: in-tangent, value, out-tangent (VEC3 each). The first key's in-tangent
  // and the last key's out-tangent are never used: set to 100 so a mix-up shows.
  auto c = channel(AnimatedProperty::translation, Interpolation::cubic_spline, {0, 2},
                   {100, 100, 100, /*v0*/ 0, 2, 0, /*b0*/ 3, 0, 0,  //
                    /*a1*/ -1, 4, 0, /*v1*/ 1, 2, 0, 100, 100, 100});
  // t = 1: s = 0.5, h00 = 0.5, h10 = 0.125, h01 = 0.5, h11 = -0.125, dt = 2:
  //   x = 0.125 * 2 * 3 + 0.5 * 1 - 0.125 * 2 * -1 = 1.5;  y = 0.5 * 2 + 0.5 * 2 - 0.125 * 2 * 4 = 1
  expect_near(at(c, 1.0), {1.5, 1.0, 0});
  // t = 0.5: s = 0.25, h00 = 0.84375, h10 = 0.140625, h01 = 0.15625, h11 = -0.046875:
  //   x = 0.140625 * 2 * 3 + 0.15625 - 0.046875 * 2 * -1 = 1.09375;  y = 2 * (0.84375 + 0.15625) - 0.046875 * 8
  expect_near(at(c, 0.5), {1.09375, 2.0 - 0.375, 0});
  expect_near(at(c, 0), {0, 2, 0});
  expect_near(at(c, 2), {1, 2, 0});
  // Rotations come out normalised.
  auto r = channel(AnimatedProperty::rotation, Interpolation::cubic_spline, {0, 1},
                   {0, 0, 0, 0, 0, 0, 0, 1, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 0, 0, 0, 0});
  auto q = at(r, 0.5);
  EXPECT_NEAR(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3], 1.0, 1e-12);
}

TEST(Animation, PoseDigestTellsEqualPosesApart) {
  SceneAnimation a;
  EXPECT_EQ(a.pose_digest(1.0), "");  // nothing animated: every time is the same pose
  a.channels.push_back(channel(AnimatedProperty::translation, Interpolation::linear, {0, 1}, {0, 0, 0, 1, 0, 0}));
  EXPECT_NE(a.pose_digest(0.25), a.pose_digest(0.5));
  EXPECT_EQ(a.pose_digest(1.0), a.pose_digest(2.0));   // both clamped to the last key
  EXPECT_EQ(a.pose_digest(-1.0), a.pose_digest(0.0));  // and to the first
  EXPECT_EQ(a.pose_digest(0.5), a.pose_digest(0.5));
  EXPECT_DOUBLE_EQ(a.end_time(), 1.0);
}

// A room-ish scene: floor, a box, and an animated camera (and optionally an animated box).
struct AnimatedScene {
  Vec3 from0{0, 1, 4}, to0{0, 0.5f, 0}, from1{2, 1.5f, 3}, to1{0.5f, 0.5f, 0};
};

std::string write_scene(const std::string& dir, const AnimatedScene& s, int mode) {
  // mode 0: the camera animated from pose 0 (t = 0) to pose 1 (t = 1); 1: a still at pose 0; 2: a still at pose 1.
  GltfWriter w;
  int grey = w.add_material({"grey", {0.7f, 0.7f, 0.7f}});
  int red = w.add_material({"red", {0.8f, 0.2f, 0.1f}});
  int floor = w.add_mesh(make_quad({-5, 0, 5}, {10, 0, 0}, {0, 0, -10}), grey, "floor");
  int box = w.add_mesh(make_box({-0.5f, 0, -0.5f}, {0.5f, 1, 0.5f}), red, "box");
  NodeDesc f;
  f.mesh = floor;
  w.add_node(f);
  NodeDesc b;
  b.mesh = box;
  w.add_node(b);
  int cam = w.add_camera(0.8f, "cam");
  const Vec3 from = mode == 2 ? s.from1 : s.from0, to = mode == 2 ? s.to1 : s.to0;
  int node = w.add_camera_node(cam, from, to, "camera");
  if (mode == 0) {
    auto q0 = look_at_rotation(s.from0, s.to0), q1 = look_at_rotation(s.from1, s.to1);
    AnimationDesc a;
    a.name = "Dolly";
    a.channels.push_back(
        {node, "translation", "LINEAR", {0, 1}, {s.from0.x, s.from0.y, s.from0.z, s.from1.x, s.from1.y, s.from1.z}});
    a.channels.push_back(
        {node, "rotation", "LINEAR", {0, 1}, {q0[0], q0[1], q0[2], q0[3], q1[0], q1[1], q1[2], q1[3]}});
    w.add_animation(a);
  }
  const std::string path = dir + "/scene" + std::to_string(mode) + ".gltf";
  w.write(path);
  return path;
}

TEST(AnimatedCamera, FirstAndLastFramesEqualStillsFromThosePoses) {
  const auto dir = test::temp_dir("animated_camera").string();
  AnimatedScene s;
  const std::string animated = write_scene(dir, s, 0), still0 = write_scene(dir, s, 1), still1 = write_scene(dir, s, 2);
  write_env_exr(dir + "/sky.exr", 16, 8, std::vector<Vec3>(128, Vec3(0.6f, 0.7f, 1.0f)));
  FrameParams p;
  p.width = 40;
  p.height = 30;
  p.spp = 4;
  p.max_depth = 2;
  p.sampler = "classic";
  p.fps = 24;
  auto render_at = [&](const std::string& scene, std::optional<int> frame) {
    FrameParams q = p;
    q.frame = frame;
    LoadedFrame f = LoadedFrame::load(scene, dir + "/sky.exr", q);
    return std::make_pair(f.camera.position, render_frame(f.job(), 16, 2));
  };
  const auto [c0, frame0] = render_at(animated, 0);
  const auto [c24, frame24] = render_at(animated, 24);  // t = 1 s: the last key
  const auto [c12, frame12] = render_at(animated, 12);
  const auto [s0, image0] = render_at(still0, std::nullopt);
  const auto [s1, image1] = render_at(still1, std::nullopt);
  EXPECT_EQ(frame0.rgba, image0.rgba);
  EXPECT_EQ(frame24.rgba, image1.rgba);
  EXPECT_NE(frame12.rgba, image0.rgba);
  EXPECT_NEAR(c12.x, 1.0f, 1e-6f);  // half-way along the dolly
  EXPECT_NEAR(c12.y, 1.25f, 1e-6f);
  EXPECT_NEAR(c12.z, 3.5f, 1e-6f);
  // Frames past the animation's end hold its last pose: the same digest, so the same learned grid.
  FrameParams late = p;
  late.frame = 48;
  FrameParams last = p;
  last.frame = 24;
  EXPECT_EQ(LoadedFrame::load(animated, dir + "/sky.exr", late).scene->digest,
            LoadedFrame::load(animated, dir + "/sky.exr", last).scene->digest);
  FrameParams mid = p;
  mid.frame = 12;
  EXPECT_NE(LoadedFrame::load(animated, dir + "/sky.exr", mid).scene->digest,
            LoadedFrame::load(animated, dir + "/sky.exr", last).scene->digest);
  // Without a frame or time an animated file renders its nodes' own transforms (here: pose 0).
  const Vec3 rest = load_gltf_scene(animated)->cameras[0].position;
  EXPECT_EQ(rest.x, s.from0.x);
  EXPECT_EQ(rest.y, s.from0.y);
  EXPECT_EQ(rest.z, s.from0.z);
}

TEST(AnimatedNode, AMeshNodeMovesWithItsChannel) {
  const auto dir = test::temp_dir("animated_node").string();
  GltfWriter w;
  int box = w.add_mesh(make_box({-0.5f, 0, -0.5f}, {0.5f, 1, 0.5f}), w.add_material({"m"}), "box");
  NodeDesc parent;
  parent.name = "parent";
  parent.translation = {0, 0, 10};
  parent.children = {1};
  w.add_node(parent);
  NodeDesc b;
  b.mesh = box;
  w.add_node(b, false);
  AnimationDesc a;
  a.name = "Slide";
  a.channels.push_back({1, "translation", "STEP", {0, 1}, {0, 0, 0, 5, 0, 0}});
  a.channels.push_back({1, "scale", "LINEAR", {0, 1}, {1, 1, 1, 3, 1, 1}});
  w.add_animation(a);
  w.write(dir + "/slide.gltf");
  SceneLoadOptions at_half, at_one;
  at_half.time = 0.5;
  at_one.time = 1.0;
  auto half = load_gltf_scene(dir + "/slide.gltf", nullptr, at_half);
  auto one = load_gltf_scene(dir + "/slide.gltf", nullptr, at_one);
  // STEP holds x = 0 until 1 s; scale x is 2 at 0.5 s, 3 at 1 s; the parent's z = 10 applies to both.
  EXPECT_NEAR(half->bounds.lo.x, -1.0f, 1e-5f);
  EXPECT_NEAR(half->bounds.hi.x, 1.0f, 1e-5f);
  EXPECT_NEAR(one->bounds.lo.x, 5 - 1.5f, 1e-5f);
  EXPECT_NEAR(one->bounds.hi.x, 5 + 1.5f, 1e-5f);
  EXPECT_NEAR(one->bounds.lo.z, 9.5f, 1e-5f);
  EXPECT_EQ(load_gltf_animation(dir + "/slide.gltf").channels.size(), 2u);
}

// Refused channels name the animation, the channel and the reason.
class BadChannels : public ::testing::Test {
 protected:
  std::string dir = test::temp_dir("bad_channels").string();
  std::string write(const std::function<void(json&)>& edit, std::vector<float> times = {0, 1, 2},
                    std::vector<float> values = {0, 0, 0, 1, 1, 1, 2, 2, 2}) {
    GltfWriter w;
    NodeDesc n;
    n.mesh = w.add_mesh(make_box({0, 0, 0}, {1, 1, 1}), w.add_material({"m"}));
    w.add_node(n);
    AnimationDesc a;
    a.name = "Walk";
    a.channels.push_back({0, "translation", "LINEAR", times, values});
    w.add_animation(a);
    const std::string path = dir + "/bad" + std::to_string(count++) + ".gltf";
    w.write(path);
    std::ifstream in(path);
    json j = json::parse(in);
    edit(j);
    std::ofstream(path) << j.dump();
    return path;
  }
  static std::string error_of(const std::string& path) {
    try {
      load_gltf_scene(path);
    } catch (const std::exception& e) {
      return e.what();
    }
    return "";
  }
  int count = 0;
};

TEST_F(BadChannels, KeyTimesThatDoNotIncrease) {
  const std::string e = error_of(write([](json&) {}, {0, 1, 1}));
  EXPECT_NE(e.find("animations[0] 'Walk' channels[0]"), std::string::npos) << e;
  EXPECT_NE(e.find("not strictly increasing"), std::string::npos) << e;
  EXPECT_NE(e.find("key 2"), std::string::npos) << e;
}

TEST_F(BadChannels, OutputCountThatDoesNotMatchTheKeys) {
  const std::string e = error_of(write([](json&) {}, {0, 1, 2}, {0, 0, 0, 1, 1, 1}));
  EXPECT_NE(e.find("animations[0] 'Walk' channels[0]"), std::string::npos) << e;
  EXPECT_NE(e.find("output has 2 elements, expected 3"), std::string::npos) << e;
  // CUBICSPLINE needs three elements per key.
  const std::string cubic =
      error_of(write([](json& j) { j["animations"][0]["samplers"][0]["interpolation"] = "CUBICSPLINE"; }));
  EXPECT_NE(cubic.find("expected 9 (3 keys x 3 for CUBICSPLINE)"), std::string::npos) << cubic;
}

TEST_F(BadChannels, UnknownInterpolationPathOrNode) {
  std::string e = error_of(write([](json& j) { j["animations"][0]["samplers"][0]["interpolation"] = "BEZIER"; }));
  EXPECT_NE(e.find("'BEZIER' is not LINEAR, STEP or CUBICSPLINE"), std::string::npos) << e;
  e = error_of(write([](json& j) { j["animations"][0]["channels"][0]["target"]["path"] = "colour"; }));
  EXPECT_NE(e.find("target.path = 'colour'"), std::string::npos) << e;
  e = error_of(write([](json& j) { j["animations"][0]["channels"][0]["target"]["node"] = 7; }));
  EXPECT_NE(e.find("channels[0].target.node = 7"), std::string::npos) << e;
  e = error_of(write([](json& j) {
    j["nodes"][0].erase("translation");
    j["nodes"][0].erase("rotation");
    j["nodes"][0].erase("scale");
    j["nodes"][0]["matrix"] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  }));
  EXPECT_NE(e.find("which has a matrix"), std::string::npos) << e;
  e = error_of(write([](json& j) { j["animations"][0]["channels"].push_back(j["animations"][0]["channels"][0]); }));
  EXPECT_NE(e.find("channels[1]: animates nodes[0].translation, which another channel"), std::string::npos) << e;
}

TEST_F(BadChannels, MorphWeightsAreSkippedNotRefused) {
  const std::string path = write([](json& j) { j["animations"][0]["channels"][0]["target"]["path"] = "weights"; });
  EXPECT_EQ(error_of(path), "");
  EXPECT_TRUE(load_gltf_animation(path).empty());
  // ... and named in what the render leaves out (the EXR's envgrid:ignored).
  const auto ignored = load_gltf_scene(path)->ignored;
  ASSERT_EQ(ignored.size(), 1u);
  EXPECT_EQ(ignored[0], "animations: morph-target weights ignored on 1 channel");
}

}  // namespace
}  // namespace envgrid
