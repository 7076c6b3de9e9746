#!/usr/bin/env python3
"""Times scikit-image `skeletonize` / `thin` and OpenCV `ximgproc.thinning` on the 256x256 masks
of core/tests/fixtures/skeleton.txt (the masks `cargo bench -p vesselnav-core --bench skeleton`
times), so the two can be compared. Median of repeated runs, one thread.
Run: /work/main/venv/bin/python tools/bench_skeleton_reference.py
"""
import os
import time

import cv2
import numpy as np
from skimage.morphology import skeletonize, thin

HERE = os.path.dirname(os.path.abspath(__file__))
FIXTURE = os.path.join(HERE, "..", "core", "tests", "fixtures", "skeleton.txt")
CASES = ["tree", "real_1", "real_8", "real_15", "real_22", "real_33"]


def masks():
    out, name = {}, None
    for line in open(FIXTURE):
        tok = line.split()
        if not tok:
            continue
        if tok[0] == "case":
            name, w, h = tok[1], int(tok[2]), int(tok[3])
        elif tok[0] == "mask" and name in CASES:
            m = np.zeros(w * h, bool)
            v = list(map(int, tok[1:]))
            pos = 0
            for gap, run in zip(v[0::2], v[1::2]):
                pos += gap
                m[pos : pos + run] = True
                pos += run
            out[name] = m.reshape(h, w)
    return out


def median_ms(f, reps=50):
    f()
    t = []
    for _ in range(reps):
        t0 = time.perf_counter()
        f()
        t.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(t))


def main():
    cv2.setNumThreads(1)
    print(f"{'mask':<10} {'skimage.skeletonize':>20} {'skimage.thin':>13} {'cv2 zhang-suen':>15} {'cv2 guo-hall':>13}  (ms, median)")
    for name, m in masks().items():
        u8 = m.astype(np.uint8) * 255
        zs = cv2.ximgproc.THINNING_ZHANGSUEN
        gh = cv2.ximgproc.THINNING_GUOHALL
        row = [
            median_ms(lambda: skeletonize(m)),
            median_ms(lambda: thin(m)),
            median_ms(lambda: cv2.ximgproc.thinning(u8, thinningType=zs)),
            median_ms(lambda: cv2.ximgproc.thinning(u8, thinningType=gh)),
        ]
        print(f"{name:<10} {row[0]:>20.3f} {row[1]:>13.3f} {row[2]:>15.3f} {row[3]:>13.3f}")


if __name__ == "__main__":
    main()
