#!/usr/bin/env bash
# Replay soak: a long recording through `vesselnav replay` with injected faults, at a low CPU
# priority (nice $NICE, default 10), its resident memory sampled while it runs; then
# tools/soak_check.py accounts for every fault in the report.
#   tools/soak.sh BINARY RECORDING OUT [FAULTS] [SEED] [INTERVAL_S]
# Writes OUT/ (the replay's centerlines and report.json), OUT.rss.csv (elapsed_s, VmRSS_kB,
# VmHWM_kB, centerline files so far) and OUT.log (the replay's stdout and stderr).
set -euo pipefail
bin=$1 rec=$2 out=$3
faults=${4:-drop=0.01,desync=0.01,corrupt=0.01,late=0.01,dup=0.01}
seed=${5:-11}
interval=${6:-30}
here=$(cd "$(dirname "$0")" && pwd)
rm -rf "$out"
mkdir -p "$out"
t0=$(date +%s)
nice -n "${NICE:-10}" "$bin" replay "$rec" --out "$out" --faults "$faults" --seed "$seed" >"$out.log" 2>&1 &
pid=$!
echo "elapsed_s,vmrss_kb,vmhwm_kb,centerlines" >"$out.rss.csv"
while kill -0 "$pid" 2>/dev/null; do
    if [ -r "/proc/$pid/status" ]; then
        rss=$(awk '/^VmRSS/ {print $2}' "/proc/$pid/status" 2>/dev/null || true)
        hwm=$(awk '/^VmHWM/ {print $2}' "/proc/$pid/status" 2>/dev/null || true)
        files=$(find "$out" -maxdepth 1 -name 'centerline_*.csv' | wc -l)
        [ -n "$rss" ] && echo "$(($(date +%s) - t0)),$rss,$hwm,$files" >>"$out.rss.csv"
    fi
    sleep "$interval"
done
rc=0
wait "$pid" || rc=$?
echo "replay exited with $rc after $(($(date +%s) - t0)) s" | tee -a "$out.log"
[ "$rc" -eq 0 ] || exit "$rc"
python3 "$here/soak_check.py" "$out/report.json" "$out.rss.csv"
