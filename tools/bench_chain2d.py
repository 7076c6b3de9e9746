#!/usr/bin/env python3
"""Times the scikit-image / OpenCV / NumPy equivalents of the per-view 2D chain on the synthetic
256x256 view of core/benches/chain2d.rs (same formula), one thread, to compare with
`cargo bench -p vesselnav-core --bench chain2d`.

Steps: midway equalisation of two views (NumPy: cumulative histograms, averaged quantile
functions), enhancement (SciPy minimum filter for the dark channel, cv2.ximgproc.guidedFilter for
the transmission), Frangi at the core's 4 scales (skimage.filters.frangi), 3-class
threshold_multiotsu, apply_hysteresis_threshold + remove_small_objects, and the whole chain.
Run: OMP_NUM_THREADS=1 /work/main/venv/bin/python tools/bench_chain2d.py
"""
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
import cv2  # noqa: E402
import numpy as np  # noqa: E402
from scipy import ndimage as ndi  # noqa: E402
from skimage.filters import apply_hysteresis_threshold, frangi, threshold_multiotsu  # noqa: E402
from skimage.morphology import remove_small_objects  # noqa: E402

cv2.setNumThreads(1)
N = 256
SIGMAS = [w / (2 * 3**0.5) for w in np.geomspace(2.5, 12.0, 4)]


def view(shift):
    y, x = np.mgrid[0:N, 0:N].astype(np.float32)
    v = 0.55 + 0.25 * x / N + 0.1 * y / N + shift
    c = 128.0 + 40.0 * np.sin(y / 40.0)
    d0 = np.abs(x - c)
    d1 = np.abs(y - 0.5 * x - 20.0) / 1.118
    d2 = np.abs(y + 0.7 * x - 300.0) / 1.221
    v -= 0.25 * np.exp(-d0 * d0 / (2 * 9.0))
    v -= 0.18 * np.exp(-d1 * d1 / (2 * 1.8 * 1.8))
    v -= 0.15 * np.exp(-d2 * d2 / (2 * 1.2 * 1.2))
    i = (y * N + x).astype(np.uint64)
    h = (i * np.uint64(2654435761)) % np.uint64(2**32)
    v += 0.04 * (h.astype(np.float32) / np.float32(2**32 - 1) - 0.5)
    return (np.clip(v, 0, 1) * 65535).astype(np.uint16)


def midway(a, b):
    """Histogram-based, as the core: 4096 bins, 1024 quantiles, a lookup table per view."""
    qs = (np.arange(1024) + 0.5) / 1024
    centres = (np.arange(4096) + 0.5) / 4096
    hists = [np.bincount((img >> 4).ravel(), minlength=4096) for img in (a, b)]
    cdfs = [np.cumsum(h) / h.sum() for h in hists]
    quant = [np.interp(qs, c, centres) for c in cdfs]
    mid = 0.5 * (quant[0] + quant[1])
    out = []
    for img, h, c in zip((a, b), hists, cdfs):
        lut = np.interp(c - 0.5 * h / h.sum(), qs, mid).astype(np.float32)
        out.append(lut[img >> 4])
    return out


def enhance(i):
    inv = (1.0 - i).astype(np.float32)
    dark = ndi.minimum_filter(inv, size=15, mode="reflect")
    k = max(1, int(np.ceil(dark.size * 0.001)))
    idx = np.argpartition(dark.ravel(), -k)[-k:]
    a = float(inv.ravel()[idx].mean())
    t = 1.0 - 0.95 * np.minimum(dark / a, 1.0)
    t = cv2.ximgproc.guidedFilter(inv, t.astype(np.float32), 8, 1e-3)
    t = np.clip(t, 0.1, 1.0)
    return np.clip((inv - a) / t + a, 0, 1).astype(np.float32)


def vesselness(e):
    return frangi(e, sigmas=SIGMAS, black_ridges=False, beta=0.5, mode="reflect")


def threshold(v):
    t = threshold_multiotsu(v, classes=3)
    m = apply_hysteresis_threshold(v, t[0], t[1])
    return remove_small_objects(m, max_size=39)


def timeit(name, f, *args, reps=20):
    f(*args)
    best = []
    for _ in range(reps):
        t0 = time.perf_counter()
        f(*args)
        best.append(time.perf_counter() - t0)
    med = float(np.median(best)) * 1e3
    print(f"{name:<34} median {med:8.3f} ms")
    return med


def main():
    a, b = view(0.0), view(0.05)
    ea, _ = midway(a, b)
    en = enhance(ea)
    v = vesselness(en)
    timeit("midway_pair (two views)", midway, a, b)
    timeit("guided_filter r8", cv2.ximgproc.guidedFilter, ea, ea, 8, 1e-3)
    timeit("enhance", enhance, ea)
    timeit("frangi 4 scales", vesselness, en)
    timeit("multi_otsu 3 classes", threshold_multiotsu, v, 3)
    timeit("hysteresis + remove_small", lambda x: remove_small_objects(apply_hysteresis_threshold(x, 0.1, 0.3), max_size=39), v)
    timeit("segment (vesselness segmenter)", lambda x: threshold(vesselness(x)), en)
    timeit("whole chain per view", lambda x, y: threshold(vesselness(enhance(midway(x, y)[0]))), a, a, reps=10)


if __name__ == "__main__":
    main()
