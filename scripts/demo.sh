#!/usr/bin/env bash
# `make demo`: the main job end to end. Usage: scripts/demo.sh VENV_BIN OUT_DIR
set -euo pipefail
BIN=${1:-.venv/bin}
OUT=${2:-out}
mkdir -p "$OUT"
echo "== 1. the planar mission (paper eq. 16) and its full specification"
"$BIN/spaceval" spec check missions/planar.yaml
echo
echo "== 2. validation: plan (eq. 14), map (eq. 15), underwater and space runs, verdict, report"
"$BIN/spaceval" validate missions/planar.yaml -o "$OUT/planar" --seed 0 --disturbance-scale 0.5
echo
echo "== 3. the same with a current 1.5x beyond what the plan can reject: the verdict must change"
"$BIN/spaceval" validate missions/planar.yaml -o "$OUT/planar_strong_current" --seed 0 --disturbance-scale 1.5 \
    --no-space-run
echo
echo "== 4. the 3-D inspection mission: attitude on SO(3), the BlueROV2 underwater and the CubeSat in Basilisk"
"$BIN/spaceval" validate missions/inspection3d.yaml -o "$OUT/inspection3d" --seed 0 --disturbance-scale 0.5
echo
echo "reports: $OUT/planar/index.html, $OUT/planar_strong_current/index.html, $OUT/inspection3d/index.html;"
echo "verdicts in each summary.json"
