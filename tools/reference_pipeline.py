#!/usr/bin/env python3
"""Reference biplane reconstruction with scikit-image, SciPy and OpenCV.

The same steps as VesselNav's `BiplaneReconstructor`, written with the usual Python libraries, so
that speed (and roughly accuracy) can be compared on the same cases:

  midway equalisation -> inversion + dark-channel de-haze (guided filter) -> Frangi vesselness ->
  multi-Otsu threshold + small-object removal -> skeletonize -> shape context on skeleton points ->
  epipolar gating + linear_sum_assignment -> cv2.triangulatePoints -> re-projection filter

Usage:
  venv/bin/python tools/reference_pipeline.py CASE_DIR [CASE_DIR ...] [--repeat N] [--out-dir DIR]

Prints per case the median time of each step (ms) over --repeat runs and the number of 3D points;
with --out-dir writes CASE_NAME.csv in the contract format (branch,index,x_mm,y_mm,z_mm; one branch).
"""
import argparse
import json
import os
import sys
import time

import cv2
import numpy as np
from scipy import ndimage
from scipy.optimize import linear_sum_assignment
from skimage.filters import frangi, threshold_multiotsu
from skimage.morphology import remove_small_objects, skeletonize


def load_calib(path):
    with open(path) as f:
        c = json.load(f)
    cams = []
    for v in c["views"]:
        k = np.array(v["K"], dtype=np.float64)
        r = np.array(v["R"], dtype=np.float64)
        t = np.array(v["t"], dtype=np.float64).reshape(3, 1)
        cams.append((k, r, t, k @ np.hstack([r, t])))
    return cams


def midway(a, b):
    """Midway equalisation of two images: each is mapped through the mean of the inverse CDFs."""
    fa, fb = a.ravel().astype(np.float64), b.ravel().astype(np.float64)
    oa, ob = np.argsort(fa, kind="stable"), np.argsort(fb, kind="stable")
    mid = 0.5 * (fa[oa] + fb[ob])
    ra, rb = np.empty_like(fa), np.empty_like(fb)
    ra[oa] = mid
    rb[ob] = mid
    return ra.reshape(a.shape), rb.reshape(b.shape)


def dehaze(img, patch=7, omega=0.9, t_min=0.1, radius=8, eps=1e-3):
    """Invert (vessels bright), then de-haze J = (I - A)/T + A with a dark-channel estimate."""
    lo, hi = img.min(), img.max()
    inv = 1.0 - (img - lo) / max(hi - lo, 1e-12)
    inv = inv.astype(np.float32)
    dark = ndimage.minimum_filter(inv, size=patch)
    n = max(1, dark.size // 1000)
    idx = np.argpartition(dark.ravel(), -n)[-n:]
    a = float(inv.ravel()[idx].max())
    t = 1.0 - omega * ndimage.minimum_filter(inv / max(a, 1e-6), size=patch)
    t = cv2.ximgproc.guidedFilter(inv, t.astype(np.float32), radius, eps)
    t = np.maximum(t, t_min)
    return np.clip((inv - a) / t + a, 0.0, 1.0)


def segment(j, sigmas=(1.0, 1.5, 2.0, 3.0), min_size=30):
    v = frangi(j, sigmas=sigmas, black_ridges=False)
    v = v / max(v.max(), 1e-12)
    thr = threshold_multiotsu(v, classes=3)
    mask = v > thr[0]
    return remove_small_objects(mask, min_size=min_size)


def shape_context(pts, n_r=5, n_theta=12):
    """Log-polar histograms (paper A): n_r x n_theta bins, distances over the mean distance."""
    d = pts[:, None, :] - pts[None, :, :]
    r = np.hypot(d[..., 0], d[..., 1])
    mean = r[r > 0].mean() if np.any(r > 0) else 1.0
    r = r / mean
    theta = np.mod(np.arctan2(d[..., 1], d[..., 0]), 2 * np.pi)
    edges = np.logspace(np.log10(0.125), np.log10(2.0), n_r + 1)
    rb = np.searchsorted(edges, r) - 1
    tb = np.minimum((theta / (2 * np.pi) * n_theta).astype(int), n_theta - 1)
    valid = (rb >= 0) & (rb < n_r) & (r > 0)
    h = np.zeros((len(pts), n_r * n_theta))
    rows = np.repeat(np.arange(len(pts)), len(pts)).reshape(len(pts), len(pts))
    np.add.at(h, (rows[valid], (rb * n_theta + tb)[valid]), 1.0)
    return h / np.maximum(h.sum(axis=1, keepdims=True), 1.0)


def chi2(ha, hb):
    num = (ha[:, None, :] - hb[None, :, :]) ** 2
    den = ha[:, None, :] + hb[None, :, :]
    return 0.5 * np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0).sum(axis=2)


