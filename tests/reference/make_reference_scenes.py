#!/usr/bin/env python3
"""Write envgrid's reference scenes and environment maps into OUTDIR.

usage: python3 make_reference_scenes.py OUTDIR

Writes (deterministically; needs only numpy and the OpenEXR module):
  room.gltf + room.bin   closed 4 x 3 x 5 m room, window hole in the +X wall, three boxes
                         (one box mesh instanced by two nodes), perspective camera inside
  open.gltf + open.bin   smooth UV sphere (~2.2k tris) on a 20 x 20 m ground quad, camera outside
  sky.exr                512 x 256 equirect sky: gradient sky, 0.2 ground, 3-degree sun of ~2000
                         at elevation 35 deg whose light enters the room's window and hits the floor
  soft.exr               256 x 128 smooth sky only (no sun)
  marker.exr             256 x 128 map for the orientation check (orientation_check.py)

Conventions: envgrid docs/method/algorithm.md §1 (glTF, +Y up, metres; cameras look down local -Z;
equirect s = 1/2 + atan2(z, x) / (2 pi), t = acos(y) / pi, row 0 = zenith).
All materials: metallicFactor 0, roughnessFactor 1, KHR_materials_specular specularFactor 0,
so the glTF BRDF is exactly Lambert with albedo baseColorFactor.
"""
import json, math, os, struct, sys
import numpy as np

# ----------------------------------------------------------------------------- scene constants
ROOM_X = (-2.0, 2.0)          # 4 m
ROOM_Y = (0.0, 3.0)           # 3 m
ROOM_Z = (-2.5, 2.5)          # 5 m
# window opening in the +X wall (x = 2): z range, y range
WIN_Z = (-0.7, 0.9)
WIN_Y = (1.0, 2.2)

SUN_ELEV_DEG = 35.0
SUN_AZIM_DEG = 20.0           # alpha in docs/method/algorithm.md §1: d = (sin th cos a, cos th, sin th sin a)
SUN_RADIUS_DEG = 1.5          # disk 3 degrees wide
SUN_RADIANCE = (2000.0, 1900.0, 1700.0)


def sun_direction():
    th = math.radians(90.0 - SUN_ELEV_DEG)
    a = math.radians(SUN_AZIM_DEG)
    return np.array([math.sin(th) * math.cos(a), math.cos(th), math.sin(th) * math.sin(a)])


def sun_floor_patch():
    """Corners (x, z) on the floor of the window's sunlit patch (straight projection of the hole)."""
    d = sun_direction()
    pts = []
    for y in WIN_Y:
        for z in WIN_Z:
            p = np.array([ROOM_X[1], y, z])
            t = p[1] / d[1]
            q = p - t * d
            pts.append((round(q[0], 3), round(q[2], 3)))
    return pts


