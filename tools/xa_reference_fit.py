#!/usr/bin/env python3
"""Registers a 3D reference (centerline VTK or surface STL, any frame) to a calibrated biplane pair.

Finds the rigid transform that puts the reference's projections onto the vessels of BOTH views at
once (2D-3D registration against distance maps of the two vessel masks), from many starting
orientations. A calibration whose views fit each other admits such a transform with small
residuals in both views; one view mirrored, or wrong angles, does not. So running it for both
column orders of a pair tells which orientation holds.

Usage:
  venv/bin/python tools/xa_reference_fit.py --calib CALIB.json --mask-a A.png --mask-b B.png \
      --reference REF.vtk|REF.stl [--centerline OURS.csv] [--json OUT.json] [--overlay PREFIX]

The masks are 8-bit vessel masks of the calibration's frames (`vesselnav segment`). Prints, per
view, the distance (pixels) from the projected reference points to the nearest vessel pixel; with
--centerline, the distance from our reconstruction (world mm) to the registered reference.
"""
import argparse
import json
import struct
import sys

import cv2
import numpy as np
from scipy import ndimage
from scipy.optimize import minimize
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

CAP_PX = 25.0  # distances are capped so that points off the image do not dominate


def read_vtk_points(path):
    """Points of a legacy ASCII VTK file, densified along its line cells (0.5 mm)."""
    toks = open(path).read().split()
    i = toks.index("POINTS")
    n = int(toks[i + 1])
    pts = np.array(toks[i + 3:i + 3 + 3 * n], float).reshape(n, 3)
    key = "LINES" if "LINES" in toks else "CELLS"
    if key not in toks:
        return pts, [pts]
    j = toks.index(key)
    count, size = int(toks[j + 1]), int(toks[j + 2])
    flat = [int(t) for t in toks[j + 3:j + 3 + size]]
    lines, k = [], 0
    for _ in range(count):
        m = flat[k]
        lines.append(pts[flat[k + 1:k + 1 + m]])
        k += 1 + m
    dense = []
    for ln in lines:
        for a, b in zip(ln[:-1], ln[1:]):
            s = max(1, int(np.ceil(np.linalg.norm(b - a) / 0.5)))
            dense.extend(a + (b - a) * t for t in np.arange(s) / s)
        dense.append(ln[-1])
    return np.array(dense), lines


def read_stl_points(path):
    data = open(path, "rb").read()
    if data[:5] == b"solid" and b"facet" in data[:400]:
        v = [list(map(float, l.split()[1:4])) for l in data.decode().splitlines() if l.strip().startswith("vertex")]
        pts = np.array(v)
    else:
        n = struct.unpack("<I", data[80:84])[0]
        tri = np.frombuffer(data[84:84 + 50 * n], dtype=np.dtype([("n", "<3f4"), ("v", "<9f4"), ("a", "<u2")]))
        pts = tri["v"].reshape(-1, 3).astype(float)
    pts = np.unique(np.round(pts, 4), axis=0)
    return pts, [pts]


def read_csv_branches(path):
    rows = np.genfromtxt(path, delimiter=",", names=True)
    return [np.column_stack([rows["x_mm"][rows["branch"] == b], rows["y_mm"][rows["branch"] == b],
                             rows["z_mm"][rows["branch"] == b]]) for b in np.unique(rows["branch"])]


def project(view, pts):
    k, r, t = np.array(view["K"]), np.array(view["R"]), np.array(view["t"])
    x = pts @ r.T + t
    uv = (x @ k.T)
    return uv[:, :2] / uv[:, 2:3], x[:, 2]


def sample(dist, uv):
    h, w = dist.shape
    u = np.clip(uv[:, 0], 0, w - 1)
    v = np.clip(uv[:, 1], 0, h - 1)
    d = ndimage.map_coordinates(dist, [v, u], order=1, mode="nearest")
    outside = (uv[:, 0] < 0) | (uv[:, 1] < 0) | (uv[:, 0] > w - 1) | (uv[:, 1] > h - 1)
    return np.where(outside, CAP_PX, np.minimum(d, CAP_PX))


def transform(p, pts):
    return Rotation.from_rotvec(p[:3]).apply(pts) + p[3:]


