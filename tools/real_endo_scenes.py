"""Scene folders from the real endoscopic frames, for `vesselnav endo-cues` / `endo-pulse`.

Usage: venv/bin/python tools/real_endo_scenes.py OUT_DIR

Writes (outside the repository; the data stays in ../shared/data/real/):
  OUT_DIR/kidney_ghattab/   the porcine kidney frame (right panel of figures/input.png) at
                            480x270, seeds marked by hand on the kidney (below the labelled
                            boundary) and on background (above it, and the tools); no tumour.
  OUT_DIR/endovis_clip/     the 2 s EndoVis 2017 clip (20 frames, 10 fps) at 480x270.
Intrinsics are nominal (the sources give none): fx = fy = 500 px, principal point at the centre.
Then prints, for the kidney frame, a side mask from the boundary label (kidney below the line,
as marked) so that P_k can be compared with it: `--check P_K.png`.
"""
import glob
import json
import os
import sys

import cv2
import numpy as np

REAL = "../shared/data/real"
W, H = 480, 270


def intrinsics(fps):
    return {"width": W, "height": H, "fps": fps, "fx": 500.0, "fy": 500.0,
            "cx": (W - 1) / 2, "cy": (H - 1) / 2}


def kidney_panel():
    im = cv2.imread(os.path.join(REAL, "kidney_boundary_ghattab/figures/input.png"))
    return im[:, 2560:3840, :3]


def kidney_side():
    """Pixels below the labelled boundary (per column), at 480x270; None where no line."""
    lab = cv2.imread(os.path.join(REAL, "kidney_boundary_ghattab/labels/kidney_dataset_1/"
                                        "ground_truth/frame100.png"), 0)
    crop = lab[28:28 + 1024, 320:320 + 1280] > 0
    small = cv2.resize(crop.astype(np.uint8), (W, H), interpolation=cv2.INTER_AREA) > 0
    below = np.zeros((H, W), bool)
    has = np.zeros(W, bool)
    for x in range(W):
        ys = np.nonzero(small[:, x])[0]
        if len(ys):
            below[ys.max() + 1:, x] = True
            has[x] = True
    return below, has


def main(out):
    kd = os.path.join(out, "kidney_ghattab")
    os.makedirs(os.path.join(kd, "frames"), exist_ok=True)
    cv2.imwrite(os.path.join(kd, "frames/000000.png"), cv2.resize(kidney_panel(), (W, H),
                                                                   interpolation=cv2.INTER_AREA))
    json.dump(intrinsics(30.0), open(os.path.join(kd, "intrinsics.json"), "w"))
    # Hand-marked on a 640x512 preview of the panel (x * 0.75, y * 0.527 at 480x270).
    marks = [("kidney", 450, 420), ("kidney", 560, 330), ("kidney", 420, 470),
             ("background", 100, 100), ("background", 300, 90), ("background", 200, 150),
             ("background", 570, 110), ("background", 90, 420)]
    seeds = [{"label": l, "frame": 0, "x": min(int(x * 0.75) - 10, W - 20),
              "y": min(int(y * 0.527) - 10, H - 20), "w": 20, "h": 20} for l, x, y in marks]
    json.dump(seeds, open(os.path.join(kd, "seeds.json"), "w"), indent=1)

    ed = os.path.join(out, "endovis_clip")
    os.makedirs(os.path.join(ed, "frames"), exist_ok=True)
    src = sorted(glob.glob(os.path.join(REAL, "endovis2017_iot_devcloud/derived/"
                                              "short_source_frames_960x540/*.jpg")))
    for i, p in enumerate(src):
        cv2.imwrite(os.path.join(ed, f"frames/{i:06d}.png"),
                    cv2.resize(cv2.imread(p), (W, H), interpolation=cv2.INTER_AREA))
    json.dump(intrinsics(10.0), open(os.path.join(ed, "intrinsics.json"), "w"))
    print(f"{kd}: 1 frame, {len(seeds)} seeds; {ed}: {len(src)} frames at 10 fps")


def check(pk_path):
    pk = cv2.imread(pk_path, 0) / 255.0
    below, has = kidney_side()
    cols = np.broadcast_to(has, below.shape)
    for name, m in [("below the boundary (kidney)", below & cols), ("above it", ~below & cols)]:
        print(f"P_k {name}: mean {pk[m].mean():.3f}, P_k > 0.5 on {100 * (pk[m] > 0.5).mean():.1f}%")


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--check":
        check(sys.argv[2])
    else:
        main(sys.argv[1])