# ----------------------------------------------------------------------------- glTF builder
class GltfBuilder:
    def __init__(self, bin_name):
        self.bin_name = bin_name
        self.buf = bytearray()
        self.g = {"asset": {"version": "2.0", "generator": "envgrid tests/reference/make_reference_scenes.py"},
                  "extensionsUsed": ["KHR_materials_specular"],
                  "scene": 0, "scenes": [{"nodes": []}], "nodes": [], "meshes": [],
                  "materials": [], "accessors": [], "bufferViews": [], "buffers": [], "cameras": []}

    def _view(self, data, target):
        while len(self.buf) % 4:
            self.buf += b"\0"
        off = len(self.buf)
        self.buf += data
        self.g["bufferViews"].append({"buffer": 0, "byteOffset": off, "byteLength": len(data), "target": target})
        return len(self.g["bufferViews"]) - 1

    def _accessor(self, arr, ctype, typ, target, minmax=False):
        v = self._view(arr.tobytes(), target)
        a = {"bufferView": v, "componentType": ctype, "count": int(arr.shape[0]), "type": typ}
        if minmax:
            a["min"] = [float(x) for x in arr.min(0)]
            a["max"] = [float(x) for x in arr.max(0)]
        self.g["accessors"].append(a)
        return len(self.g["accessors"]) - 1

    def material(self, name, rgb, double_sided=False):
        m = {"name": name,
             "pbrMetallicRoughness": {"baseColorFactor": [float(c) for c in rgb] + [1.0],
                                      "metallicFactor": 0.0, "roughnessFactor": 1.0},
             "extensions": {"KHR_materials_specular": {"specularFactor": 0.0}}}
        if double_sided:
            m["doubleSided"] = True
        self.g["materials"].append(m)
        return len(self.g["materials"]) - 1

    def mesh(self, name, P, N, F, material):
        P = np.ascontiguousarray(P, np.float32)
        N = np.ascontiguousarray(N, np.float32)
        F = np.ascontiguousarray(F, np.uint16).reshape(-1)
        assert len(P) < 65536 and len(P) == len(N)
        ip = self._accessor(P, 5126, "VEC3", 34962, minmax=True)
        inn = self._accessor(N, 5126, "VEC3", 34962)
        ii = self._accessor(F.reshape(-1, 1), 5123, "SCALAR", 34963)
        self.g["accessors"][ii]["type"] = "SCALAR"
        self.g["meshes"].append({"name": name, "primitives": [
            {"attributes": {"POSITION": ip, "NORMAL": inn}, "indices": ii, "material": material, "mode": 4}]})
        return len(self.g["meshes"]) - 1

    def node(self, name, mesh=None, camera=None, translation=None, rotation=None, scale=None,
             children=None, root=True):
        n = {"name": name}
        if mesh is not None:
            n["mesh"] = mesh
        if camera is not None:
            n["camera"] = camera
        if translation is not None:
            n["translation"] = [float(x) for x in translation]
        if rotation is not None:
            n["rotation"] = [float(x) for x in rotation]
        if scale is not None:
            n["scale"] = [float(x) for x in scale]
        if children:
            n["children"] = list(children)
        self.g["nodes"].append(n)
        i = len(self.g["nodes"]) - 1
        if root:
            self.g["scenes"][0]["nodes"].append(i)
        return i

    def camera(self, yfov_deg, aspect=None, znear=0.05):
        p = {"yfov": math.radians(yfov_deg), "znear": znear, "zfar": 1000.0}
        if aspect:
            p["aspectRatio"] = aspect
        self.g["cameras"].append({"type": "perspective", "perspective": p})
        return len(self.g["cameras"]) - 1

    def write(self, outdir, gltf_name):
        with open(os.path.join(outdir, self.bin_name), "wb") as f:
            f.write(bytes(self.buf))
        self.g["buffers"] = [{"uri": self.bin_name, "byteLength": len(self.buf)}]
        if not self.g["cameras"]:
            del self.g["cameras"]
        with open(os.path.join(outdir, gltf_name), "w") as f:
            json.dump(self.g, f, indent=1)


# ----------------------------------------------------------------------------- geometry helpers
def quad(p0, p1, p2, p3, n):
    """Quad p0..p3 counter-clockwise seen from the side n points to."""
    P = np.array([p0, p1, p2, p3], float)
    e = np.cross(P[1] - P[0], P[2] - P[0])
    assert np.dot(e, n) > 0, (P, n)
    return P, np.tile(np.array(n, float), (4, 1)), np.array([[0, 1, 2], [0, 2, 3]])


def merge(parts):
    Ps, Ns, Fs, o = [], [], [], 0
    for P, N, F in parts:
        Ps.append(P); Ns.append(N); Fs.append(F + o); o += len(P)
    return np.concatenate(Ps), np.concatenate(Ns), np.concatenate(Fs)


def unit_box():
    """Axis-aligned box [-0.5, 0.5]^3, outward flat normals (24 vertices, 12 triangles)."""
    parts = []
    for ax in range(3):
        for sgn in (-1.0, 1.0):
            n = np.zeros(3); n[ax] = sgn
            u = np.zeros(3); u[(ax + 1) % 3] = 1
            v = np.cross(n, u)
            c = 0.5 * n
            pts = [c - 0.5 * u - 0.5 * v, c + 0.5 * u - 0.5 * v, c + 0.5 * u + 0.5 * v, c - 0.5 * u + 0.5 * v]
            parts.append(quad(*pts, n))
    return merge(parts)