def fundamental(ca, cb):
    ka, ra, ta, _ = ca
    kb, rb, tb, _ = cb
    r = rb @ ra.T
    t = (tb - r @ ta).ravel()
    tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
    return np.linalg.inv(kb).T @ tx @ r @ np.linalg.inv(ka)


def reconstruct(case, timings):
    cams = load_calib(os.path.join(case, "calib.json"))
    ia = cv2.imread(os.path.join(case, "view_a.png"), cv2.IMREAD_UNCHANGED).astype(np.float64)
    ib = cv2.imread(os.path.join(case, "view_b.png"), cv2.IMREAD_UNCHANGED).astype(np.float64)

    def step(name, f, *args):
        t0 = time.perf_counter()
        out = f(*args)
        timings.setdefault(name, []).append((time.perf_counter() - t0) * 1e3)
        return out

    ea, eb = step("equalise", midway, ia, ib)
    ja = step("enhance", dehaze, ea)
    jb = step("enhance_b", dehaze, eb)
    ma = step("segment", segment, ja)
    mb = step("segment_b", segment, jb)
    sa = step("skeleton", skeletonize, ma)
    sb = step("skeleton_b", skeletonize, mb)

    def match():
        pa = np.argwhere(sa)[:, ::-1].astype(np.float64)  # (u, v)
        pb = np.argwhere(sb)[:, ::-1].astype(np.float64)
        if len(pa) == 0 or len(pb) == 0:
            return pa[:0], pb[:0]
        ha, hb = shape_context(pa), shape_context(pb)
        cost = chi2(ha, hb)
        f = fundamental(cams[0], cams[1])
        lines = (f @ np.hstack([pa, np.ones((len(pa), 1))]).T).T
        lines /= np.hypot(lines[:, 0], lines[:, 1])[:, None]
        dist = np.abs(lines @ np.hstack([pb, np.ones((len(pb), 1))]).T)
        cost = cost + 0.1 * dist
        cost[dist > 2.0] = 1e6
        r, c = linear_sum_assignment(cost)
        keep = cost[r, c] < 1e6
        return pa[r[keep]], pb[c[keep]]

    pa, pb = step("match", match)

    def triangulate():
        if len(pa) == 0:
            return np.zeros((0, 3))
        x = cv2.triangulatePoints(cams[0][3], cams[1][3], pa.T, pb.T)
        x = (x[:3] / x[3]).T
        keep = np.ones(len(x), dtype=bool)
        for cam, p in ((cams[0], pa), (cams[1], pb)):
            h = cam[3] @ np.hstack([x, np.ones((len(x), 1))]).T
            e = np.hypot(h[0] / h[2] - p[:, 0], h[1] / h[2] - p[:, 1])
            keep &= e < 1.5
        return x[keep]

    return step("triangulate", triangulate)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("cases", nargs="+")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--out-dir")
    args = ap.parse_args()
    all_totals = []
    for case in args.cases:
        timings = {}
        pts = None
        totals = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            pts = reconstruct(case, timings)
            totals.append((time.perf_counter() - t0) * 1e3)
        med = {k: float(np.median(v)) for k, v in timings.items()}
        total = float(np.median(totals))
        all_totals.append(total)
        print(json.dumps({"case": case, "points": int(len(pts)), "total_ms": round(total, 2),
                          "stages_ms": {k: round(v, 2) for k, v in med.items()}}))
        if args.out_dir:
            os.makedirs(args.out_dir, exist_ok=True)
            name = os.path.basename(os.path.normpath(case))
            with open(os.path.join(args.out_dir, name + ".csv"), "w") as f:
                f.write("branch,index,x_mm,y_mm,z_mm\n")
                for i, p in enumerate(pts):
                    f.write(f"0,{i},{p[0]:.4f},{p[1]:.4f},{p[2]:.4f}\n")
    print(f"median total over {len(all_totals)} cases: {np.median(all_totals):.1f} ms", file=sys.stderr)


if __name__ == "__main__":
    main()
