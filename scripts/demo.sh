#!/usr/bin/env bash
# Quick start 1: install packages, build, run the main job on the embedded default: a short
# simulated flight through the Center Hill penstock (lidar, IMU, four fisheye cameras),
# then inspect the dataset it wrote. Until the estimator lands, this is the end-to-end job.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
bash scripts/build.sh
OUT=${OUT:-out/demo}
./build/apps/tunnelsam simulate --preset center-hill --duration 20 --seed 1 --out "$OUT" --force "$@"
./build/apps/tunnelsam info "$OUT"
echo "look at: $OUT/preview/cameras.png (camera views), $OUT/groundtruth/map.ply (tunnel mesh)"