def wall_with_hole(axis_fixed, value, inward, a_range, b_range, a_cuts, b_cuts, axes):
    """Wall on the plane coord[axis_fixed] = value, split into a 3x3 grid at a_cuts x b_cuts with
    the centre cell removed (no T-junctions). axes = (a_axis, b_axis)."""
    a_edges = [a_range[0], a_cuts[0], a_cuts[1], a_range[1]]
    b_edges = [b_range[0], b_cuts[0], b_cuts[1], b_range[1]]
    parts = []
    n = np.zeros(3); n[axis_fixed] = inward
    for i in range(3):
        for j in range(3):
            if i == 1 and j == 1:
                continue
            corners = []
            for (a, b) in [(a_edges[i], b_edges[j]), (a_edges[i + 1], b_edges[j]),
                           (a_edges[i + 1], b_edges[j + 1]), (a_edges[i], b_edges[j + 1])]:
                p = np.zeros(3); p[axis_fixed] = value; p[axes[0]] = a; p[axes[1]] = b
                corners.append(p)
            if np.dot(np.cross(corners[1] - corners[0], corners[2] - corners[0]), n) < 0:
                corners = corners[::-1]
            parts.append(quad(*corners, n))
    return merge(parts)


def plane_rect(axis_fixed, value, inward, a_range, b_range, axes, na=1, nb=1):
    """Rectangle subdivided na x nb, normal = inward * e_axis."""
    n = np.zeros(3); n[axis_fixed] = inward
    parts = []
    A = np.linspace(a_range[0], a_range[1], na + 1)
    B = np.linspace(b_range[0], b_range[1], nb + 1)
    for i in range(na):
        for j in range(nb):
            corners = []
            for (a, b) in [(A[i], B[j]), (A[i + 1], B[j]), (A[i + 1], B[j + 1]), (A[i], B[j + 1])]:
                p = np.zeros(3); p[axis_fixed] = value; p[axes[0]] = a; p[axes[1]] = b
                corners.append(p)
            if np.dot(np.cross(corners[1] - corners[0], corners[2] - corners[0]), n) < 0:
                corners = corners[::-1]
            parts.append(quad(*corners, n))
    return merge(parts)


def uv_sphere(radius, nseg=48, nring=24):
    """Smooth UV sphere: (nring+1) x (nseg+1) vertices, 2 * nseg * (nring - 1) triangles."""
    P, N = [], []
    for r in range(nring + 1):
        th = math.pi * r / nring
        for s in range(nseg + 1):
            ph = 2 * math.pi * s / nseg
            n = np.array([math.sin(th) * math.cos(ph), math.cos(th), -math.sin(th) * math.sin(ph)])
            P.append(radius * n); N.append(n)
    F = []
    row = nseg + 1
    for r in range(nring):
        for s in range(nseg):
            a, b, c, d = r * row + s, r * row + s + 1, (r + 1) * row + s + 1, (r + 1) * row + s
            if r > 0:
                F.append([a, d, b])       # upper triangle (skipped at the north pole)
            if r < nring - 1:
                F.append([b, d, c])       # lower triangle (skipped at the south pole)
    P, N, F = np.array(P), np.array(N), np.array(F)
    # check winding is outward
    c = (P[F[:, 0]] + P[F[:, 1]] + P[F[:, 2]]) / 3
    e = np.cross(P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]])
    assert np.all(np.einsum("ij,ij->i", e, c) > 0)
    return P, N, F


def quat_from_matrix(R):
    """Unit quaternion (x, y, z, w) of a rotation matrix."""
    m = R
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        w = 0.25 * s; x = (m[2, 1] - m[1, 2]) / s; y = (m[0, 2] - m[2, 0]) / s; z = (m[1, 0] - m[0, 1]) / s
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        w = (m[2, 1] - m[1, 2]) / s; x = 0.25 * s; y = (m[0, 1] + m[1, 0]) / s; z = (m[0, 2] + m[2, 0]) / s
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        w = (m[0, 2] - m[2, 0]) / s; x = (m[0, 1] + m[1, 0]) / s; y = 0.25 * s; z = (m[1, 2] + m[2, 1]) / s
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        w = (m[1, 0] - m[0, 1]) / s; x = (m[0, 2] + m[2, 0]) / s; y = (m[1, 2] + m[2, 1]) / s; z = 0.25 * s
    q = np.array([x, y, z, w])
    return q / np.linalg.norm(q)


def look_at_quat(eye, target, up=(0, 1, 0)):
    f = np.asarray(target, float) - np.asarray(eye, float)
    f /= np.linalg.norm(f)
    r = np.cross(f, up); r /= np.linalg.norm(r)
    u = np.cross(r, f)
    R = np.stack([r, u, -f], axis=1)     # camera local +X, +Y, +Z (looks down -Z)
    return quat_from_matrix(R)


def quat_axis_angle(axis, deg):
    axis = np.asarray(axis, float); axis /= np.linalg.norm(axis)
    h = math.radians(deg) / 2
    return np.array([*(axis * math.sin(h)), math.cos(h)])


