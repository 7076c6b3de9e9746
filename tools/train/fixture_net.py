"""Reference output of the bundled model through Python's onnxruntime, for the Rust segmenter's
test (drivers/src/net_segment_tests.rs): the vessel probability of the test's synthetic 64x64
view (a bright vertical vessel on a noisy dark background, same generator), quantised to 8-bit
steps as the segmenter does.

  venv/bin/python tools/train/fixture_net.py   # writes drivers/tests/fixtures/net_reference.json
"""

import json
import os

import numpy as np
import onnxruntime as ort

ROOT = os.path.join(os.path.dirname(__file__), "..", "..")
W = H = 64


def vessel_view():
    img = np.zeros((H, W), np.float32)
    state = np.uint32(12345)
    for y in range(H):
        for x in range(W):
            state = np.uint32((int(state) * 1664525 + 1013904223) & 0xFFFFFFFF)
            noise = np.float32(int(state) >> 8) / np.float32(1 << 24) * np.float32(0.04)
            d = abs(np.float32(x) - np.float32(31.5))
            v = np.float32(0.8) if d < 2.0 else np.float32(0.05)
            img[y, x] = v + noise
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
    idx = [(y, x) for y in (5, 20, 32, 47, 60) for x in (3, 29, 30, 31, 32, 33, 34, 50)]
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
