#!/usr/bin/env python3
"""Epipolar consistency of a calibrated biplane pair, from its two vessel masks.

Every plane through both X-ray sources (an epipolar plane) that meets a vessel in 3D meets it in
both views. So, for a calibration whose views fit each other, the set of epipolar planes that
cross the vessel mask of view A is the set that crosses the mask of view B. This script bins the
planes by their angle about the baseline, marks the bins each mask occupies and prints the
Jaccard index of the two sets (1 = consistent). A mirrored view or wrong angles lower it.
A margin along the image border is left out (--margin, default 15 px): the edge of the field of
view segments as a long line that would cross every plane.

Usage:
  venv/bin/python tools/xa_epipolar_consistency.py --calib CALIB.json --mask-a A.png --mask-b B.png
"""
import argparse
import json

import cv2
import numpy as np
from scipy.ndimage import gaussian_filter1d

BINS = 3000  # over the angular range both masks span
SMOOTH_BINS = 3.0


def centre(view):
    return -np.array(view["R"]).T @ np.array(view["t"])


def plane_angles(view, mask, c_a, e1, e2, baseline):
    k, r = np.array(view["K"]), np.array(view["R"])
    v, u = np.nonzero(mask)
    rays = (np.linalg.inv(k) @ np.vstack([u, v, np.ones_like(u)])).T @ r
    n = np.cross(rays, baseline)
    return np.mod(np.arctan2(n @ e2, n @ e1), np.pi)


def consistency(views, masks):
    c = [centre(v) for v in views]
    b = (c[1] - c[0]) / np.linalg.norm(c[1] - c[0])
    e1 = np.cross(b, [0.0, 0.0, 1.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(b, e1)
    th = [plane_angles(v, m, c[0], e1, e2, b) for v, m in zip(views, masks)]
    lo = min(np.percentile(x, 0.5) for x in th) - 0.02
    hi = max(np.percentile(x, 99.5) for x in th) + 0.02
    occ = [gaussian_filter1d(np.histogram(x, bins=BINS, range=(lo, hi))[0].astype(float), SMOOTH_BINS) > 0.5
           for x in th]
    return float((occ[0] & occ[1]).sum() / (occ[0] | occ[1]).sum())


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--calib", required=True)
    ap.add_argument("--mask-a", required=True)
    ap.add_argument("--mask-b", required=True)
    ap.add_argument("--margin", type=int, default=15)
    a = ap.parse_args()
    views = json.load(open(a.calib))["views"]
    masks = [cv2.imread(p, cv2.IMREAD_GRAYSCALE) > 127 for p in (a.mask_a, a.mask_b)]
    if a.margin > 0:
        for m in masks:
            m[: a.margin] = False
            m[-a.margin:] = False
            m[:, : a.margin] = False
            m[:, -a.margin:] = False
    print(json.dumps({"epipolar_jaccard": round(consistency(views, masks), 4)}))


if __name__ == "__main__":
    main()