# ----------------------------------------------------------------------------- scenes
ROOM_CAMERA = dict(eye=(-1.6, 2.1, 2.3), target=(0.5, 0.45, -0.6), yfov_deg=60.0)
OPEN_CAMERA = dict(eye=(0.8, 2.0, 5.6), target=(-0.6, 0.6, 0.0), yfov_deg=60.0)


def make_room(outdir):
    b = GltfBuilder("room.bin")
    m_wall = b.material("walls_grey", (0.8, 0.8, 0.8), double_sided=True)
    m_floor = b.material("floor_reddish", (0.5, 0.3, 0.25), double_sided=True)
    m_green = b.material("box_green", (0.1, 0.3, 0.1))
    m_blue = b.material("box_blue", (0.2, 0.3, 0.7))

    x0, x1 = ROOM_X; y0, y1 = ROOM_Y; z0, z1 = ROOM_Z
    walls = merge([
        # +X wall with the window hole (inward normal -X); grid axes (z, y)
        wall_with_hole(0, x1, -1.0, (z0, z1), (y0, y1), WIN_Z, WIN_Y, (2, 1)),
        plane_rect(0, x0, +1.0, (z0, z1), (y0, y1), (2, 1), 2, 2),     # -X wall
        plane_rect(2, z0, +1.0, (x0, x1), (y0, y1), (0, 1), 2, 2),     # -Z wall
        plane_rect(2, z1, -1.0, (x0, x1), (y0, y1), (0, 1), 2, 2),     # +Z wall
        plane_rect(1, y1, -1.0, (x0, x1), (z0, z1), (0, 2), 2, 2),     # ceiling
    ])
    floor = plane_rect(1, y0, +1.0, (x0, x1), (z0, z1), (0, 2), 4, 5)
    me_walls = b.mesh("walls", *walls, m_wall)
    me_floor = b.mesh("floor", *floor, m_floor)
    me_gbox = b.mesh("green_box", *unit_box(), m_green)
    me_bbox = b.mesh("blue_box", *unit_box(), m_blue)

    b.node("walls", mesh=me_walls)
    b.node("floor", mesh=me_floor)
    # furniture group: parent translation, children with TRS; the green box mesh is used twice
    kids = []
    kids.append(b.node("green_box_A", mesh=me_gbox, translation=(0.0, 0.35, 0.0),
                       rotation=quat_axis_angle((0, 1, 0), 25.0), scale=(0.7, 0.7, 0.7), root=False))
    kids.append(b.node("green_box_B", mesh=me_gbox, translation=(-1.2, 0.25, -1.4),
                       rotation=quat_axis_angle((0, 1, 0), -10.0), scale=(0.9, 0.5, 0.6), root=False))
    kids.append(b.node("blue_box", mesh=me_bbox, translation=(0.9, 0.6, -1.5),
                       rotation=quat_axis_angle((0, 1, 0), 40.0), scale=(0.5, 1.2, 0.5), root=False))
    b.node("furniture", translation=(0.1, 0.0, -0.6), children=kids)

    cam = b.camera(ROOM_CAMERA["yfov_deg"], aspect=4.0 / 3.0)
    b.node("camera", camera=cam, translation=ROOM_CAMERA["eye"],
           rotation=look_at_quat(ROOM_CAMERA["eye"], ROOM_CAMERA["target"]))
    b.write(outdir, "room.gltf")
    return sum(len(m["primitives"]) for m in b.g["meshes"])


def make_open(outdir):
    b = GltfBuilder("open.bin")
    m_ground = b.material("ground_grey", (0.45, 0.45, 0.4), double_sided=True)
    m_sphere = b.material("sphere_yellow", (0.7, 0.6, 0.2))
    g = plane_rect(1, 0.0, +1.0, (-10.0, 10.0), (-10.0, 10.0), (0, 2), 1, 1)
    me_g = b.mesh("ground", *g, m_ground)
    me_s = b.mesh("sphere", *uv_sphere(1.0, 48, 24), m_sphere)
    b.node("ground", mesh=me_g)
    b.node("sphere", mesh=me_s, translation=(0.0, 1.0, 0.0))
    cam = b.camera(OPEN_CAMERA["yfov_deg"], aspect=4.0 / 3.0)
    b.node("camera", camera=cam, translation=OPEN_CAMERA["eye"],
           rotation=look_at_quat(OPEN_CAMERA["eye"], OPEN_CAMERA["target"]))
    b.write(outdir, "open.gltf")


