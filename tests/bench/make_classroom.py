#!/usr/bin/env python3
"""Writes a cluttered, textured Lambert classroom for light-cache bias measurements (docs/lightcache.md):
an 8 x 3 x 6 m room lit through a row of four open windows in its +x wall, 4 x 4 desks on thin legs and a
chair at each, a checker-textured floor and desk tops. Every material is Lambert (roughness 1, metallic 0,
KHR_materials_specular specularFactor 0) so that envgrid and Cycles' diffuse mode see the same scene
(render_cycles.py ignores textures: compare envgrid with itself there). python3 only (zlib for the PNG).

usage: make_classroom.py OUT_DIR   (writes OUT_DIR/classroom.gltf, .bin, checker.png)
"""
import json, math, os, struct, sys, zlib


def box():
    """A unit cube [-0.5, 0.5]^3 with flat per-face normals and UVs: 24 vertices, 36 indices."""
    pos, nrm, uv, idx = [], [], [], []
    for axis in range(3):
        for sign in (-1, 1):
            n = [0, 0, 0]
            n[axis] = sign
            u_axis, v_axis = [a for a in range(3) if a != axis]
            base = len(pos)
            for (a, b) in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                p = [0.0, 0.0, 0.0]
                p[axis] = 0.5 * sign
                p[u_axis] = 0.5 * a
                p[v_axis] = 0.5 * b
                pos.append(p)
                nrm.append(n)
                uv.append([(a + 1) / 2, (b + 1) / 2])
            quad = [base, base + 1, base + 2, base, base + 2, base + 3]
            # Counter-clockwise seen from outside.
            if (sign > 0) != ((axis == 1)):
                quad = [base, base + 2, base + 1, base, base + 3, base + 2]
            idx += quad
    return pos, nrm, uv, idx


def checker_png(size=64, squares=8):
    rows = b""
    for y in range(size):
        row = bytearray([0])
        for x in range(size):
            dark = ((x * squares // size) + (y * squares // size)) % 2
            row += bytes([60, 50, 45] if dark else [220, 210, 190])
        rows += bytes(row)
    chunk = lambda t, d: struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", size, size, 8, 2, 0, 0, 0)) +
            chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b""))


