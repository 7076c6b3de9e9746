"""Reference output of the bundled model through Python's onnxruntime, for the Rust segmenter's
test (drivers/src/net_segment_tests.rs): the vessel probability of the test's synthetic 256x256
view (a bright curved vessel 5 px wide with a cylinder's profile on a noisy dark background, the
same generator in float32), quantised to 8-bit steps as the segmenter does.

  venv/bin/python tools/train/fixture_net.py   # writes drivers/tests/fixtures/net_reference.json
"""

import json
import os

import numpy as np
import onnxruntime as ort

ROOT = os.path.join(os.path.dirname(__file__), "..", "..")
W = H = 256


def centre(y):
    t = np.float32(y) - np.float32(128)
    return np.float32(128) + np.float32(0.002) * (t * t)


def vessel_view():
    img = np.zeros((H, W), np.float32)
    state = np.uint32(12345)
    for y in range(H):
        c = centre(y)
        for x in range(W):
            state = np.uint32((int(state) * 1664525 + 1013904223) & 0xFFFFFFFF)
            noise = np.float32(int(state) >> 8) / np.float32(1 << 24) * np.float32(0.04)
            d = abs(np.float32(x) - c)
            if d < np.float32(2.5):
                prof = np.sqrt(np.float32(6.25) - d * d) / np.float32(2.5)
            else:
                prof = np.float32(0)
            img[y, x] = np.float32(0.05) + np.float32(0.6) * prof + noise
    return img


def main():
    x = vessel_view()
    q = np.floor(np.clip(x, 0, 1) * np.float32(255) + np.float32(0.5)) / np.float32(255)
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    s = ort.InferenceSession(os.path.join(ROOT, "models", "lightweight.onnx"), so,
                             providers=["CPUExecutionProvider"])
    z = s.run(None, {"input": q.astype(np.float32)[None, None]})[0][0, 0]
    p = 1.0 / (1.0 + np.exp(-z.astype(np.float64)))
    # Rows along the vessel; columns across it (its centre +-6 px) and one far off it.
    idx = []
    for y in (5, 40, 128, 200, 250):
        c = int(np.floor(centre(y) + np.float32(0.5)))
        idx += [(y, x) for x in (20, c - 6, c - 2, c - 1, c, c + 1, c + 2, c + 6)]
    out = {
        "onnxruntime": ort.__version__,
        "mean_probability": float(p.mean()),
        "samples": [[y, x, float(p[y, x])] for y, x in idx],
    }
    path = os.path.join(ROOT, "drivers", "tests", "fixtures", "net_reference.json")
    with open(path, "w") as f:
        json.dump(out, f, indent=1)
    print(f"wrote {path}: mean probability {out['mean_probability']:.6f}")


if __name__ == "__main__":
    main()
