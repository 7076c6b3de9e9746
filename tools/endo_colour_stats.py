"""Colour statistics of endoscopic tissue: real frames against simulated scenes.

Usage: venv/bin/python tools/endo_colour_stats.py [SCENE_DIR ...]

Real frames are read from ../shared/data/real/ (skipped when absent). Tissue pixels are those
that are neither instrument (the EndoVis masks; low saturation on the kidney frame), nor
black border, nor specular (V > 235). For a simulated scene, the last frame's pixels are
grouped by labels_gt.png (kidney, tumour, background incl. fat) and the tool is left out
through visibility_gt.png. Prints mean and standard deviation of R, G, B (8-bit), of the
normalised r = R/(R+G+B), g, and of Cb, Cr (BT.601 full range).
"""
import glob
import os
import sys

import cv2
import numpy as np

REAL = "../shared/data/real"


def stats(name, rgb):
    rgb = rgb.reshape(-1, 3).astype(np.float64)
    if len(rgb) == 0:
        return
    s = rgb.sum(1, keepdims=True).clip(1, None)
    n = rgb / s
    r, g, b = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    cb = 128 - 0.168736 * r - 0.331264 * g + 0.5 * b
    cr = 128 + 0.5 * r - 0.418688 * g - 0.081312 * b
    m, sd = rgb.mean(0), rgb.std(0)
    print(
        f"{name:34s} n={len(rgb):7d}  RGB mean {m[0]:5.1f} {m[1]:5.1f} {m[2]:5.1f}"
        f"  sd {sd[0]:4.1f} {sd[1]:4.1f} {sd[2]:4.1f}"
        f"  r {n[:, 0].mean():.3f} g {n[:, 1].mean():.3f}"
        f"  Cb {cb.mean():5.1f} Cr {cr.mean():5.1f}"
    )


def tissue_mask(rgb, extra_out=None):
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    m = (hsv[..., 2] > 30) & (hsv[..., 2] < 235) & (hsv[..., 1] > 60)
    if extra_out is not None:
        m &= ~extra_out
    return m


def real():
    kid = os.path.join(REAL, "kidney_boundary_ghattab/figures/input.png")
    if os.path.exists(kid):
        im = cv2.cvtColor(cv2.imread(kid), cv2.COLOR_BGR2RGB)[:, 2560:]
        stats("real ghattab kidney frame", im[tissue_mask(im)])
    else:
        print("skipped: kidney_boundary_ghattab absent")
    d = os.path.join(REAL, "endovis2017_iot_devcloud/python/surgery-segmentation-python/data")
    if os.path.exists(d):
        im = cv2.cvtColor(cv2.imread(os.path.join(d, "frame.png")), cv2.COLOR_BGR2RGB)
        tools = (cv2.imread(os.path.join(d, "left_frame.png"), 0) > 0) | (
            cv2.imread(os.path.join(d, "right_frame.png"), 0) > 0
        )
        stats("real endovis2017 frame", im[tissue_mask(im, tools)])
    else:
        print("skipped: endovis2017_iot_devcloud absent")


def simulated(scene):
    frames = sorted(glob.glob(os.path.join(scene, "frames", "*.png")))
    im = cv2.cvtColor(cv2.imread(frames[-1]), cv2.COLOR_BGR2RGB)
    lab = cv2.imread(os.path.join(scene, "labels_gt.png"), 0)
    vis = cv2.imread(os.path.join(scene, "visibility_gt.png"), 0)
    surf = cv2.imread(os.path.join(scene, "surface_gt.png"), 0)
    spec = cv2.cvtColor(im, cv2.COLOR_RGB2HSV)[..., 2] >= 235
    tool = surf == 6
    base = ~tool & ~spec
    stats(f"sim {os.path.basename(scene)} all tissue", im[base & (im.sum(2) > 90)])
    stats(f"sim {os.path.basename(scene)} kidney", im[base & (lab == 1) & (vis > 0)])
    stats(f"sim {os.path.basename(scene)} tumour", im[base & (lab == 2) & (vis > 0)])
    stats(f"sim {os.path.basename(scene)} fat", im[base & (surf == 5)])
    stats(f"sim {os.path.basename(scene)} other background", im[base & (surf == 0)])


if __name__ == "__main__":
    real()
    for s in sys.argv[1:]:
        simulated(s)
