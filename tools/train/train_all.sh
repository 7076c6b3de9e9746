#!/usr/bin/env bash
# Trains the six networks of Table 2 (three architectures, with and without de-haze) and the
# bundled model, one torch thread each, and copies the ONNX files to OUT.
#   tools/train/train_all.sh DATA OUT
# Budgets are wall-clock minutes (see models/MODEL.md for the budgets and the steps they gave).
set -euo pipefail
cd "$(dirname "$0")/../.."
DATA=${1:?usage: train_all.sh DATA OUT}
OUT=${2:?usage: train_all.sh DATA OUT}
PY=${TORCH_PYTHON:-/work/torchvenv/bin/python}
SHORT=${SHORT_MINUTES:-6}
LIGHT=${LIGHT_MINUTES:-10}
MAIN=${MAIN_MINUTES:-100}
export OMP_WAIT_POLICY=PASSIVE
mkdir -p "$OUT"
t() { "$PY" tools/train/train.py --data "$DATA" "$@"; }
# The lightweight net with and without de-haze, equal budgets; and the bundled model's recipe
# (models/MODEL.md: from scratch, 40 % of the budget on patches, the rest on whole views).
[ -f "$OUT/lightweight_dehaze.onnx" ] || t --arch lightweight --input dehaze --minutes "$LIGHT" --out "$OUT/lightweight_dehaze.onnx"
[ -f "$OUT/lightweight.onnx" ] || t --arch lightweight --input dehaze --minutes "$MAIN" --patch-fraction 0.4 --lr 2e-3 --seed 10 --out "$OUT/lightweight.onnx" &
[ -f "$OUT/lightweight_plain.onnx" ] || t --arch lightweight --input plain --minutes "$LIGHT" --out "$OUT/lightweight_plain.onnx"
for input in dehaze plain; do
    [ -f "$OUT/unet_$input.onnx" ] || t --arch unet --input $input --minutes "$SHORT" --out "$OUT/unet_$input.onnx"
done
wait
# The full MultiResUNet's two runs side by side (one thread each), without the closing check.
for input in dehaze plain; do
    [ -f "$OUT/multiresunet_$input.onnx" ] || t --arch multiresunet --input $input --minutes "$SHORT" --no-final-eval --out "$OUT/multiresunet_$input.onnx" &
done
wait
