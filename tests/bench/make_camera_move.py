#!/usr/bin/env python3
"""Adds a camera move to a .gltf scene, for measuring frame ranges (docs/animation.md).

usage: make_camera_move.py SCENE.gltf OUT_DIR --from X,Y,Z --dir X,Y,Z --to X,Y,Z --to-dir X,Y,Z
                           [--duration SECONDS] [--name NAME]

OUT_DIR receives links to the scene's files and NAME.gltf: the scene with a new root camera node "dolly"
(the scene's yfov) moving LINEAR from (--from, looking along --dir) at t = 0 to (--to, --to-dir) at
--duration seconds, then holding. The keys are in a data-URI buffer; the scene's own files are untouched.
Render it with --camera dolly.
"""
import argparse, base64, json, math, os, struct


def vec(text):
    v = [float(x) for x in text.split(",")]
    if len(v) != 3:
        raise argparse.ArgumentTypeError("expected X,Y,Z, got %r" % text)
    return v


def normalize(v):
    n = math.sqrt(sum(x * x for x in v))
    return [x / n for x in v]


def cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def look_rotation(direction):
    """Quaternion (x, y, z, w) of a glTF camera (looking down its -Z, +Y up) facing `direction`."""
    f = normalize(direction)
    r = normalize(cross(f, [0.0, 1.0, 0.0]))
    u = cross(r, f)
    z = [-c for c in f]
    # Columns right, up, -forward; the standard matrix-to-quaternion conversion.
    m00, m11, m22 = r[0], u[1], z[2]
    tr = m00 + m11 + m22
    if tr > 0:
        s = math.sqrt(tr + 1) * 2
        return [(u[2] - z[1]) / s, (z[0] - r[2]) / s, (r[1] - u[0]) / s, 0.25 * s]
    if m00 > m11 and m00 > m22:
        s = math.sqrt(1 + m00 - m11 - m22) * 2
        return [0.25 * s, (u[0] + r[1]) / s, (z[0] + r[2]) / s, (u[2] - z[1]) / s]
    if m11 > m22:
        s = math.sqrt(1 + m11 - m00 - m22) * 2
        return [(u[0] + r[1]) / s, 0.25 * s, (z[1] + u[2]) / s, (z[0] - r[2]) / s]
    s = math.sqrt(1 + m22 - m00 - m11) * 2
    return [(z[0] + r[2]) / s, (z[1] + u[2]) / s, 0.25 * s, (r[1] - u[0]) / s]


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scene")
    p.add_argument("out_dir")
    p.add_argument("--from", dest="start", type=vec, required=True)
    p.add_argument("--dir", type=vec, required=True)
    p.add_argument("--to", type=vec, required=True)
    p.add_argument("--to-dir", type=vec, required=True)
    p.add_argument("--duration", type=float, default=1.0)
    p.add_argument("--name", default="camera_move")
    a = p.parse_args()
    if not a.scene.endswith(".gltf"):
        p.error("SCENE must be a .gltf (text) file")
    scene = json.load(open(a.scene))
    src = os.path.dirname(os.path.abspath(a.scene))
    os.makedirs(a.out_dir, exist_ok=True)
    for entry in os.listdir(src):
        link = os.path.join(a.out_dir, entry)
        if not os.path.lexists(link):
            os.symlink(os.path.join(src, entry), link)
    yfov = scene.get("cameras", [{}])[0].get("perspective", {}).get("yfov", 1.0)
    scene.setdefault("cameras", []).append({"name": "dolly", "type": "perspective",
                                            "perspective": {"yfov": yfov, "znear": 0.01}})
    node = len(scene["nodes"])
    q0, q1 = look_rotation(a.dir), look_rotation(a.to_dir)
    scene["nodes"].append({"name": "dolly", "camera": len(scene["cameras"]) - 1, "translation": a.start,
                           "rotation": q0})
    scene["scenes"][scene.get("scene", 0)]["nodes"].append(node)
    blob = struct.pack("<2f", 0.0, a.duration) + struct.pack("<6f", *(a.start + a.to)) + struct.pack("<8f", *(q0 + q1))
    buffer = len(scene["buffers"])
    scene["buffers"].append({"byteLength": len(blob),
                             "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()})
    views, acc = len(scene["bufferViews"]), len(scene["accessors"])
    scene["bufferViews"] += [{"buffer": buffer, "byteOffset": 0, "byteLength": 8},
                             {"buffer": buffer, "byteOffset": 8, "byteLength": 24},
                             {"buffer": buffer, "byteOffset": 32, "byteLength": 32}]
    scene["accessors"] += [{"bufferView": views, "componentType": 5126, "count": 2, "type": "SCALAR",
                            "min": [0.0], "max": [a.duration]},
                           {"bufferView": views + 1, "componentType": 5126, "count": 2, "type": "VEC3"},
                           {"bufferView": views + 2, "componentType": 5126, "count": 2, "type": "VEC4"}]
    scene.setdefault("animations", []).append({"name": "dolly", "samplers": [
        {"input": acc, "output": acc + 1, "interpolation": "LINEAR"},
        {"input": acc, "output": acc + 2, "interpolation": "LINEAR"}], "channels": [
        {"sampler": 0, "target": {"node": node, "path": "translation"}},
        {"sampler": 1, "target": {"node": node, "path": "rotation"}}]})
    out = os.path.join(a.out_dir, a.name + ".gltf")
    with open(out, "w") as f:
        json.dump(scene, f)
    print(out)


if __name__ == "__main__":
    main()
