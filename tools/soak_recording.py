#!/usr/bin/env python3
"""Makes a long recording for the replay soak from a short one, without copying any frame.

    tools/soak_recording.py SRC_RECORDING DST_RECORDING --frames 100000

DST/recording.json lists FRAMES pairs that cycle through SRC's frames in order (0, 1, .., n-1, 0,
..), with sequence ids and timestamps that keep increasing at SRC's frame period; DST/frames is a
symbolic link to SRC/frames. Masks are left out (the replay does not read them). Standard library
only.
"""

import argparse
import json
import os
import sys


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("src", help="recording folder to cycle through")
    ap.add_argument("dst", help="output recording folder (created)")
    ap.add_argument("--frames", type=int, required=True, help="pairs in the output")
    args = ap.parse_args()
    with open(os.path.join(args.src, "recording.json")) as f:
        m = json.load(f)
    src = m["frames"]
    n = len(src)
    if n < 2:
        print("soak_recording: the source needs at least two frames", file=sys.stderr)
        return 1
    period = src[1]["a"]["timestamp_us"] - src[0]["a"]["timestamp_us"]
    span = src[-1]["a"]["timestamp_us"] - src[0]["a"]["timestamp_us"] + period
    frames = []
    for k in range(args.frames):
        lap, i = divmod(k, n)
        entry = {}
        for plane in ("a", "b"):
            p = src[i][plane]
            entry[plane] = {
                "seq": k + 1,
                "timestamp_us": p["timestamp_us"] + lap * span,
                "file": p["file"],
            }
        frames.append(entry)
    m["frames"] = frames
    os.makedirs(args.dst, exist_ok=True)
    link = os.path.join(args.dst, "frames")
    if not os.path.lexists(link):
        os.symlink(os.path.abspath(os.path.join(args.src, "frames")), link)
    with open(os.path.join(args.dst, "recording.json"), "w") as f:
        json.dump(m, f)
    print(f"{args.frames} pairs cycling through {n} -> {args.dst}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
