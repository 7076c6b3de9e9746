#!/usr/bin/env python3
"""Checks a replay soak: every injected fault is the event of its frame, the outcome counts add up,
one centerline file per good pair, and the resident memory after warm-up stays flat.

    tools/soak_check.py OUT/report.json OUT.rss.csv

Reads the events from OUT/events.csv, next to the report.

Prints the figures; exits non-zero if a check fails. Standard library only.
"""

import csv
import os
import sys

OUTCOME_OF_FAULT = {"drop": "dropped", "duplicate": "duplicated"}


def main() -> int:
    import json

    report_path, rss_path = sys.argv[1], sys.argv[2]
    with open(report_path) as f:
        r = json.load(f)
    ok = True

    def check(cond: bool, what: str) -> None:
        nonlocal ok
        print(("ok   " if cond else "FAIL ") + what)
        ok = ok and cond

    counts = ["ok", "dropped", "desync", "corrupt", "late", "duplicated", "errors"]
    total = sum(r[c] for c in counts)
    print("frames", r["frames"], {c: r[c] for c in counts})
    check(total == r["frames"], f"outcome counts add up: {total} == {r['frames']}")
    out = os.path.dirname(report_path)
    with open(os.path.join(out, "events.csv"), newline="") as f:
        all_events = [(int(e["frame"]), e["outcome"]) for e in csv.DictReader(f)]
    check(len(all_events) == r["events"], f"{len(all_events)} lines of events.csv, {r['events']} in the report")
    injected = [(i["frame"], OUTCOME_OF_FAULT.get(i["fault"], i["fault"])) for i in r["injected"]]
    events = [e for e in all_events if e[1] != "recon_error"]
    check(events == injected, f"{len(injected)} injected faults are the {len(events)} fault events, frame by frame")
    recon_errors = [e for e in all_events if e[1] == "recon_error"]
    check(r["errors"] == len(recon_errors), f"{len(recon_errors)} failed reconstructions are the {r['errors']} errors")
    files = sum(1 for n in os.listdir(out) if n.startswith("centerline_"))
    check(files == r["ok"], f"{files} centerline files for {r['ok']} good pairs")
    lat = r["latency_ms"]
    print(f"latency ms: p50 {lat['p50']:.2f} p99 {lat['p99']:.2f} max {lat['max']:.2f}")

    with open(rss_path) as f:
        rows = [(int(a["elapsed_s"]), int(a["vmrss_kb"]), int(a["vmhwm_kb"]), int(a["centerlines"])) for a in csv.DictReader(f)]
    if len(rows) >= 4:
        # Warm-up: the first tenth of the samples (workspaces, buffers, the manifest).
        warm = rows[len(rows) // 10 :]
        lo, hi = min(x[1] for x in warm), max(x[1] for x in warm)
        first, last = warm[0][1], warm[-1][1]
        print(f"VmRSS after warm-up: {len(warm)} samples over {warm[-1][0] - warm[0][0]} s, "
              f"min {lo} kB, max {hi} kB, first {first} kB, last {last} kB; VmHWM {rows[-1][2]} kB")
        check(hi - lo <= max(2048, lo // 50), "resident memory flat after warm-up (spread <= max(2 MiB, 2 %))")
    else:
        check(False, f"only {len(rows)} memory samples")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