def cost(p, pts, views, dists):
    x = transform(p, pts)
    total = 0.0
    for view, dist in zip(views, dists):
        uv, z = project(view, x)
        d = sample(dist, uv)
        total += np.mean(np.where(z > 0, d, CAP_PX) ** 2)
    return total


def start_rotations():
    rots = list(Rotation.create_group("O"))  # the 24 rotations of the cube
    for axis in [(1, 1, 1), (1, 1, -1), (1, -1, 1), (-1, 1, 1)]:
        for ang in (60, -60, 180):
            rots.append(Rotation.from_rotvec(np.radians(ang) * np.array(axis) / np.sqrt(3)))
    return rots


def fit(pts, views, dists):
    c = pts.mean(axis=0)
    sub = pts[:: max(1, len(pts) // 150)]
    best = None
    for rot in start_rotations():
        p0 = np.concatenate([rot.as_rotvec(), -rot.apply(c)])
        for shift in ([0, 0, 0], [0, 0, 40], [0, 0, -40]):
            q0 = p0 + np.array([0, 0, 0, *shift])
            res = minimize(cost, q0, args=(sub, views, dists), method="Powell",
                           options={"maxiter": 4000, "xtol": 1e-3, "ftol": 1e-4})
            if best is None or res.fun < best.fun:
                best = res
    res = minimize(cost, best.x, args=(pts, views, dists), method="Powell",
                   options={"maxiter": 20000, "xtol": 1e-5, "ftol": 1e-7})
    return res


def stats(d):
    d = np.asarray(d)
    return {"points": int(len(d)), "mean": float(d.mean()), "median": float(np.median(d)),
            "p95": float(np.percentile(d, 95)), "max": float(d.max())}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--calib", required=True)
    ap.add_argument("--mask-a", required=True)
    ap.add_argument("--mask-b", required=True)
    ap.add_argument("--reference", required=True)
    ap.add_argument("--centerline")
    ap.add_argument("--json")
    ap.add_argument("--overlay")
    ap.add_argument("--margin", type=int, default=15, help="border left out of the masks (px)")
    a = ap.parse_args()
    calib = json.load(open(a.calib))
    views = calib["views"]
    masks = [cv2.imread(m, cv2.IMREAD_GRAYSCALE) > 127 for m in (a.mask_a, a.mask_b)]
    for m in masks:  # the edge of the field of view segments as a line
        if a.margin > 0:
            m[: a.margin] = m[-a.margin:] = False
            m[:, : a.margin] = m[:, -a.margin:] = False
    dists = [ndimage.distance_transform_edt(~m).astype(np.float64) for m in masks]
    if a.reference.lower().endswith(".stl"):
        pts, lines = read_stl_points(a.reference)
    else:
        pts, lines = read_vtk_points(a.reference)
    res = fit(pts, views, dists)
    x = transform(res.x, pts)
    out = {"cost": float(res.fun), "transform_rotvec": res.x[:3].tolist(), "transform_t": res.x[3:].tolist()}
    for name, view, dist in zip("AB", views, dists):
        uv, _ = project(view, x)
        out[f"reprojection_{name}_px"] = stats(sample(dist, uv))
    if a.centerline:
        ours = np.vstack(read_csv_branches(a.centerline))
        tree = cKDTree(x)
        d, _ = tree.query(ours)
        out["centerline_to_reference_mm"] = stats(d)
        d2, _ = cKDTree(ours).query(x)
        out["reference_to_centerline_mm"] = stats(d2)
    if a.overlay:
        for name, view, m in zip("ab", views, masks):
            img = np.dstack([m.astype(np.uint8) * 90] * 3)
            uv, _ = project(view, x)
            for u, v in np.round(uv).astype(int):
                if 0 <= u < img.shape[1] and 0 <= v < img.shape[0]:
                    img[v, u] = (0, 0, 255)
            if a.centerline:
                for u, v in np.round(project(view, ours)[0]).astype(int):
                    if 0 <= u < img.shape[1] and 0 <= v < img.shape[0]:
                        img[v, u] = (0, 255, 0)
            cv2.imwrite(f"{a.overlay}_{name}.png", img)
    text = json.dumps(out, indent=1)
    print(text)
    if a.json:
        open(a.json, "w").write(text)


if __name__ == "__main__":
    sys.exit(main())
