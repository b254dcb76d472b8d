#!/usr/bin/env bash
# `make demo`: the most complete job that exists end to end. Usage: scripts/demo.sh VENV_BIN OUT_DIR
set -euo pipefail
BIN=${1:-.venv/bin}
OUT=${2:-out}
mkdir -p "$OUT"
echo "== 1. the planar mission (paper eq. 16) and its full specification"
"$BIN/spaceval" spec check missions/planar.yaml
echo
echo "== 2. robustness of an example trajectory (examples/planar_waypoints.csv) against it"
"$BIN/spaceval" spec robustness missions/planar.yaml --trajectory examples/planar_waypoints.csv
"$BIN/spaceval" spec robustness missions/planar.yaml --trajectory examples/planar_waypoints.csv --json > "$OUT/robustness.json"
echo
echo "== 3. the 3-D inspection mission (paper eq. 17)"
"$BIN/spaceval" spec check missions/inspection3d.yaml
echo
echo "outputs in $OUT/"
