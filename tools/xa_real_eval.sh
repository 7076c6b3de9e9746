#!/usr/bin/env bash
# Figures of the real X-ray angiography data (../shared/data/real/vukicevic_xray_angio):
# the static phantom pair IM7/IM8 in both column orders (reconstruction, re-projection per view,
# distance to the authors' Centerlines.vtk after rigid alignment, epipolar consistency,
# registration of the authors' centerline to both views), and the clinical pair of sample 1 from
# its header dumps in both column orders. Writes everything under OUT (default out/xa-real).
# Needs the release binary (cargo build --release -p vesselnav-firmware-host) and the venv.
set -euo pipefail
cd "$(dirname "$0")/.."
B=target/release/vesselnav
PY=${PY:-venv/bin/python}
OUT=${1:-out/xa-real}
FRAME=${FRAME:-4}
DATA=../shared/data/real/vukicevic_xray_angio
PH="$DATA/Dataset I    - static phantom/X-Ray Angio"
CL="$DATA/Dataset III  - clinical data/Sample 1 - Single branch"
[ -d "$DATA" ] || { echo "skipped: $DATA absent"; exit 0; }
mkdir -p "$OUT"

for c in dicom mirrored; do
  o="$OUT/phantom-$c"; mkdir -p "$o"
  echo "== static phantom IM7/IM8 frame $FRAME, --dicom-columns $c"
  $B reconstruct --dicom-a "$PH/XRA DICOMs/IM7" --dicom-b "$PH/XRA DICOMs/IM8" --frame "$FRAME" \
    --dicom-columns "$c" --out "$o/centerline.csv" --calib-out "$o/calib.json" \
    --frames-out "$o/frames" --overlay "$o/overlay"
  $B reconstruct --dicom-a "$PH/XRA DICOMs/IM7" --dicom-b "$PH/XRA DICOMs/IM8" --frame "$FRAME" \
    --dicom-columns "$c" --out "$o/centerline.mrk.json" 2>/dev/null
  $B compare-centerlines --reference "$PH/Centerlines.vtk" --centerline "$o/centerline.csv" \
    --aligned-out "$o/aligned.vtk" --json "$o/compare.json"
  for v in a b; do $B segment --image "$o/frames/view_$v.png" --out "$o/mask_$v.png" >/dev/null; done
  $PY tools/xa_epipolar_consistency.py --calib "$o/calib.json" --mask-a "$o/mask_a.png" --mask-b "$o/mask_b.png"
  $PY tools/xa_reference_fit.py --calib "$o/calib.json" --mask-a "$o/mask_a.png" --mask-b "$o/mask_b.png" \
    --reference "$PH/Centerlines.vtk" --centerline "$o/centerline.csv" --json "$o/fit.json" \
    --overlay "$o/fit" | $PY -c 'import json,sys; d=json.load(sys.stdin); print({k: round(v["median"], 2) for k, v in d.items() if isinstance(v, dict)})'
done

$PY - "$CL" "$OUT" <<'PYEOF'
import sys, cv2
src, out = sys.argv[1], sys.argv[2]
for k in "01":
    cv2.imwrite(f"{out}/clinical_p{k}.png", cv2.imread(f"{src}/Projection {k}/Projection {k}.jpg", cv2.IMREAD_GRAYSCALE))
PYEOF
for c in dicom mirrored; do
  o="$OUT/clinical-$c"; mkdir -p "$o"
  echo "== clinical sample 1 (header dumps), --columns $c"
  $B xa-calib --a "$CL/Projection 0/Projection 0 dicominfo.txt" --b "$CL/Projection 1/Projection 1 dicominfo.txt" \
    --columns "$c" --image-a "$OUT/clinical_p0.png" --image-b "$OUT/clinical_p1.png" \
    --out "$o/calib.json" --frames-out "$o/frames"
  $B reconstruct --calib "$o/calib.json" --view-a "$o/frames/view_a.png" --view-b "$o/frames/view_b.png" \
    --out "$o/centerline.vtk" --overlay "$o/overlay"
  for v in a b; do $B segment --image "$o/frames/view_$v.png" --out "$o/mask_$v.png" >/dev/null; done
  $PY tools/xa_epipolar_consistency.py --calib "$o/calib.json" --mask-a "$o/mask_a.png" --mask-b "$o/mask_b.png"
done
