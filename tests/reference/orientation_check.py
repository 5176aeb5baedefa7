#!/usr/bin/env python3
"""Check docs/method/algorithm.md §1's camera and equirect conventions against Blender Cycles.

usage: PYTHON_WITH_BPY orientation_check.py [--tools DIR] [--work DIR] [--threads 1]

Writes camera-only glTF scenes (camera at the origin looking along +X, -X, +Z, -Z, and tilted up),
renders each with Cycles (render_cycles.py, max-depth 0, background only) under marker.exr
(coloured caps: +X red, -X yellow, +Z blue, -Z green, +Y white, -Y magenta, on a smooth ramp
0.05 + 0.05 (d + 1) so every direction is distinct), and compares each image with a numpy
prediction made from envgrid's formulas: pinhole camera looking down local -Z with vertical yfov,
s = 1/2 + atan2(z, x) / (2 pi), t = acos(y) / pi, row 0 = zenith, rotation R looks up R_y(-R) d.
Also predicts with wrong conventions (s mirrored, t flipped, s shifted by 1/2 or 1/4, rotation sign)
to show that only the documented one matches. Exit 0 if the documented convention matches every view
best and closely (relative RMS < 3%).
"""
import argparse, json, math, os, subprocess, sys, tempfile
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import make_reference_scenes as mrs  # noqa: E402

W, H, YFOV = 64, 48, 60.0


def camera_gltf(path, eye, target, up=(0, 1, 0)):
    q = mrs.look_at_quat(eye, target, up)
    g = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
         "cameras": [{"type": "perspective", "perspective": {"yfov": math.radians(YFOV), "znear": 0.05,
                                                              "zfar": 100.0}}],
         "nodes": [{"name": "camera", "camera": 0, "translation": list(map(float, eye)),
                    "rotation": [float(x) for x in q]}]}
    with open(path, "w") as f:
        json.dump(g, f)
    M = np.eye(3)
    x, y, z, w = q
    M = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    return M


def bilinear(img, s, t):
    """Cycles-style bilinear lookup (texel centres at (i + 1/2) / W; wrap in s, clamp in t)."""
    Hm, Wm, _ = img.shape
    x = s * Wm - 0.5
    y = np.clip(t * Hm - 0.5, 0, Hm - 1)
    x0 = np.floor(x).astype(int); fx = (x - x0)[..., None]
    y0 = np.clip(np.floor(y).astype(int), 0, Hm - 1); fy = (y - y0)[..., None]
    y1 = np.clip(y0 + 1, 0, Hm - 1)
    x0w, x1w = x0 % Wm, (x0 + 1) % Wm
    return ((1 - fy) * ((1 - fx) * img[y0, x0w] + fx * img[y0, x1w])
            + fy * ((1 - fx) * img[y1, x0w] + fx * img[y1, x1w]))


def predict(envmap, Rcam, convention="doc", rot_deg=0.0, ss=4):
    """Mean over ss x ss sub-pixel directions of the bilinear map lookup, (H, W, 3)."""
    th = math.tan(math.radians(YFOV) / 2)
    acc = np.zeros((H, W, 3))
    for a in range(ss):
        for b in range(ss):
            px = (np.arange(W) + (a + 0.5) / ss) / W
            py = (np.arange(H) + (b + 0.5) / ss) / H
            X, Y = np.meshgrid((2 * px - 1) * th * W / H, (1 - 2 * py) * th)
            d = np.stack([X, Y, -np.ones_like(X)], -1) @ Rcam.T
            d /= np.linalg.norm(d, axis=-1, keepdims=True)
            phi = math.radians(rot_deg if convention != "rot_sign" else -rot_deg)
            x = d[..., 0] * math.cos(phi) - d[..., 2] * math.sin(phi)   # R_y(-phi) d
            z = d[..., 0] * math.sin(phi) + d[..., 2] * math.cos(phi)
            y = d[..., 1]
            s = (0.5 + np.arctan2(z, x) / (2 * math.pi)) % 1.0
            t = np.arccos(np.clip(y, -1, 1)) / math.pi
            if convention == "mirror_s":
                s = (1.0 - s) % 1.0
            elif convention == "flip_t":
                t = 1.0 - t
            elif convention == "shift_half":
                s = (s + 0.5) % 1.0
            elif convention == "shift_quarter":
                s = (s + 0.25) % 1.0
            acc += bilinear(envmap, s, t)
    return acc / ss ** 2


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tools", default=os.path.join(HERE, "..", "..", "..", "shared", "tools"))
    ap.add_argument("--work", default=None)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--spp", type=int, default=64)
    a = ap.parse_args()
    sys.path.insert(0, a.tools)
    from common import read_exr  # noqa: E402

    work = a.work or tempfile.mkdtemp(prefix="envgrid_orient_")
    os.makedirs(work, exist_ok=True)
    marker = mrs.make_marker()
    mrs.write_exr_rgb(os.path.join(work, "marker.exr"), marker)
    marker = marker.astype(np.float64)
    el = math.radians(40.0); az = math.radians(30.0)
    views = [("+X", (1, 0, 0), 0.0), ("-X", (-1, 0, 0), 0.0), ("+Z", (0, 0, 1), 0.0), ("-Z", (0, 0, -1), 0.0),
             ("up40_az30", (math.cos(el) * math.cos(az), math.sin(el), math.cos(el) * math.sin(az)), 0.0),
             ("+X_rot90", (1, 0, 0), 90.0)]
    conventions = ["doc", "mirror_s", "flip_t", "shift_half", "shift_quarter", "rot_sign"]
    ok = True
    print(f"{'view':10s} {'centre colour (cycles)':>26s}  rel-RMS vs prediction: " + " ".join(f"{c:>13s}" for c in conventions))
    for name, fwd, rot in views:
        gl = os.path.join(work, f"cam_{name.replace('+', 'p').replace('-', 'm')}.gltf")
        Rcam = camera_gltf(gl, (0, 0, 0), fwd)
        out = gl.replace(".gltf", ".exr")
        cmd = [sys.executable, os.path.join(a.tools, "render_cycles.py"), "--scene", gl, "--env",
               os.path.join(work, "marker.exr"), "--width", str(W), "--height", str(H), "--spp", str(a.spp),
               "--max-depth", "0", "--seed", "1", "--threads", str(a.threads), "--out", out, "--quiet",
               "--env-rotation-deg", str(rot)]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        img = read_exr(out).astype(np.float64)
        errs = []
        for c in conventions:
            if c == "rot_sign" and rot == 0.0:
                errs.append(float("nan")); continue
            p = predict(marker, Rcam, c, rot)
            errs.append(float(np.sqrt(np.mean((img - p) ** 2)) / np.sqrt(np.mean(p ** 2))))
        cc = img[H // 2 - 2:H // 2 + 2, W // 2 - 2:W // 2 + 2].reshape(-1, 3).mean(0)
        best = int(np.nanargmin(errs))
        good = best == 0 and errs[0] < 0.03
        ok &= good
        print(f"{name:10s} {str(np.round(cc, 3).tolist()):>26s}  {' ' * 23}" +
              " ".join(f"{e:13.4f}" for e in errs) + ("" if good else "   <-- MISMATCH"))
    print(f"work dir: {work}")
    print("PASS: Cycles matches docs/method/algorithm.md §1" if ok else "FAIL: Cycles disagrees with docs/method/algorithm.md §1")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
