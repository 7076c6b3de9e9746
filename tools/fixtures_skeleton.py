#!/usr/bin/env python3
"""Writes core/tests/fixtures/skeleton.txt: 256x256 binary masks (synthetic vessel shapes and real
hand-drawn coronary masks resampled to 256x256) with the skeletons of scikit-image
(`skeletonize`, `thin`) and OpenCV (`ximgproc.thinning`, Zhang-Suen and Guo-Hall), so that
core::skeleton can be checked against them.

Format, one case after another (indices are row-major pixel indices y*256+x, ascending):
    case NAME WIDTH HEIGHT
    mask S0 L0 S1 L1 ...      runs of foreground: gap to the run start (from the end of the last
                              run), run length
    REF D0 D1 ...             one line per reference: first index, then differences to the previous
Run: /work/main/venv/bin/python tools/fixtures_skeleton.py [--data ../shared/data/real]
"""
import argparse
import os

import cv2
import numpy as np
from skimage.io import imread
from skimage.morphology import skeletonize, thin
from skimage.transform import resize

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.normpath(os.path.join(HERE, ".."))
OUT = os.path.join(ROOT, "core", "tests", "fixtures", "skeleton.txt")
SIZE = 256
REAL = ["1", "8", "15", "22", "33"]


def capsule(m, a, b, r):
    yy, xx = np.mgrid[0 : m.shape[0], 0 : m.shape[1]].astype(np.float64)
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = b - a
    t = np.clip(((xx - a[0]) * d[0] + (yy - a[1]) * d[1]) / max(d @ d, 1e-12), 0.0, 1.0)
    qx, qy = a[0] + t * d[0] - xx, a[1] + t * d[1] - yy
    m |= qx * qx + qy * qy <= r * r


def synthetic(rng):
    cases = []
    m = np.zeros((SIZE, SIZE), bool)
    capsule(m, (128, 240), (128, 128), 6)
    capsule(m, (128, 128), (40, 20), 5)
    capsule(m, (128, 128), (220, 30), 4)
    cases.append(("y_shape", m))

    m = np.zeros((SIZE, SIZE), bool)
    capsule(m, (10, 128), (246, 128), 5)
    capsule(m, (128, 10), (128, 246), 5)
    cases.append(("cross", m))

    yy, xx = np.mgrid[0:SIZE, 0:SIZE]
    r2 = (xx - 128.0) ** 2 + (yy - 120.0) ** 2
    cases.append(("ring", (r2 >= 60**2) & (r2 <= 72**2)))
    cases.append(("disk", r2 <= 40**2))

    m = np.zeros((SIZE, SIZE), bool)
    m[100:130, 30:220] = True
    cases.append(("bar", m))

    # A sinuous tree with tapering branches, one of them leaving the image.
    m = np.zeros((SIZE, SIZE), bool)
    t = np.linspace(0.0, 1.0, 60)
    trunk = np.stack([128 + 40 * np.sin(5 * t), 250 - 230 * t], 1)
    for i in range(len(t) - 1):
        capsule(m, trunk[i], trunk[i + 1], 7 - 4 * t[i])
    for k, (i0, ang, ln) in enumerate([(12, 0.6, 110), (25, -0.9, 150), (38, 0.3, 140), (48, -0.4, 70)]):
        p = trunk[i0]
        pts = [p]
        a = ang
        for s in range(30):
            a += rng.normal(0.0, 0.08)
            p = p + (ln / 30) * np.array([np.cos(a) * (1 if k % 2 == 0 else -1), -abs(np.sin(a)) - 0.3])
            pts.append(p)
        for s in range(len(pts) - 1):
            capsule(m, pts[s], pts[s + 1], 4.5 - 3.0 * s / len(pts))
    cases.append(("tree", m))

    m = np.zeros((SIZE, SIZE), bool)
    capsule(m, (-20, 60), (280, 200), 4)
    capsule(m, (128, 132), (128, -20), 3)
    cases.append(("border", m))

    # Blobby noise: thresholded smoothed noise, many components and holes.
    noise = cv2.GaussianBlur(rng.normal(size=(SIZE, SIZE)), (0, 0), 4.0)
    cases.append(("blobs", noise > 0.04))
    return cases


def real(data):
    folder = os.path.join(data, "fercer_coronary_angios40", "Angios_40_training")
    cases = []
    if not os.path.isdir(folder):
        print(f"real masks not found in {folder}: only synthetic cases written")
        return cases
    for n in REAL:
        gt = imread(os.path.join(folder, f"{n}_gt.png"))
        if gt.ndim == 3:
            gt = gt[..., 0]
        small = resize(gt.astype(np.float64) / 255.0, (SIZE, SIZE), order=1, anti_aliasing=False)
        cases.append((f"real_{n}", small > 0.5))
    return cases


def runs(m):
    flat = np.concatenate([[0], m.ravel().astype(np.int8), [0]])
    d = np.diff(flat)
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    out, last = [], 0
    for s, e in zip(starts, ends):
        out += [int(s - last), int(e - s)]
        last = e
    return out


def deltas(mask):
    idx = np.flatnonzero(mask.ravel())
    if len(idx) == 0:
        return []
    return [int(idx[0])] + [int(x) for x in np.diff(idx)]


def references(m):
    u8 = m.astype(np.uint8) * 255
    return [
        ("skimage_skeletonize", skeletonize(m)),
        ("skimage_thin", thin(m)),
        ("cv2_zhangsuen", cv2.ximgproc.thinning(u8, thinningType=cv2.ximgproc.THINNING_ZHANGSUEN) > 0),
        ("cv2_guohall", cv2.ximgproc.thinning(u8, thinningType=cv2.ximgproc.THINNING_GUOHALL) > 0),
    ]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=os.path.join(ROOT, "..", "shared", "data", "real"))
    args = ap.parse_args()
    rng = np.random.default_rng(20261214)
    cases = synthetic(rng) + real(args.data)
    os.makedirs(os.path.dirname(OUT), exist_ok=True)
    with open(OUT, "w") as f:
        f.write("# generated by tools/fixtures_skeleton.py (scikit-image skeletonize/thin, OpenCV ximgproc.thinning)\n")
        for name, m in cases:
            f.write(f"case {name} {SIZE} {SIZE}\n")
            f.write("mask " + " ".join(map(str, runs(m))) + "\n")
            for ref, s in references(m):
                f.write(ref + " " + " ".join(map(str, deltas(s))) + "\n")
    print(f"wrote {len(cases)} cases to {os.path.relpath(OUT, ROOT)} ({os.path.getsize(OUT)} bytes)")


if __name__ == "__main__":
    main()
