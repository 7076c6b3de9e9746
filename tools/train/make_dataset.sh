#!/usr/bin/env bash
# Builds the training/validation set of the segmentation networks from the simulator and the real
# angiograms: for every view, the enhanced input as the host chain computes it (midway
# equalisation, inversion, de-haze; `vesselnav segment --enhanced`), the same without de-haze
# (omega 1e-6 leaves J = I_inv), and the exact mask.
#   tools/train/make_dataset.sh OUT [TRAIN_CASES_PER_KIND]
# Simulator seeds: training 1000.., held-out 5000..5019 (never overlapping).
# Real: ../shared/data/real/fercer_coronary_angios40/Angios_40_training (split in train.py).
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=${1:?usage: make_dataset.sh OUT [TRAIN_CASES_PER_KIND]}
N=${2:-200}
BIN=${VESSELNAV:-target/release/vesselnav}
REAL=../shared/data/real/fercer_coronary_angios40/Angios_40_training
mkdir -p "$OUT"/sim "$OUT"/heldout "$OUT"/real

views() { # DIR: enhanced inputs of view_a/view_b of a case folder
    local d=$1
    for v in a b; do
        "$BIN" segment --image "$d/view_$v.png" --out "$d/vess_$v.png" --enhanced "$d/dehaze_$v.png" >/dev/null
        "$BIN" segment --image "$d/view_$v.png" --out "$d/vess0_$v.png" --enhanced "$d/plain_$v.png" --omega 0.000001 >/dev/null
    done
}
for kind in phantom coronary thin; do
    for ((s = 1000; s < 1000 + N; s++)); do
        d=$OUT/sim/$kind-$s
        [ -f "$d/plain_b.png" ] && continue
        "$BIN" simulate --kind $kind --seed $s --out "$d" >/dev/null
        views "$d"
    done
    for ((s = 5000; s < 5020; s++)); do
        d=$OUT/heldout/$kind-$s
        [ -f "$d/plain_b.png" ] && continue
        "$BIN" simulate --kind $kind --seed $s --out "$d" >/dev/null
        views "$d"
    done
done
if [ -d "$REAL" ]; then
    for ((n = 1; n <= 40; n++)); do
        [ -f "$REAL/$n.png" ] || continue
        "$BIN" segment --image "$REAL/$n.png" --out "$OUT/real/vess_$n.png" --enhanced "$OUT/real/dehaze_$n.png" >/dev/null
        "$BIN" segment --image "$REAL/$n.png" --out "$OUT/real/vess0_$n.png" --enhanced "$OUT/real/plain_$n.png" --omega 0.000001 >/dev/null
        cp "$REAL/${n}_gt.png" "$OUT/real/gt_$n.png"
    done
else
    echo "make_dataset: $REAL absent; real angiograms skipped" >&2
fi
echo "make_dataset: done -> $OUT"
