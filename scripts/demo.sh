#!/usr/bin/env bash
# Quick start 1: install packages, build, run the main job on the embedded default scene.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
bash scripts/build.sh
OUT=${OUT:-out/demo}
rm -rf "$OUT"
./build/apps/tunnelsam demo --out "$OUT" "$@"
./build/apps/tunnelsam info "$OUT/dataset"
echo "results in $OUT (map.ply opens in MeshLab/CloudCompare; frame_*.png are rendered fisheye views)"
