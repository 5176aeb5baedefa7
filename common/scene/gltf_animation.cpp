// The glTF loader's animation channels, each checked (common/scene/animation.h evaluates them).
#include <cmath>
#include <set>
#include <utility>

#include "common/scene/gltf_internal.h"
#include "common/util/log.h"

namespace envgrid::gltf {

// The file's animation channels (every one checked; the ones the render does not model skipped
// with a warning naming them).
SceneAnimation Loader::read_animation() const {
  SceneAnimation anim;
  std::set<std::pair<int, int>> targets_seen;  // (node, property) over all animations
  for (size_t a = 0; a < model_.animations.size(); ++a) {
    const auto& ga = model_.animations[a];
    const std::string apath = "animations[" + std::to_string(a) + "]";
    const std::string aname = apath + (ga.name.empty() ? "" : " '" + ga.name + "'");
    std::set<std::pair<int, int>> targets;  // within this animation
    for (size_t ci = 0; ci < ga.channels.size(); ++ci) {
      const auto& ch = ga.channels[ci];
      const std::string cpath = apath + ".channels[" + std::to_string(ci) + "]";
      const std::string cname = aname + " channels[" + std::to_string(ci) + "]";
      AnimationChannel c;
      c.name = cname;
      if (ch.target_path == "weights" || ch.target_node < 0) {
        log_warn("animation channel not modelled, skipped",
                 {{"file", path_},
                  {"channel", cname},
                  {"reason", ch.target_path == "weights" ? "morph-target weights are not modelled"
                                                         : "no target.node (an animation pointer)"}});
        continue;
      }
      if (ch.target_path == "translation") c.property = AnimatedProperty::translation;
      else if (ch.target_path == "rotation") c.property = AnimatedProperty::rotation;
      else if (ch.target_path == "scale") c.property = AnimatedProperty::scale;
      else
        fail(cname + ": " + cpath + ".target.path = '" + ch.target_path +
             "' is not translation, rotation, scale or weights");
      present_index(ch.target_node, model_.nodes.size(), cname + ": " + cpath + ".target.node", "nodes");
      c.node = ch.target_node;
      if (model_.nodes[c.node].matrix.size() == 16)
        fail(cname + ": targets nodes[" + std::to_string(c.node) +
             "], which has a matrix (glTF animates only nodes given as translation, rotation and scale)");
      if (!targets.insert({c.node, int(c.property)}).second)
        fail(cname + ": animates nodes[" + std::to_string(c.node) + "]." + ch.target_path +
             ", which another channel of the same animation animates (glTF allows one)");
      if (!targets_seen.insert({c.node, int(c.property)}).second)
        log_warn("two animations animate the same node property; the later one wins",
                 {{"file", path_}, {"channel", cname}, {"node", std::to_string(c.node)}, {"path", ch.target_path}});
      if (!present_index(ch.sampler, ga.samplers.size(), cname + ": " + cpath + ".sampler", "samplers"))
        fail(cname + ": " + cpath + ".sampler is required");
      const auto& gs = ga.samplers[ch.sampler];
      const std::string spath = apath + ".samplers[" + std::to_string(ch.sampler) + "]";
      if (gs.interpolation.empty() || gs.interpolation == "LINEAR") c.interpolation = Interpolation::linear;
      else if (gs.interpolation == "STEP") c.interpolation = Interpolation::step;
      else if (gs.interpolation == "CUBICSPLINE") c.interpolation = Interpolation::cubic_spline;
      else
        fail(cname + ": " + spath + ".interpolation = '" + gs.interpolation + "' is not LINEAR, STEP or CUBICSPLINE");
      c.times = read_floats(gs.input, 1, cname + ": " + spath + ".input");
      if (c.times.empty()) fail(cname + ": " + spath + ".input has no keys");
      for (size_t k = 0; k < c.times.size(); ++k) {
        if (!std::isfinite(c.times[k]))
          fail(cname + ": " + spath + ".input key " + std::to_string(k) + " is not a finite time");
        if (k > 0 && !(c.times[k] > c.times[k - 1]))
          fail(cname + ": " + spath + ".input is not strictly increasing (key " + std::to_string(k) + " at " +
               std::to_string(c.times[k]) + " s after key " + std::to_string(k - 1) + " at " +
               std::to_string(c.times[k - 1]) + " s)");
      }
      c.values = read_floats(gs.output, c.components(), cname + ": " + spath + ".output");
      const size_t per_key = c.interpolation == Interpolation::cubic_spline ? 3 : 1;
      const size_t elements = c.values.size() / size_t(c.components());
      if (elements != c.times.size() * per_key)
        fail(cname + ": " + spath + ".output has " + std::to_string(elements) + " elements, expected " +
             std::to_string(c.times.size() * per_key) + " (" + std::to_string(c.times.size()) + " keys" +
             (per_key == 3 ? " x 3 for CUBICSPLINE)" : ")"));
      for (size_t k = 0; k < c.values.size(); ++k)
        if (!std::isfinite(c.values[k]))
          fail(cname + ": " + spath + ".output value " + std::to_string(k) + " is not finite");
      anim.channels.push_back(std::move(c));
    }
  }
  return anim;
}

}  // namespace envgrid::gltf
