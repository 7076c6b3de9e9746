#!/usr/bin/env python3
"""Contrast-to-noise of the vessels of simulated cases: for each view, the vessel contrast on the
mask's skeleton (local background from a ring 3-5 px outside the mask minus the pixel), the pixel
noise (high-pass residual far from vessels) and the background texture (difference of Gaussians
sigma 1 and 4, far from vessels), overall and by local width (twice the distance to the mask's edge).
Run: /work/main/venv/bin/python tools/vessel_cnr.py /tmp/fc/thin_1 /tmp/fc/coronary_1 ...
(case folders made by `vesselnav simulate`). Also prints the best Dice any single threshold of
scikit-image's Frangi (sigmas 0.7-1.5) and Sato (sigmas 1-2) responses reaches on the view (an
upper bound for a thresholded Hessian filter with an oracle threshold).
"""
import sys

import cv2
import numpy as np
from scipy import ndimage as ndi
from skimage.filters import frangi, sato
from skimage.morphology import skeletonize


def report(case, view):
    v = cv2.imread(f"{case}/view_{view}.png", cv2.IMREAD_UNCHANGED).astype(np.float64) / 65535
    m = cv2.imread(f"{case}/mask_{view}.png", 0) > 0
    ring = ndi.binary_dilation(m, iterations=5) & ~ndi.binary_dilation(m, iterations=2)
    bg = ndi.gaussian_filter(v * ring, 3) / np.maximum(ndi.gaussian_filter(ring.astype(float), 3), 1e-9)
    far = ~ndi.binary_dilation(m, iterations=8)
    noise = (v - ndi.uniform_filter(v, 3))[far].std() * np.sqrt(9 / 8)
    tex = (ndi.gaussian_filter(v, 1) - ndi.gaussian_filter(v, 4))[far].std()
    sk = skeletonize(m)
    c = (bg - v)[sk]
    width = ndi.distance_transform_edt(m)[sk] * 2
    print(f"{case} {view}: noise {noise:.2e} texture {tex:.2e} contrast median {np.median(c):.2e} "
          f"p10 {np.percentile(c, 10):.2e}  CNR median {np.median(c) / noise:.2f} "
          f"(vs texture {np.median(c) / tex:.2f}), skeleton px with CNR < 2: {np.mean(c / noise < 2):.0%}")
    inv = v.max() - v
    best = []
    for resp in (frangi(inv, sigmas=[0.7, 1.0, 1.5], black_ridges=False, beta=0.5),
                 sato(inv, sigmas=[1.0, 1.5, 2.0], black_ridges=False)):
        d = [2 * ((resp > t) & m).sum() / ((resp > t).sum() + m.sum())
             for t in np.percentile(resp, np.linspace(90, 99.8, 50))]
        best.append(max(d))
    print(f"   oracle-threshold Dice: Frangi {best[0]:.3f}, Sato {best[1]:.3f}")
    for lo, hi in [(0, 2), (2, 3), (3, 5), (5, 99)]:
        s = (width >= lo) & (width < hi)
        if s.sum() > 10:
            print(f"   width {lo}-{hi} px: {s.sum()} px, CNR median {np.median(c[s]) / noise:.2f}")


if __name__ == "__main__":
    for case in sys.argv[1:]:
        for view in "ab":
            report(case, view)
