#!/usr/bin/env python3
"""Writes scenes/smooth_room.gltf: the reference room (room.gltf's walls and floor, same room.bin) with
coarse smooth-shaded objects in place of its boxes, lit only by a sun lamp (KHR_lights_punctual,
directional) through the window: a smooth interior lit by a sun, where the shading normals of low-poly
meshes meet grazing light (the shadow terminator) and the light bounces off them onto the room.
The objects: a UV sphere of 8 rings x 12 segments, a column of 10 segments, a torus of 12 x 8, all
with vertex normals (the mesh data of a smooth-shaded low-poly model). Lambert materials
(specularFactor 0), the room's camera. python3 only.

usage: make_smooth_interior_scene.py SCENES_DIR
"""
import base64, json, math, os, struct, sys


def grid_triangles(rows, cols):
    """Two triangles per cell of a (rows + 1) x (cols + 1) vertex grid, wound like the sphere's."""
    idx = []
    for r in range(rows):
        for c in range(cols):
            a = r * (cols + 1) + c
            b = a + cols + 1
            idx += [a, a + 1, b, a + 1, b + 1, b]
    return idx


def sphere(centre, radius, rings, segs):
    pos, nrm = [], []
    for r in range(rings + 1):
        th = math.pi * r / rings
        for s in range(segs + 1):
            ph = 2 * math.pi * s / segs
            n = (math.sin(th) * math.cos(ph), math.cos(th), math.sin(th) * math.sin(ph))
            pos.append(tuple(c + radius * v for c, v in zip(centre, n)))
            nrm.append(n)
    return pos, nrm, grid_triangles(rings, segs)


def column(base, radius, height, segs):
    """An open cylinder (side only) standing on the floor, smooth: normals point away from the axis."""
    pos, nrm, idx = [], [], []
    for s in range(segs + 1):
        ph = 2 * math.pi * s / segs
        n = (math.cos(ph), 0.0, math.sin(ph))
        for h in (0.0, height):
            pos.append((base[0] + radius * n[0], base[1] + h, base[2] + radius * n[2]))
            nrm.append(n)
    for s in range(segs):
        a = 2 * s
        idx += [a, a + 1, a + 2, a + 1, a + 3, a + 2]
    return pos, nrm, idx


def torus(centre, major, minor, segs, sides):
    pos, nrm = [], []
    for i in range(segs + 1):
        u = 2 * math.pi * i / segs
        for j in range(sides + 1):
            v = 2 * math.pi * j / sides
            n = (math.cos(v) * math.cos(u), math.sin(v), math.cos(v) * math.sin(u))
            ring = (major * math.cos(u), 0.0, major * math.sin(u))
            pos.append(tuple(c + r + minor * k for c, r, k in zip(centre, ring, n)))
            nrm.append(n)
    return pos, nrm, grid_triangles(segs, sides)


def axis_angle(axis, angle):
    n = math.sqrt(sum(a * a for a in axis))
    s = math.sin(angle / 2) / n
    return [axis[0] * s, axis[1] * s, axis[2] * s, math.cos(angle / 2)]


def look_down(d):
    """Quaternion turning a node's -Z onto direction d."""
    n = math.sqrt(sum(x * x for x in d))
    d = [x / n for x in d]
    z = [0.0, 0.0, -1.0]
    axis = [z[1] * d[2] - z[2] * d[1], z[2] * d[0] - z[0] * d[2], z[0] * d[1] - z[1] * d[0]]
    return axis_angle(axis, math.acos(max(-1.0, min(1.0, sum(a * b for a, b in zip(z, d))))))


def main():
    out = sys.argv[1]
    scene = json.load(open(os.path.join(out, "room.gltf")))
    # The room without its boxes: walls, floor, camera.
    keep = [n for n in scene["scenes"][0]["nodes"] if scene["nodes"][n].get("name") != "furniture"]
    objects = [
        ("sphere", sphere((-0.5, 0.45, -0.75), 0.45, 8, 12), [0.7, 0.6, 0.2]),
        ("column", column((0.35, 0.0, -1.1), 0.22, 2.0, 10), [0.75, 0.75, 0.7]),
        ("torus", torus((0.15, 0.14, 0.05), 0.42, 0.14, 12, 8), [0.25, 0.45, 0.7]),
    ]
    blob = b""
    buffer_index = len(scene["buffers"])
    for name, (pos, nrm, idx), colour in objects:
        views = []
        for data in (b"".join(struct.pack("<3f", *p) for p in pos), b"".join(struct.pack("<3f", *n) for n in nrm),
                     struct.pack("<%dI" % len(idx), *idx)):
            scene["bufferViews"].append({"buffer": buffer_index, "byteOffset": len(blob), "byteLength": len(data)})
            views.append(len(scene["bufferViews"]) - 1)
            blob += data
        lo = [min(p[i] for p in pos) for i in range(3)]
        hi = [max(p[i] for p in pos) for i in range(3)]
        scene["accessors"] += [
            {"bufferView": views[0], "componentType": 5126, "count": len(pos), "type": "VEC3", "min": lo, "max": hi},
            {"bufferView": views[1], "componentType": 5126, "count": len(nrm), "type": "VEC3"},
            {"bufferView": views[2], "componentType": 5125, "count": len(idx), "type": "SCALAR"}]
        a = len(scene["accessors"]) - 3
        scene["materials"].append({"name": name, "pbrMetallicRoughness": {"baseColorFactor": colour + [1],
                                   "metallicFactor": 0, "roughnessFactor": 1},
                                   "extensions": {"KHR_materials_specular": {"specularFactor": 0}}})
        scene["meshes"].append({"name": name, "primitives": [{"attributes": {"POSITION": a, "NORMAL": a + 1},
                                "indices": a + 2, "material": len(scene["materials"]) - 1}]})
        scene["nodes"].append({"name": name, "mesh": len(scene["meshes"]) - 1})
        keep.append(len(scene["nodes"]) - 1)
    scene["buffers"].append({"byteLength": len(blob),
                             "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()})
    scene.setdefault("extensionsUsed", []).append("KHR_lights_punctual")
    # The reference maps' sun (elevation 35 degrees) through the +X window, 3000 lux.
    scene.setdefault("extensions", {})["KHR_lights_punctual"] = {"lights": [
        {"name": "sun", "type": "directional", "color": [1.0, 0.95, 0.85], "intensity": 3000.0}]}
    scene["nodes"].append({"name": "sun_lamp", "rotation": look_down([-0.7698, -0.5736, -0.2802]),
                           "extensions": {"KHR_lights_punctual": {"light": 0}}})
    keep.append(len(scene["nodes"]) - 1)
    scene["scenes"][0]["nodes"] = keep
    with open(os.path.join(out, "smooth_room.gltf"), "w") as f:
        json.dump(scene, f, indent=1)


if __name__ == "__main__":
    main()
