#!/usr/bin/env python3
"""Writes scenes/room_lamps.gltf: the reference room (room.gltf, same room.bin) lit by KHR_lights_punctual
lamps as Blender exports them: a point lamp under the ceiling, a spot on the boxes, a sun through the
window. python3 only.

usage: make_lamp_scene.py SCENES_DIR
"""
import json, math, os, sys


def axis_angle(axis, angle):
    n = math.sqrt(sum(a * a for a in axis))
    s = math.sin(angle / 2) / n
    return [axis[0] * s, axis[1] * s, axis[2] * s, math.cos(angle / 2)]


def look_down_at(frm, to):
    """Quaternion turning a node's -Z to point from `frm` to `to` (no roll needed for a lamp)."""
    d = [t - f for f, t in zip(frm, to)]
    n = math.sqrt(sum(x * x for x in d))
    d = [x / n for x in d]
    # Rotate -Z onto d about the axis (-Z) x d.
    z = [0.0, 0.0, -1.0]
    axis = [z[1] * d[2] - z[2] * d[1], z[2] * d[0] - z[0] * d[2], z[0] * d[1] - z[1] * d[0]]
    angle = math.acos(max(-1.0, min(1.0, sum(a * b for a, b in zip(z, d)))))
    return axis_angle(axis, angle)


def main():
    out = sys.argv[1]
    scene = json.load(open(os.path.join(out, "room.gltf")))
    scene.setdefault("extensionsUsed", []).append("KHR_lights_punctual")
    scene.setdefault("extensions", {})["KHR_lights_punctual"] = {"lights": [
        {"name": "ceiling", "type": "point", "color": [1.0, 0.85, 0.7], "intensity": 120.0},
        {"name": "spot", "type": "spot", "color": [0.6, 0.8, 1.0], "intensity": 600.0,
         "spot": {"innerConeAngle": 0.25, "outerConeAngle": 0.5}},
        # Through the +X window at 35 degrees of elevation, as the reference maps' sun.
        {"name": "sun", "type": "directional", "color": [1.0, 0.95, 0.85], "intensity": 2500.0}]}
    sun_dir = [-0.7698, -0.5736, -0.2802]  # light travels from the sun direction (0.7698, 0.5736, 0.2802)
    nodes = [
        {"name": "ceiling_lamp", "translation": [-0.8, 2.7, 1.2],
         "extensions": {"KHR_lights_punctual": {"light": 0}}},
        {"name": "spot_lamp", "translation": [-1.2, 2.6, 0.8],
         "rotation": look_down_at([-1.2, 2.6, 0.8], [0.1, 0.3, -0.6]),
         "extensions": {"KHR_lights_punctual": {"light": 1}}},
        {"name": "sun_lamp", "translation": [4.0, 3.0, 1.5],
         "rotation": look_down_at([0, 0, 0], sun_dir), "extensions": {"KHR_lights_punctual": {"light": 2}}}]
    for n in nodes:
        scene["nodes"].append(n)
        scene["scenes"][scene.get("scene", 0)]["nodes"].append(len(scene["nodes"]) - 1)
    with open(os.path.join(out, "room_lamps.gltf"), "w") as f:
        json.dump(scene, f, indent=1)


if __name__ == "__main__":
    main()
