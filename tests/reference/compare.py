#!/usr/bin/env python3
"""Compare an envgrid render with two Cycles reference renders (different seeds) of the same case.

usage:
  compare.py OURS.exr REF_SEED1.exr REF_SEED2.exr [options]
  compare.py OURS.exr --case room_sky_d3 [options]      (refs = cycles/<case>_seed1.exr, _seed2.exr)

options:
  --ours2 OURS2.exr   a second envgrid render of the same case with another seed: our noise is then
                      measured from (OURS - OURS2)^2 / 2 and the two are averaged (with --ours-spp
                      too, the larger of that and the scaled reference noise is used). Without it our
                      per-pixel variance is taken equal to one Cycles render's, times
                      REF_SPP / OURS_SPP when both are known (--ours-spp, --ref-spp or EXR metadata).
  --ours-spp N        samples per pixel of OURS (scales the assumed noise, see above)
  --ref-spp N         samples per pixel of each Cycles render (default: read from its EXR metadata)
  --grid CxR          region grid, columns x rows (default 4x3)
  --zmax Z            pass when every |z| < Z (default 4)
  --rel-floor F       add (F * reference mean)^2 to every variance, for known tiny systematic
                      differences (Cycles looks the map up bilinearly, envgrid nearest; ray offsets)
                      (default 0.005; 0 = pure noise test)
  --quiet             print only the failing rows and the summary

What it computes, per channel (R, G, B): the mean over the whole image and over each region of the
grid, for ours and for the reference R = (A + B) / 2. The noise of a region mean is estimated from
per-pixel variances assuming independent pixels: one Cycles render has per-pixel variance
(A - B)^2 / 2, so Var(mean R) = sum((A - B)^2 / 2) / (2 n^2). z = (ours - ref) / sqrt(Var_ours + Var_ref
+ floor^2). Cycles' blue-noise sample pattern makes neighbouring pixels' errors anti-correlated, so
this estimate is on the safe (large) side for the reference. It also prints the ratio ours / ref per
region (a factor pi, 1/pi, a mirrored or flipped map, a rotated sun show up there at once), a
seed-vs-seed self-check of the noise model, and hints when a flipped image or a factor pi fits better.

exit status: 0 all |z| < zmax; 1 some |z| >= zmax or non-finite pixels in ours; 2 bad input.
"""
import argparse, math, os, sys
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


def read_exr(path):
    """(H, W, 3) float64 RGB, row 0 = top, and the header dict."""
    import OpenEXR
    with OpenEXR.File(path) as f:
        part = f.parts[0]
        ch = part.channels
        hdr = dict(part.header)
        if "RGB" in ch:
            a = np.asarray(ch["RGB"].pixels)[..., :3]
        elif "RGBA" in ch:
            a = np.asarray(ch["RGBA"].pixels)[..., :3]
        else:
            keys = list(ch.keys())

            def pick(c):
                for k in keys:
                    if k == c or k.endswith("." + c):
                        return np.asarray(ch[k].pixels)
                raise KeyError(f"{path}: no channel {c} in {keys}")
            a = np.stack([pick("R"), pick("G"), pick("B")], -1)
        return np.array(a, np.float64), hdr


def header_spp(hdr):
    for k, v in hdr.items():
        if isinstance(k, str) and k.startswith("cycles.") and k.endswith(".samples"):
            try:
                return int(str(v))
            except ValueError:
                pass
    return None


def regions(H, W, cols, rows):
    """[(name, slice_y, slice_x)]: whole image, then the grid (row-major, r0 = top, c0 = left)."""
    out = [("all", slice(0, H), slice(0, W))]
    ys = np.linspace(0, H, rows + 1).round().astype(int)
    xs = np.linspace(0, W, cols + 1).round().astype(int)
    for r in range(rows):
        for c in range(cols):
            out.append((f"r{r}c{c}", slice(ys[r], ys[r + 1]), slice(xs[c], xs[c + 1])))
    return out


