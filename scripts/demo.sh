#!/usr/bin/env bash
# Quick start 1: install packages, build, run the main job on the embedded default: a short
# simulated flight through the Center Hill penstock (lidar, IMU, four fisheye cameras),
# lidar-inertial odometry over it (sliding window, then the full batch), and the evaluation
# against the simulator's ground truth (report + plots).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
bash scripts/build.sh
OUT=${OUT:-out/demo}
./build/apps/tunnelsam simulate --preset center-hill --duration 20 --seed 1 --out "$OUT/flight" --force "$@"
./build/apps/tunnelsam info "$OUT/flight"
./build/apps/tunnelsam batch "$OUT/flight" --out "$OUT/estimate"
./build/apps/tunnelsam evaluate "$OUT/estimate/window" --gt "$OUT/flight" > /dev/null
./build/apps/tunnelsam evaluate "$OUT/estimate" --gt "$OUT/flight" > /dev/null
echo
echo "== sliding window =="
cat "$OUT/estimate/window/evaluation/report.md"
echo
echo "== full batch =="
cat "$OUT/estimate/evaluation/report.md"
echo
echo "plots: $OUT/estimate/window/evaluation/{errors,attitude}.png, $OUT/estimate/evaluation/{errors,attitude}.png"
echo "flight: $OUT/flight/preview/cameras.png (camera views), $OUT/flight/groundtruth/map.ply (tunnel mesh)"
