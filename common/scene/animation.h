// glTF node animation (glTF 2.0 §3.11): translation, rotation and scale channels with STEP, LINEAR
// (slerp for rotations) and CUBICSPLINE interpolation, sampled at a time in seconds. Plain data, read by
// the glTF loader; a scene's nodes are placed at one time when it loads (no motion blur), so a frame is a
// still of the scene at its time. Morph-target weights and KHR_animation_pointer are not modelled: the
// loader skips such channels with a warning naming them.
#pragma once
#include <string>
#include <vector>

namespace envgrid {

enum class AnimatedProperty { translation, rotation, scale };
enum class Interpolation { step, linear, cubic_spline };

struct AnimationChannel {
  std::string name;  // "animations[0] 'Walk' channels[2]", for messages
  int node = -1;
  AnimatedProperty property = AnimatedProperty::translation;
  Interpolation interpolation = Interpolation::linear;
  std::vector<float> times;   // seconds, strictly increasing, at least one
  std::vector<float> values;  // per key: components() values; x3 for cubic_spline (in-tangent, value, out-tangent)
  int components() const { return property == AnimatedProperty::rotation ? 4 : 3; }
};

// A node's local transform as glTF composes it: T * R * S, rotation a unit quaternion (x, y, z, w).
struct NodeTransform {
  double translation[3] = {0, 0, 0};
  double rotation[4] = {0, 0, 0, 1};
  double scale[3] = {1, 1, 1};
};

// The channel's value at `time` (clamped to its first and last keys), components() numbers. A key's value
// (STEP, a clamped time) comes out as stored; interpolated rotations come out unit length, and LINEAR
// rotations take the shorter arc (q and -q are the same rotation).
void sample_channel(const AnimationChannel& channel, double time, double out[4]);

struct SceneAnimation {
  std::vector<AnimationChannel> channels;
  bool empty() const { return channels.empty(); }
  // Overwrites the properties of `node` that a channel animates with their values at `time`.
  void apply(int node, double time, NodeTransform& transform) const;
  bool animates(int node) const;
  // SHA-256 (hex) of every channel's value at `time`: two times with equal digests place every node
  // identically, so a frame's learning can be reused for the other. Empty without channels.
  std::string pose_digest(double time) const;
  double end_time() const;  // the last key of any channel (0 without channels)
};

}  // namespace envgrid