def region_stats(img, var_px, regs, var_scale):
    """Means (nreg, 3) and variances of the means (nreg, 3); var_scale divides sum(var_px)/n^2."""
    m = np.array([img[sy, sx].reshape(-1, 3).mean(0) for _, sy, sx in regs])
    v = np.array([var_px[sy, sx].reshape(-1, 3).sum(0) / (var_px[sy, sx].shape[0] * var_px[sy, sx].shape[1]) ** 2
                  for _, sy, sx in regs]) / var_scale
    return m, v


def zscores(mo, vo, mr, vr, floor):
    var = vo + vr + (floor * np.abs(mr)) ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(var > 0, (mo - mr) / np.sqrt(var), np.where(mo == mr, 0.0, np.inf))
    return z


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("ours")
    ap.add_argument("refs", nargs="*")
    ap.add_argument("--case")
    ap.add_argument("--refdir", default=os.path.join(HERE, "cycles"))
    ap.add_argument("--ours2")
    ap.add_argument("--ours-spp", type=int)
    ap.add_argument("--ref-spp", type=int)
    ap.add_argument("--grid", default="4x3")
    ap.add_argument("--zmax", type=float, default=4.0)
    ap.add_argument("--rel-floor", type=float, default=0.005)
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args()

    if a.case:
        if a.refs:
            ap.error("give either two reference EXRs or --case, not both")
        refs = [os.path.join(a.refdir, f"{a.case}_seed{k}.exr") for k in (1, 2)]
    else:
        if len(a.refs) != 2:
            ap.error("need exactly two reference EXRs (two Cycles seeds) or --case")
        refs = a.refs
    try:
        cols, rows = (int(x) for x in a.grid.lower().split("x"))
    except ValueError:
        ap.error("--grid wants CxR, e.g. 4x3")

    try:
        O, _ = read_exr(a.ours)
        A, ha = read_exr(refs[0])
        B, hb = read_exr(refs[1])
        O2 = read_exr(a.ours2)[0] if a.ours2 else None
    except Exception as e:  # noqa: BLE001
        print(f"error: {e}", file=sys.stderr)
        return 2
    for name, X in [("ref seed 2", B), ("ours", O)] + ([("ours2", O2)] if O2 is not None else []):
        if X.shape != A.shape:
            print(f"error: {name} is {X.shape[1]}x{X.shape[0]}, reference is {A.shape[1]}x{A.shape[0]}",
                  file=sys.stderr)
            return 2
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
        print("error: non-finite pixels in the reference", file=sys.stderr)
        return 2
    bad = int((~np.isfinite(O)).any(-1).sum() + (0 if O2 is None else (~np.isfinite(O2)).any(-1).sum()))
    if bad:
        print(f"FAIL: {bad} pixels of ours are NaN/Inf (set to 0 for the table below)")
        O = np.nan_to_num(O, nan=0.0, posinf=0.0, neginf=0.0)
        if O2 is not None:
            O2 = np.nan_to_num(O2, nan=0.0, posinf=0.0, neginf=0.0)

    H, W, _ = A.shape
    regs = regions(H, W, cols, rows)
    ref_spp = a.ref_spp or header_spp(ha)
    R = 0.5 * (A + B)
    v1 = 0.5 * (A - B) ** 2                     # per-pixel variance of ONE Cycles render
    mr, vr = region_stats(R, v1, regs, 2.0)     # mean of two renders: variance / 2

    if O2 is not None:
        Om = 0.5 * (O + O2)
        mo, vo = region_stats(Om, 0.5 * (O - O2) ** 2, regs, 2.0)
        noise_note = "ours: mean of 2 renders, noise measured from their difference"
        if a.ours_spp and ref_spp:
            # rare events (a sun seen by few paths) can make the measured variance of a small region
            # 0 or tiny: never trust it below what the reference's noise predicts at our spp
            _, vo_ref = region_stats(O, v1 * (ref_spp / a.ours_spp), regs, 2.0)
            vo = np.maximum(vo, vo_ref)
            noise_note += ", at least the reference's noise scaled to --ours-spp"
    else:
        Om = O
        scale = 1.0
        if a.ours_spp and ref_spp:
            scale = ref_spp / a.ours_spp
        mo, vo = region_stats(O, v1 * scale, regs, 1.0)
        noise_note = (f"ours: 1 render, noise ASSUMED = one Cycles render's x {scale:.4g}"
                      + ("" if (a.ours_spp and ref_spp) else " (give --ours-spp to scale it, or --ours2)"))

    z = zscores(mo, vo, mr, vr, a.rel_floor)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(mr != 0, mo / mr, np.nan)

    # seed-vs-seed self-check: z of A vs B with the same noise model (should be ~N(0,1))
    mA, vA = region_stats(A, v1, regs, 1.0)
    mB, _ = region_stats(B, v1, regs, 1.0)
    zab = (mA - mB) / np.sqrt(np.maximum(2 * vA, 1e-300))

    print(f"ours: {a.ours}" + (f" + {a.ours2}" if a.ours2 else ""))
    print(f"refs: {refs[0]}, {refs[1]}  ({W}x{H}, {ref_spp if ref_spp else '?'} spp each)")
    print(f"{noise_note}; grid {cols}x{rows}; rel floor {a.rel_floor}; pass if all |z| < {a.zmax}")
    hdr = f"{'region':7s} | " + " | ".join(f"{c}: {'ours':>9s} {'ref':>9s} {'ratio':>7s} {'z':>7s}" for c in "RGB")
    print(hdr)
    print("-" * len(hdr))
    fails = 0
    for i, (name, _, _) in enumerate(regs):
        row_fail = bool(np.any(~(np.abs(z[i]) < a.zmax)))
        fails += row_fail
        if a.quiet and not row_fail:
            continue
        cells = " | ".join(f"   {mo[i, c]:9.5f} {mr[i, c]:9.5f} {ratio[i, c]:7.4f} {z[i, c]:7.2f}" for c in range(3))
        print(f"{name:7s} | {cells}" + ("   <-- FAIL" if row_fail else ""))
    print(f"seed-vs-seed self-check: max |z| = {np.max(np.abs(zab)):.2f}, rms z = {np.sqrt(np.mean(zab ** 2)):.2f} "
          f"over {zab.size} values (expect rms ~1 or below)")

    # hints for convention mistakes
    def chi2(img):
        m, _ = region_stats(img, v1, regs, 1.0)
        return float(np.sum(zscores(m, vo, mr, vr, a.rel_floor) ** 2))
    hints = []
    c0 = float(np.sum(z ** 2))
    for label, img in [("mirrored left-right", Om[:, ::-1]), ("upside down", Om[::-1, :]),
                       ("rotated 180 degrees", Om[::-1, ::-1])]:
        c = chi2(img)
        if c < 0.25 * c0 and c0 > len(regs) * 3 * a.zmax ** 2 / 4:
            hints.append(f"ours {label} fits the reference much better (chi2 {c:.3g} vs {c0:.3g})")
    g = ratio[0]
    lum = 0.2126 * g[0] + 0.7152 * g[1] + 0.0722 * g[2]
    for k, label in [(math.pi, "pi"), (1 / math.pi, "1/pi"), (2.0, "2"), (0.5, "1/2")]:
        if np.isfinite(lum) and abs(lum / k - 1) < 0.03:
            hints.append(f"whole-image ratio ours/ref ~ {label} ({lum:.4f}): energy convention?")
    sp = np.nanstd(ratio[1:], axis=0)
    if np.all(np.isfinite(sp)) and np.max(sp) > 0.1 and np.nanmax(np.abs(z)) > a.zmax:
        hints.append(f"region ratios vary a lot (std {np.round(sp, 3).tolist()}): geometry/orientation rather "
                     "than a global factor?")
    for h in hints:
        print("hint:", h)

    ok = fails == 0 and bad == 0
    print(f"{'PASS' if ok else 'FAIL'}: max |z| = {np.nanmax(np.abs(z)):.2f}; whole-image ratio "
          f"R {ratio[0, 0]:.4f} G {ratio[0, 1]:.4f} B {ratio[0, 2]:.4f}; {fails} of {len(regs)} regions failing")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
