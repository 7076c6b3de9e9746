#!/usr/bin/env python3
"""Can two superposed vessels be told apart in one view? A feasibility check on simulated cases.

Where a branch runs on top of its parent in one view, the mask holds their union and its skeleton
lies between the two centres (docs/tuning.md). This script checks whether the image itself places
both: along rows of each view (close to the epipolar lines of the simulator's biplane geometry),
where two true vessels cross one run of the true mask, it fits the log-attenuation profile
`log(I_bg) - log(I)` with the sum of two cylinders' chords (each averaged over the pixel and
blurred by the detector, a Gaussian of 1 px), their radii from the truth (stretched by the
crossing angle), times a common gain. The centres come from a grid search (0.25 px). It prints the
median distance of the fitted centres to the true ones, against the run's midpoint. Rows with one
vessel are fitted the same way with one chord.

--radius-error E multiplies each radius by a random factor in [1 - E, 1 + E] (seeded), as a stand-in
for radii measured in the other view.

Usage:
  venv/bin/python tools/superposition_fit.py CASES [--kind phantom] [--radius-error 0.2] [--step 3]
"""
import argparse
import glob
import json
import os

import numpy as np
from PIL import Image
from scipy.ndimage import gaussian_filter1d


def profile(s, c, r):
    """A cylinder's chord across positions `s`, averaged over each pixel, blurred by 1 px."""
    offsets = np.linspace(-0.5, 0.5, 5)
    y = np.mean([np.sqrt(np.maximum(r * r - (s + o - c) ** 2, 0.0)) for o in offsets], 0)
    return gaussian_filter1d(y, 1.0, mode="constant")


def fit(a, s, radii, lo, hi):
    """The centres in [lo, hi] (one per radius, in order) whose chords best explain `a`."""
    grid = np.arange(lo, hi + 0.01, 0.25 if len(radii) == 2 else 0.1)
    ys = [{c: profile(s, c, r) for c in grid} for r in radii]
    best = (np.inf, None)
    if len(radii) == 1:
        for c in grid:
            y = ys[0][c]
            k = (y @ a) / (y @ y + 1e-12)
            e = ((a - k * y) ** 2).sum()
            if e < best[0]:
                best = (e, (c,))
    else:
        for c1 in grid:
            for c2 in grid[grid >= c1]:
                y = ys[0][c1] + ys[1][c2]
                k = (y @ a) / (y @ y + 1e-12)
                e = ((a - k * y) ** 2).sum()
                if e < best[0]:
                    best = (e, (c1, c2))
    return best[1]


def crossings(uv, rpx, branch, row, lo, hi):
    """(u, radius along the row, branch) of each true vessel crossing `row` within [lo, hi]."""
    out = []
    for b in np.unique(branch):
        idx = np.where(branch == b)[0]
        v = uv[idx, 1]
        for j in np.where((v[:-1] - row) * (v[1:] - row) <= 0)[0]:
            a0, a1 = idx[j], idx[j + 1]
            if v[j + 1] == v[j]:
                continue
            f = (row - v[j]) / (v[j + 1] - v[j])
            u = uv[a0, 0] + f * (uv[a1, 0] - uv[a0, 0])
            d = uv[a1] - uv[a0]
            sin = abs(d[1]) / np.hypot(*d)
            # Vessels along the row cross it over a long stretch: no profile to fit.
            if lo - 1 <= u <= hi + 1 and sin > 0.3:
                out.append((u, rpx[a0] / sin, b))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("cases")
    ap.add_argument("--kind", default="phantom")
    ap.add_argument("--radius-error", type=float, default=0.0)
    ap.add_argument("--step", type=int, default=3, help="every STEP-th row")
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    rng = np.random.default_rng(a.seed)
    one, two, sep = [], [], []
    for case in sorted(glob.glob(os.path.join(a.cases, f"{a.kind}_*"))):
        cal = json.load(open(os.path.join(case, "calib.json")))
        g = np.genfromtxt(os.path.join(case, "gt_centerline.csv"), delimiter=",", names=True)
        x = np.stack([g["x_mm"], g["y_mm"], g["z_mm"]], 1)
        for vi, name in enumerate("ab"):
            img = np.array(Image.open(os.path.join(case, f"view_{name}.png"))).astype(float)
            mask = np.array(Image.open(os.path.join(case, f"mask_{name}.png"))) > 0
            v = cal["views"][vi]
            k, r, t = np.array(v["K"]), np.array(v["R"]), np.array(v["t"])
            cam = (r @ x.T).T + t
            p = (k @ cam.T).T
            uv = p[:, :2] / p[:, 2:3]
            rpx = g["radius_mm"] * k[0, 0] / cam[:, 2]
            h, w = mask.shape
            for row in range(4, h - 4, a.step):
                cols = np.where(mask[row])[0]
                if len(cols) == 0:
                    continue
                for run in np.split(cols, np.where(np.diff(cols) > 1)[0] + 1):
                    lo, hi = run[0], run[-1]
                    if hi - lo < 4 or lo < 6 or hi > w - 7:
                        continue
                    cr = crossings(uv, rpx, g["branch"], row, lo, hi)
                    if len(cr) not in (1, 2) or (len(cr) == 2 and cr[0][2] == cr[1][2]):
                        continue
                    cr.sort()
                    bg = np.median(np.concatenate([img[row, lo - 6:lo - 2], img[row, hi + 3:hi + 7]]))
                    s = np.arange(lo - 2, hi + 3)
                    att = np.log(bg) - np.log(np.maximum(img[row, lo - 2:hi + 3], 1.0))
                    radii = [c[1] * (1 + a.radius_error * rng.uniform(-1, 1)) for c in cr]
                    got = fit(att, s, radii, lo, hi)
                    mid = 0.5 * (lo + hi)
                    errs = [abs(c - t[0]) for c, t in zip(got, cr)]
                    base = [abs(mid - t[0]) for t in cr]
                    (one if len(cr) == 1 else two).append((np.mean(errs), np.mean(base)))
                    if len(cr) == 2:
                        sep.append(cr[1][0] - cr[0][0])
    one, two, sep = np.array(one), np.array(two), np.array(sep)
    print(f"{a.kind}, radius error ±{a.radius_error:.0%}:")
    print(f"  one vessel:  {len(one)} rows, centre error median {np.median(one[:, 0]):.2f} px "
          f"(run midpoint {np.median(one[:, 1]):.2f} px)")
    print(f"  two vessels: {len(two)} rows, centre error median {np.median(two[:, 0]):.2f} px, "
          f"p90 {np.percentile(two[:, 0], 90):.2f} px (run midpoint {np.median(two[:, 1]):.2f} px)")
    for lo, hi in [(0, 1.5), (1.5, 3), (3, 6), (6, np.inf)]:
        s = (sep >= lo) & (sep < hi)
        if s.any():
            print(f"    centres {lo}-{hi} px apart: {s.sum()} rows, fit {np.median(two[s, 0]):.2f} px, "
                  f"midpoint {np.median(two[s, 1]):.2f} px")


if __name__ == "__main__":
    main()