def main():
    out = sys.argv[1]
    os.makedirs(out, exist_ok=True)
    pos, nrm, uv, idx = box()
    blob = b"".join(struct.pack("<3f", *p) for p in pos) + b"".join(struct.pack("<3f", *n) for n in nrm)
    blob += b"".join(struct.pack("<2f", *t) for t in uv) + b"".join(struct.pack("<H", i) for i in idx)
    open(os.path.join(out, "classroom.bin"), "wb").write(blob)
    open(os.path.join(out, "checker.png"), "wb").write(checker_png())
    lo = [min(p[k] for p in pos) for k in range(3)]
    hi = [max(p[k] for p in pos) for k in range(3)]
    n = len(pos)
    lambert = {"KHR_materials_specular": {"specularFactor": 0}}
    mats = [("wall", [0.75, 0.75, 0.72], False), ("floor", [1, 1, 1], True), ("desk", [0.9, 0.8, 0.6], True),
            ("leg", [0.25, 0.25, 0.27], False), ("chair", [0.2, 0.35, 0.55], False)]
    materials = []
    for name, colour, textured in mats:
        pbr = {"baseColorFactor": colour + [1], "metallicFactor": 0, "roughnessFactor": 1}
        if textured:
            pbr["baseColorTexture"] = {"index": 0}
        materials.append({"name": name, "pbrMetallicRoughness": pbr, "extensions": lambert, "doubleSided": True})
    meshes = [{"name": m[0], "primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2},
                                             "indices": 3, "material": k}]} for k, m in enumerate(mats)]
    nodes = []

    def add(mesh, centre, size):
        nodes.append({"mesh": mesh, "translation": centre, "scale": size})

    W, H, D, t = 8.0, 3.0, 6.0, 0.1  # room x in [0, W], y in [0, H], z in [0, D]; wall thickness t
    add(1, [W / 2, -t / 2, D / 2], [W + 2 * t, t, D + 2 * t])  # floor
    add(0, [W / 2, H + t / 2, D / 2], [W + 2 * t, t, D + 2 * t])  # ceiling
    add(0, [-t / 2, H / 2, D / 2], [t, H, D])  # -x wall
    add(0, [W / 2, H / 2, -t / 2], [W, H, t])  # back wall
    add(0, [W / 2, H / 2, D + t / 2], [W, H, t])  # front wall
    # +x wall with four windows (z spans of 0.9 m, y in [0.9, 2.3]): sill band, lintel band, five piers.
    add(0, [W + t / 2, 0.45, D / 2], [t, 0.9, D])
    add(0, [W + t / 2, (2.3 + H) / 2, D / 2], [t, H - 2.3, D])
    edges = [0.0]
    for k in range(4):
        z0 = 0.45 + k * 1.45
        edges += [z0, z0 + 0.9]
    edges.append(D)
    for a, b in zip(edges[::2], edges[1::2]):
        add(0, [W + t / 2, 1.6, (a + b) / 2], [t, 1.4, b - a])
    # 4 x 4 desks (top 1.1 x 0.6 at 0.75 m on four legs), a chair behind each (seat, back, legs).
    for i in range(4):
        for j in range(4):
            x, z = 1.5 + 1.6 * i, 1.0 + 1.2 * j
            add(2, [x, 0.74, z], [1.1, 0.03, 0.6])
            for dx in (-0.5, 0.5):
                for dz in (-0.25, 0.25):
                    add(3, [x + dx, 0.365, z + dz], [0.04, 0.73, 0.04])
            cz = z + 0.5
            add(4, [x, 0.45, cz], [0.42, 0.03, 0.4])
            add(4, [x, 0.7, cz + 0.2], [0.42, 0.45, 0.03])
            for dx in (-0.19, 0.19):
                for dz in (-0.17, 0.17):
                    add(3, [x + dx, 0.22, cz + dz], [0.03, 0.44, 0.03])
    cam = len(nodes)
    # Camera in the -x, +z corner at 1.7 m looking at the windows' side of the room, down a little.
    eye, at = [0.6, 1.7, 5.5], [6.0, 0.7, 2.0]
    f = [a - e for a, e in zip(at, eye)]
    l = math.sqrt(sum(c * c for c in f))
    f = [c / l for c in f]
    yaw = math.atan2(-f[0], -f[2])
    pitch = math.asin(f[1])
    q_yaw = [0, math.sin(yaw / 2), 0, math.cos(yaw / 2)]
    q_pitch = [math.sin(pitch / 2), 0, 0, math.cos(pitch / 2)]
    x1, y1, z1, w1 = q_yaw
    x2, y2, z2, w2 = q_pitch
    q = [w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2, w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
         w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2, w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2]
    nodes.append({"camera": 0, "translation": eye, "rotation": q})
    gltf = {
        "asset": {"version": "2.0", "generator": "envgrid tests/bench/make_classroom.py"},
        "extensionsUsed": ["KHR_materials_specular"],
        "scene": 0, "scenes": [{"nodes": list(range(len(nodes)))}], "nodes": nodes, "meshes": meshes,
        "materials": materials, "textures": [{"source": 0, "sampler": 0}], "images": [{"uri": "checker.png"}],
        "samplers": [{"magFilter": 9729, "minFilter": 9729}],
        "cameras": [{"type": "perspective", "perspective": {"yfov": math.radians(65), "aspectRatio": 16 / 9,
                                                            "znear": 0.05}}],
        "buffers": [{"uri": "classroom.bin", "byteLength": len(blob)}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 12 * n},
                        {"buffer": 0, "byteOffset": 12 * n, "byteLength": 12 * n},
                        {"buffer": 0, "byteOffset": 24 * n, "byteLength": 8 * n},
                        {"buffer": 0, "byteOffset": 32 * n, "byteLength": 2 * len(idx)}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": n, "type": "VEC3", "min": lo, "max": hi},
                      {"bufferView": 1, "componentType": 5126, "count": n, "type": "VEC3"},
                      {"bufferView": 2, "componentType": 5126, "count": n, "type": "VEC2"},
                      {"bufferView": 3, "componentType": 5123, "count": len(idx), "type": "SCALAR"}],
    }
    json.dump(gltf, open(os.path.join(out, "classroom.gltf"), "w"))
    print(os.path.join(out, "classroom.gltf"))


if __name__ == "__main__":
    main()
