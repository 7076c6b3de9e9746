#!/usr/bin/env python3
"""Where a reconstruction's error and missed coverage are, from `vesselnav eval-recon --out`.

Reads the centerlines `eval-recon --out OUT` wrote (OUT/CASE/centerline.csv, and
OUT/CASE_true_masks/centerline.csv with --gt-masks) and the case folders' truth, and prints per
kind, pooled over the points of all cases:

  * the distance of the reconstructed points to the true centerline, in bands: each band's share
    of the points and its part of the mean (wrong pairs of paths show up as the points > 2 mm);
  * what the coverage misses: the true points visible in both views with no reconstructed point
    within 1 mm, split into whole branches missed, the last or first 3 mm of a branch, stretches
    reconstructed 1-3 mm off, and stretches with nothing within 3 mm;
  * per reconstructed branch, how well simple cues rank the wrong branches (mean error > 2 mm)
    above the right ones (area under the ROC curve): the pair's cost and round (from the
    `eval-recon --verbose` log, when --log is given), each end's distance to another branch,
    the number of points;
  * with --ply DIR (files DIR/CASE.ply from `vesselnav reconstruct --out DIR/CASE.ply`), the mean
    error by band of the points' matching confidence.

These are the tables of docs/tuning.md. Usage:
  vesselnav eval-recon CASES --verbose --out OUT > OUT/log.txt
  venv/bin/python tools/recon_breakdown.py CASES OUT [--true-masks] [--log OUT/log.txt] [--ply DIR]
"""
import argparse
import glob
import os
import re
import sys

import numpy as np
from scipy.spatial import cKDTree

DIST_BANDS = [(0, 0.3), (0.3, 0.6), (0.6, 1), (1, 2), (2, 5), (5, 10), (10, np.inf)]
KINDS = ["coronary", "phantom", "thin"]


def read_csv(path, cols):
    d = np.genfromtxt(path, delimiter=",", names=True, ndmin=1)
    if d.size == 0:
        return np.zeros((0, len(cols)))
    return np.stack([np.atleast_1d(d[c]) for c in cols], 1)


def recon_dirs(out, kind, true_masks):
    for d in sorted(glob.glob(os.path.join(out, f"{kind}_*"))):
        if d.endswith("_true_masks") != true_masks:
            continue
        name = os.path.basename(d).removesuffix("_true_masks")
        if os.path.exists(os.path.join(d, "centerline.csv")):
            yield name, d


def auc(score, bad):
    """P(a wrong branch scores above a right one), ties counted half."""
    sb, sg = score[bad], score[~bad]
    if len(sb) == 0 or len(sg) == 0:
        return float("nan")
    gt = (sb[:, None] > sg[None, :]).sum() + 0.5 * (sb[:, None] == sg[None, :]).sum()
    return gt / (len(sb) * len(sg))


