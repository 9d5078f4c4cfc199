#!/usr/bin/env bash
# The chapter-8 benchmark (issue 7; thesis ch. 8) on a simulated center-hill flight with the
# thesis's tag layout: a level tag line on each side wall (sim.scene.tag_line_theta_deg 30,
# tag_line_mirror true: 2 x 21 tags, 1 m apart) plus 12 random tags. The 40 s flight
# (sim.flight.reach_gate false) goes along the line to s = 34.5 m, hovers beside a lone random
# tag and comes back. Cameras rendered at 640 x 512, 10 Hz (~8 min on 2 cores, once), then
# `tunnelsam benchmark`: lidar window and batch, the tag estimate, the comparison, report.md
# and plots in the output directory.
# Usage: bash bench/benchmark_ch8.sh [work dir] [duration s]
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-out/benchmark_ch8}
DUR=${2:-40}
T=${TUNNELSAM:-./build/apps/tunnelsam}  # another build: TUNNELSAM=build2/apps/tunnelsam
[ -x "$T" ] || { echo "build first: bash scripts/build.sh" >&2; exit 2; }
mkdir -p "$W"
printf "sim:\n  scene:\n    tag_line_theta_deg: 30\n    tag_line_mirror: true\n  flight:\n    reach_gate: false\n" > "$W/sim.yaml"
echo "machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(nproc) cores"
F="$W/flight_${DUR}s"
if [ ! -d "$F" ]; then
  "$T" --config "$W/sim.yaml" simulate --preset center-hill --duration "$DUR" --seed 1 \
    --camera-scale 0.5 --camera-rate 10 --out "$F" > "$W/simulate.log" 2>&1
fi
rm -rf "$W/result"
/usr/bin/time -v "$T" benchmark "$F" --out "$W/result" > "$W/benchmark.log" 2> "$W/benchmark.err" || {
  tail -20 "$W/benchmark.err"; exit 1; }
cat "$W/result/report.md"
grep -E "Elapsed|Maximum resident" "$W/benchmark.err"
echo "plots: $W/result/*.png"
