#!/usr/bin/env python3
"""Writes core/tests/fixtures/chain2d.txt: reference results of scikit-image and OpenCV for the 2D
chain (multi-level Otsu thresholds, Frangi vesselness, guided filter) on small crops of real
coronary angiograms and of simulated views, so that core's threshold, vesselness and guided
modules can be checked against them.

Format, one record after another (floats with 7 significant digits; pixels row-major):
    image NAME W H                     then a line of W*H pixels in [0, 1], vessels bright
    otsu NAME CLASSES                  then a line of CLASSES-1 thresholds of image NAME
    frangi NAME SIGMA                  then a line of W*H responses of image NAME at one scale
                                       (skimage.filters.frangi, black_ridges=False, beta 0.5).
                                       One scale per record: scikit-image fixes gamma from the
                                       first scale and does not normalise the Hessian by sigma^2,
                                       so its multiscale maximum is not Frangi's; each scale is.
    guided NAME R EPS                  guide: image NAME; then a line of the input, a line of the
                                       output of cv2.ximgproc.guidedFilter
Run: /work/main/venv/bin/python tools/fixtures_chain2d.py [--data ../shared/data/real] [--sim DIR]
(DIR: a case folder written by `vesselnav simulate`, e.g. --kind coronary --seed 1).
"""
import argparse
import os

import cv2
import numpy as np
from skimage.filters import frangi, threshold_multiotsu
from skimage.io import imread
from skimage.transform import resize

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.normpath(os.path.join(HERE, ".."))
OUT = os.path.join(ROOT, "core", "tests", "fixtures", "chain2d.txt")
ANGIOS = "fercer_coronary_angios40/Angios_40_training"
CROP = 64


def fmt(a):
    return " ".join("%.7g" % float(v) for v in np.asarray(a, np.float32).ravel())


def crops(data, sim):
    """(name, float32 crop in [0,1], vessels dark) of real and simulated views."""
    out = []
    for n, (y, x) in [("1", (70, 60)), ("22", (110, 150))]:
        p = os.path.join(data, ANGIOS, f"{n}.png")
        if not os.path.exists(p):
            continue
        img = imread(p).astype(np.float32) / 255.0
        img = resize(img, (256, 256), order=1, anti_aliasing=True).astype(np.float32)
        out.append((f"real{n}", img[y : y + CROP, x : x + CROP].copy()))
    if sim and os.path.exists(os.path.join(sim, "view_a.png")):
        img = imread(os.path.join(sim, "view_a.png")).astype(np.float32) / 65535.0
        m = imread(os.path.join(sim, "mask_a.png")) > 0
        ys, xs = np.nonzero(m)
        cy, cx = int(np.median(ys)), int(np.median(xs))
        y0 = int(np.clip(cy - CROP // 2, 0, img.shape[0] - CROP))
        x0 = int(np.clip(cx - CROP // 2, 0, img.shape[1] - CROP))
        out.append(("sim", img[y0 : y0 + CROP, x0 : x0 + CROP].copy()))
    # A synthetic crop so the fixture exists without data: two dark tubes on a ramp with noise.
    rng = np.random.default_rng(7)
    yy, xx = np.mgrid[0:CROP, 0:CROP].astype(np.float32)
    img = 0.6 + 0.2 * xx / CROP
    img -= 0.3 * np.exp(-((xx - 0.5 * yy - 14) ** 2) / (2 * 1.5**2))
    img -= 0.2 * np.exp(-((yy - 30) ** 2) / (2 * 2.5**2))
    img += rng.normal(0, 0.01, img.shape)
    out.append(("synthetic", np.clip(img, 0, 1).astype(np.float32)))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=os.path.join(ROOT, "..", "shared", "data", "real"))
    ap.add_argument("--sim", default=None)
    args = ap.parse_args()
    lines = []
    for name, img in crops(args.data, args.sim):
        h, w = img.shape
        bright = (1.0 - img).astype(np.float32)
        lines += [f"image {name} {w} {h}", fmt(bright)]
        for classes in (2, 3, 4):
            t = threshold_multiotsu(bright, classes=classes, nbins=256)
            lines += [f"otsu {name} {classes}", fmt(t)]
        # Scales as the core derives them: sigma = width / (2 sqrt 3), geometric.
        sigmas = [1.0, 3.0**0.5, 3.0]
        for s in sigmas:
            v = frangi(bright, sigmas=[s], black_ridges=False, beta=0.5, gamma=None, mode="reflect")
            lines += [f"frangi {name} {s!r}", fmt(v)]
        guide = bright  # the "image" line
        src = np.clip(1.0 - 0.9 * cv2.erode(bright, np.ones((5, 5), np.uint8)), 0, 1).astype(np.float32)
        for r, eps in ((4, 1e-2),):
            q = cv2.ximgproc.guidedFilter(guide, src, r, eps)
            lines += [f"guided {name} {r} {eps!r}", fmt(src), fmt(q)]
    os.makedirs(os.path.dirname(OUT), exist_ok=True)
    with open(OUT, "w") as f:
        f.write("\n".join(lines) + "\n")
    print(f"wrote {OUT}: {sum(1 for l in lines if l[:1].isalpha())} cases")


if __name__ == "__main__":
    main()