# ----------------------------------------------------------------------------- environment maps
def texel_directions(W, H):
    """World directions of texel centres, (H, W, 3), per docs/method/algorithm.md §1."""
    s = (np.arange(W) + 0.5) / W
    t = (np.arange(H) + 0.5) / H
    S, T = np.meshgrid(s, t)
    th = math.pi * T
    al = 2 * math.pi * (S - 0.5)
    return np.stack([np.sin(th) * np.cos(al), np.cos(th), np.sin(th) * np.sin(al)], -1)


def smooth_sky(d):
    """Smooth analytic sky radiance (linear RGB) for unit directions d (..., 3): a blue gradient
    (~0.5 at the zenith to ~1.4 at the horizon) brighter towards the sun's azimuth, 0.2 ground."""
    y = d[..., 1]
    el = np.clip(y, 0.0, 1.0)
    f = el ** 0.5
    horizon = np.array([1.25, 1.3, 1.4])
    zenith = np.array([0.35, 0.5, 0.95])
    sky = horizon * (1 - f[..., None]) + zenith * f[..., None]
    # smooth azimuthal asymmetry (so that a mirrored or rotated map is visible without the sun)
    sd = sun_direction()
    hd = np.array([sd[0], 0.0, sd[2]]); hd /= np.linalg.norm(hd)
    c = d[..., 0] * hd[0] + d[..., 2] * hd[2]
    sky = sky * (1.0 + 0.25 * c)[..., None]
    ground = np.broadcast_to(np.array([0.2, 0.2, 0.2]), sky.shape)
    return np.where((y >= 0)[..., None], sky, ground)


def make_sky(W=512, H=256, sun=True):
    d = texel_directions(W, H)
    img = smooth_sky(d)
    nsun = 0
    if sun:
        sd = sun_direction()
        cosang = np.clip(d @ sd, -1, 1)
        m = cosang >= math.cos(math.radians(SUN_RADIUS_DEG))
        img = img.copy()
        img[m] = np.array(SUN_RADIANCE)
        nsun = int(m.sum())
    return img.astype(np.float32), nsun


def make_marker(W=256, H=128):
    """Marker map: dark grey, with coloured 12-degree caps around the axis directions
    +X red, -X yellow, +Z blue, -Z green, +Y white, -Y magenta, and a smooth ramp elsewhere."""
    d = texel_directions(W, H)
    img = np.zeros(d.shape)
    img[...] = 0.05 + 0.05 * (d + 1.0)            # smooth, direction-dependent background
    caps = [((1, 0, 0), (1, 0, 0)), ((-1, 0, 0), (1, 1, 0)), ((0, 0, 1), (0, 0, 1)),
            ((0, 0, -1), (0, 1, 0)), ((0, 1, 0), (1, 1, 1)), ((0, -1, 0), (1, 0, 1))]
    for ax, col in caps:
        m = d @ np.array(ax, float) >= math.cos(math.radians(12.0))
        img[m] = col
    return img.astype(np.float32)


def write_exr_rgb(path, rgb):
    """Float32 RGB EXR (ZIP) whose values are all exactly representable as half floats
    (lossless under any half conversion; compresses much better)."""
    import OpenEXR
    rgb = np.ascontiguousarray(rgb.astype(np.float16).astype(np.float32))
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with OpenEXR.File(header, {"RGB": rgb}) as f:
        f.write(path)


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    out = sys.argv[1]
    os.makedirs(out, exist_ok=True)
    make_room(out)
    make_open(out)
    sky, nsun = make_sky(512, 256, sun=True)
    write_exr_rgb(os.path.join(out, "sky.exr"), sky)
    soft, _ = make_sky(256, 128, sun=False)
    write_exr_rgb(os.path.join(out, "soft.exr"), soft)
    write_exr_rgb(os.path.join(out, "marker.exr"), make_marker())
    sd = sun_direction()
    s = 0.5 + math.atan2(sd[2], sd[0]) / (2 * math.pi)
    t = math.acos(sd[1]) / math.pi
    print(f"sun: direction {np.round(sd, 4).tolist()} at (s, t) = ({s:.4f}, {t:.4f}), {nsun} texels of "
          f"{SUN_RADIANCE}; sunlit floor patch corners (x, z): {sun_floor_patch()}")
    print(f"wrote room.gltf/.bin, open.gltf/.bin, sky.exr, soft.exr, marker.exr into {out}")


if __name__ == "__main__":
    main()
