#include "common/scene/animation.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "common/util/sha256.h"

namespace envgrid {

namespace {

void normalize4(double q[4]) {
  const double len = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  if (len > 0)
    for (int i = 0; i < 4; ++i) q[i] /= len;
}

// Spherical linear interpolation along the shorter arc.
void slerp(const double a[4], const double b_in[4], double s, double out[4]) {
  double b[4] = {b_in[0], b_in[1], b_in[2], b_in[3]};
  double dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3];
  if (dot < 0) {
    for (double& x : b) x = -x;
    dot = -dot;
  }
  double wa = 1 - s, wb = s;
  // Nearly equal rotations: sin(theta) ~ 0, the linear blend is exact to rounding.
  if (dot < 0.9995) {
    const double theta = std::acos(std::min(1.0, dot)), sin_theta = std::sin(theta);
    wa = std::sin((1 - s) * theta) / sin_theta;
    wb = std::sin(s * theta) / sin_theta;
  }
  for (int i = 0; i < 4; ++i) out[i] = wa * a[i] + wb * b[i];
  normalize4(out);
}

}  // namespace

void sample_channel(const AnimationChannel& c, double time, double out[4]) {
  const int n = c.components();
  const size_t keys = c.times.size();
  const bool cubic = c.interpolation == Interpolation::cubic_spline;
  // Element k of the value, in-tangent and out-tangent arrays (cubic keys store the three in a row).
  auto value = [&](size_t k, int i) { return double(c.values[(cubic ? 3 * k + 1 : k) * n + i]); };
  auto in_tangent = [&](size_t k, int i) { return double(c.values[(3 * k) * n + i]); };
  auto out_tangent = [&](size_t k, int i) { return double(c.values[(3 * k + 2) * n + i]); };
  const bool rotation = c.property == AnimatedProperty::rotation;
  if (keys == 1 || !(time > c.times[0]) || time >= c.times[keys - 1]) {
    const size_t k = keys == 1 || !(time > c.times[0]) ? 0 : keys - 1;
    // A key's value as stored (the loader normalises rotations as it does a node's own): a frame on
    // a key places the node exactly as a still with that transform.
    for (int i = 0; i < n; ++i) out[i] = value(k, i);
    return;
  }
  // times[k] <= time < times[k + 1]
  const size_t k = size_t(std::upper_bound(c.times.begin(), c.times.end(), time) - c.times.begin()) - 1;
  const double t0 = c.times[k], dt = double(c.times[k + 1]) - t0, s = (time - t0) / dt;
  switch (c.interpolation) {
    case Interpolation::step:
      for (int i = 0; i < n; ++i) out[i] = value(k, i);
      return;
    case Interpolation::linear:
      if (rotation) {
        double a[4], b[4];
        for (int i = 0; i < 4; ++i) {
          a[i] = value(k, i);
          b[i] = value(k + 1, i);
        }
        slerp(a, b, s, out);
        return;
      }
      for (int i = 0; i < n; ++i) out[i] = (1 - s) * value(k, i) + s * value(k + 1, i);
      break;
    case Interpolation::cubic_spline: {
      // Hermite basis (glTF 2.0 Appendix C); tangents are per second, hence the factor dt.
      const double s2 = s * s, s3 = s2 * s;
      const double h00 = 2 * s3 - 3 * s2 + 1, h10 = s3 - 2 * s2 + s, h01 = -2 * s3 + 3 * s2, h11 = s3 - s2;
      for (int i = 0; i < n; ++i)
        out[i] =
            h00 * value(k, i) + h10 * dt * out_tangent(k, i) + h01 * value(k + 1, i) + h11 * dt * in_tangent(k + 1, i);
      break;
    }
  }
  if (rotation) normalize4(out);
}

void SceneAnimation::apply(int node, double time, NodeTransform& transform) const {
  for (const auto& c : channels) {
    if (c.node != node) continue;
    double v[4];
    sample_channel(c, time, v);
    double* target = c.property == AnimatedProperty::translation ? transform.translation
                     : c.property == AnimatedProperty::rotation  ? transform.rotation
                                                                 : transform.scale;
    std::memcpy(target, v, sizeof(double) * size_t(c.components()));
  }
}

bool SceneAnimation::animates(int node) const {
  return std::any_of(channels.begin(), channels.end(), [&](const AnimationChannel& c) { return c.node == node; });
}

std::string SceneAnimation::pose_digest(double time) const {
  if (channels.empty()) return "";
  std::string bytes;
  for (const auto& c : channels) {
    double v[4] = {0, 0, 0, 0};
    sample_channel(c, time, v);
    const int32_t head[2] = {int32_t(c.node), int32_t(c.property)};
    bytes.append(reinterpret_cast<const char*>(head), sizeof head);
    bytes.append(reinterpret_cast<const char*>(v), sizeof(double) * size_t(c.components()));
  }
  return sha256_hex(bytes.data(), bytes.size());
}

double SceneAnimation::end_time() const {
  double end = 0;
  for (const auto& c : channels) end = std::max(end, double(c.times.back()));
  return end;
}

}  // namespace envgrid
