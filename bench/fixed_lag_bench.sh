#!/usr/bin/env bash
# How close can any estimator with the sliding window's lag come to the full batch on the
# cross-section (issue 6: "window within 20 % of batch")? The full batch on the data up to a
# cut time t_c is the best estimate anything can give with data up to t_c; its keyframes at
# t_c - lag are what a fixed-lag smoother of that lag could have written. The bench cuts the
# estimator bench's flight (60 s center-hill, seed 1) every 2 s from 6 to 58 s, runs
# `tunnelsam batch` on each cut and `evaluate` (own-map errors), and compares, keyframe by
# keyframe, that "lagged batch" with the window's trajectory_local (written when a keyframe
# leaves the window: window.keyframes 8 = 0.8 s) and the full batch of the whole flight,
# during the take-off (t < 8.5 s: at rest on the floor, the climb, the hover) and after it.
# Usage: bash bench/fixed_lag_bench.sh [work dir] [lags in s, default "0.8 2 4"].
# Runs two batches at a time (~6 min on 2 cores). The whole flight's window and batch are run
# once into DIR/estimate, or taken from ESTIMATE (a `tunnelsam batch` output of the same
# flight, e.g. bench/estimator_bench.sh's DIR/estimate, with both evaluated).
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-out/fixed_lag_bench}
LAGS=${2:-0.8 2 4}
T=${TUNNELSAM:-./build/apps/tunnelsam}  # another build: TUNNELSAM=build2/apps/tunnelsam
[ -x "$T" ] || { echo "build first: bash scripts/build.sh" >&2; exit 2; }
mkdir -p "$W"
F="$W/flight"
[ -d "$F" ] || "$T" simulate --preset center-hill --duration 60 --seed 1 --cameras 0 \
  --out "$F" > "$W/simulate.log" 2>&1
F=$(cd "$F" && pwd -P)
E=${ESTIMATE:-$W/estimate}  # the whole flight: window (E/window) and full batch (E)
[ -f "$E/evaluation/own_map_errors.csv" ] || {
  "$T" batch "$F" --out "$E" > "$W/batch.log" 2>&1
  "$T" evaluate "$E/window" --gt "$F" > /dev/null 2>&1
  "$T" evaluate "$E" --gt "$F" > /dev/null 2>&1
}
cut_at() {  # t_c [s]: the dataset up to t_c (IMU samples and whole sweeps), batch, evaluate
  local tc=$1 D="$W/cut_$1"
  if [ -f "$D/out/trajectory_local.csv" ]; then  # solved by an earlier run
    "$T" evaluate "$D/out" --gt "$F" > "$D/evaluate.log" 2>&1 || true
    return
  fi
  rm -rf "$D"
  mkdir -p "$D/mav0/imu0" "$D/mav0/lidar0"
  cp "$F/dataset.yaml" "$D/"
  ln -s "$F/calib" "$D/calib"
  ln -s "$F/mav0/lidar0/data" "$D/mav0/lidar0/data"
  local lim=$((tc * 1000000000))
  awk -F, -v L=$lim '/^#/ || $1 + 0 <= L' "$F/mav0/imu0/data.csv" > "$D/mav0/imu0/data.csv"
  awk -F, -v L=$lim '/^#/ || $1 + 0 <= L - 100000000' "$F/mav0/lidar0/data.csv" \
    > "$D/mav0/lidar0/data.csv"
  "$T" batch "$D" --out "$D/out" > "$D/batch.log" 2>&1 || true
  "$T" evaluate "$D/out" --gt "$F" > "$D/evaluate.log" 2>&1 || true
}
CUTS=$(seq 6 2 58)
set -- $CUTS
while [ $# -gt 0 ]; do
  echo "cut at $1 s${2:+, $2 s}" >&2
  cut_at "$1" &
  if [ $# -gt 1 ]; then cut_at "$2" & shift; fi
  shift
  wait
done
echo "machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); flight $F"
/usr/bin/python3 - "$W" "$E" $LAGS <<'PY'
import csv, glob, math, os, sys
w, e, lags = sys.argv[1], sys.argv[2], [float(x) for x in sys.argv[3:]]
def load(p):
    return {round(float(r["t"]), 2): (float(r["y"]), float(r["z"])) for r in csv.DictReader(open(p))}
win = load(f"{e}/window/evaluation/own_map_errors.csv")
full = load(f"{e}/evaluation/own_map_errors.csv")
cuts = {}
for d in glob.glob(f"{w}/cut_*"):
    p = f"{d}/out/evaluation/own_map_errors.csv"
    if os.path.exists(p):
        cuts[float(d.rsplit("_", 1)[1])] = load(p)
rms = lambda v: 100 * math.sqrt(sum(x * x for x in v) / len(v))
print(f"{len(cuts)} cuts; own-map cross-section RMS [cm] over the keyframes at t_c - lag - 0.5 s"
      " ... t_c - lag, the same keyframes in each column")
print("| phase | lag [s] | keyframes | lagged batch y / z | window y / z | full batch y / z | "
      "window / lagged y, z | lagged / full y, z | window / full y, z |")
print("|---|---|---|---|---|---|---|---|---|")
for phase, keep in (("take-off (t < 8.5 s)", lambda t: t < 8.5), ("after it", lambda t: t >= 8.5)):
    for lag in lags:
        rows = [(cut[t], win[t], full[t]) for tc, cut in cuts.items() for t in cut
                if tc - lag - 0.5 <= t < tc - lag and keep(t) and t in win and t in full]
        if not rows:
            print(f"| {phase} | {lag} | 0 |"); continue
        c = [rms([r[k][i] for r in rows]) for k in range(3) for i in range(2)]
        print(f"| {phase} | {lag} | {len(rows)} | {c[0]:.3f} / {c[1]:.3f} | {c[2]:.3f} / {c[3]:.3f} | "
              f"{c[4]:.3f} / {c[5]:.3f} | {c[2] / c[0]:.2f}, {c[3] / c[1]:.2f} | "
              f"{c[0] / c[4]:.2f}, {c[1] / c[5]:.2f} | {c[2] / c[4]:.2f}, {c[3] / c[5]:.2f} |")
PY