def pair_log(path, true_masks):
    """Per case, its branches' (round, cost) in order, from an `eval-recon --verbose` log."""
    cases, buf = {}, []
    for line in open(path):
        m = re.match(r"\s+A\d+-B\d+r? round (\d+) cost (-?[\d.]+): \d+ pts", line)
        if m:
            buf.append((int(m.group(1)), float(m.group(2))))
            continue
        m = re.match(r"(\w+_\d+)( \(true masks\))?: \w+ (mean|FAILED)", line)
        if m:
            if bool(m.group(2)) == true_masks:
                cases[m.group(1)] = buf
            buf = []
    return cases


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("cases", help="folder of the simulated case folders")
    ap.add_argument("out", help="the --out folder of vesselnav eval-recon")
    ap.add_argument("--true-masks", action="store_true", help="the *_true_masks reconstructions")
    ap.add_argument("--log", help="the eval-recon --verbose output, for the pairs' cost and round")
    ap.add_argument("--ply", help="folder of CASE.ply from vesselnav reconstruct (confidence)")
    a = ap.parse_args()
    pairs = pair_log(a.log, a.true_masks) if a.log else {}
    for kind in KINDS:
        dists, misses, branches, conf = [], {}, [], []
        visible_total = 0
        for name, d in recon_dirs(a.out, kind, a.true_masks):
            case = os.path.join(a.cases, name)
            gt = read_csv(os.path.join(case, "gt_centerline.csv"), ["branch", "x_mm", "y_mm", "z_mm"])
            va = read_csv(os.path.join(case, "gt_proj_a.csv"), ["visible"])[:, 0] > 0
            vb = read_csv(os.path.join(case, "gt_proj_b.csv"), ["visible"])[:, 0] > 0
            rc = read_csv(os.path.join(d, "centerline.csv"), ["branch", "x_mm", "y_mm", "z_mm"])
            truth = cKDTree(gt[:, 1:])
            err = truth.query(rc[:, 1:])[0] if len(rc) else np.zeros(0)
            dists.append(err)
            # Coverage misses.
            near = cKDTree(rc[:, 1:]).query(gt[:, 1:])[0] if len(rc) else np.full(len(gt), np.inf)
            vis = va & vb
            visible_total += vis.sum()
            for b in np.unique(gt[:, 0]):
                s = np.where(gt[:, 0] == b)[0]
                p = gt[s, 1:]
                arc = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
                miss = vis[s] & (near[s] > 1.0)
                if not miss.any():
                    continue
                if not (vis[s] & (near[s] <= 1.0)).any():
                    misses["whole branch missed"] = misses.get("whole branch missed", 0) + miss.sum()
                    continue
                for k in np.where(miss)[0]:
                    if arc[-1] - arc[k] < 3:
                        key = "last 3 mm of a branch"
                    elif arc[k] < 3:
                        key = "first 3 mm of a branch"
                    elif near[s][k] < 3:
                        key = "inside: reconstruction 1-3 mm off"
                    else:
                        key = "inside: nothing within 3 mm"
                    misses[key] = misses.get(key, 0) + 1
            # Per-branch cues.
            ids = list(dict.fromkeys(rc[:, 0]))
            log = pairs.get(name)
            if log is not None and len(log) != len(ids):
                log = None
            for j, b in enumerate(ids):
                s = rc[:, 0] == b
                pts, rest = rc[s, 1:], rc[~s, 1:]
                if len(rest):
                    t = cKDTree(rest)
                    ends = sorted([t.query(pts[0])[0], t.query(pts[-1])[0]])
                else:
                    ends = [np.inf, np.inf]
                rnd, cost = log[j] if log else (np.nan, np.nan)
                branches.append((err[s].mean() > 2, s.sum(), cost, rnd, ends[0], ends[1]))
            if a.ply and os.path.exists(os.path.join(a.ply, f"{name}.ply")):
                text = open(os.path.join(a.ply, f"{name}.ply")).read()
                header, body = text.split("end_header\n")
                props = [l.split()[-1] for l in header.splitlines() if l.startswith("property")]
                rows = np.array([[float(v) for v in l.split()] for l in body.splitlines() if l])
                if len(rows) and "confidence" in props:
                    e = truth.query(rows[:, :3])[0]
                    conf.append(np.stack([rows[:, props.index("confidence")], e], 1))
        if not dists:
            continue
        e = np.concatenate(dists)
        print(f"== {kind} ({'true masks' if a.true_masks else 'segmentation'}): {len(e)} points, "
              f"mean {e.mean():.3f} mm, median {np.median(e):.3f} mm")
        for lo, hi in DIST_BANDS:
            s = (e >= lo) & (e < hi)
            print(f"  {lo:>4}-{hi:<4} mm: {100 * s.mean():5.1f} % of the points, "
                  f"{e[s].sum() / len(e):.3f} mm of the mean")
        missed = sum(misses.values())
        print(f"  coverage misses {100 * missed / max(1, visible_total):.1f} % of the visible truth:")
        for key in ["whole branch missed", "last 3 mm of a branch", "first 3 mm of a branch",
                    "inside: reconstruction 1-3 mm off", "inside: nothing within 3 mm"]:
            print(f"    {key:36s} {100 * misses.get(key, 0) / max(1, visible_total):5.1f} %")
        f = np.array(branches, dtype=float)
        bad = f[:, 0] > 0
        print(f"  branches {len(f)}, wrong (mean > 2 mm) {int(bad.sum())}; ROC area of each cue:")
        for col, label, sign in [(2, "pair cost", 1), (3, "round", 1), (4, "nearer end's distance", 1),
                                 (5, "farther end's distance", 1), (1, "fewer points", -1)]:
            x = f[:, col]
            if np.isnan(x).all():
                continue
            print(f"    {label:24s} {auc(sign * x, bad):.3f}")
        if conf:
            c = np.concatenate(conf)
            print("  by confidence:")
            for lo, hi in [(0, 0.3), (0.3, 0.6), (0.6, 0.9), (0.9, 1.01)]:
                s = (c[:, 0] >= lo) & (c[:, 0] < hi)
                if s.any():
                    print(f"    {lo}-{min(hi, 1.0)}: {100 * s.mean():5.1f} % of the points, "
                          f"mean {c[s, 1].mean():.2f} mm, > 2 mm {100 * (c[s, 1] > 2).mean():.1f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
