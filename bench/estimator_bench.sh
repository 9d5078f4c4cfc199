#!/usr/bin/env bash
# Estimator benchmark (issue 6): the acceptance flight (simulated center-hill, 60 s, lidar +
# IMU, seed 1), `tunnelsam batch` (the sliding window, then the full batch), `evaluate` on
# both. Prints per-scan latency (frontend + solve, median / p90 / p99), the batch's wall
# time, the process's peak memory and both evaluation reports. One thread throughout; run
# it on an otherwise idle machine. Usage: bash bench/estimator_bench.sh [work dir] [config.yaml]
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-out/estimator_bench}
CFG=${2:-}
T=${TUNNELSAM:-./build/apps/tunnelsam}  # another build: TUNNELSAM=build2/apps/tunnelsam
[ -x "$T" ] || { echo "build first: bash scripts/build.sh" >&2; exit 2; }
mkdir -p "$W"
[ -d "$W/flight" ] || "$T" simulate --preset center-hill --duration 60 --seed 1 --cameras 0 \
  --out "$W/flight" > "$W/simulate.log" 2>&1
rm -rf "$W/estimate"
"$T" ${CFG:+--config "$CFG"} batch "$W/flight" --out "$W/estimate" > "$W/batch.log" 2>&1
"$T" evaluate "$W/estimate/window" --gt "$W/flight" > /dev/null 2>&1
"$T" evaluate "$W/estimate" --gt "$W/flight" > /dev/null 2>&1
/usr/bin/python3 - "$W/estimate/summary.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
l, b = s["latency"], s.get("batch", {})
import os
blas = os.path.realpath('/usr/lib/x86_64-linux-gnu/libblas.so.3')
print(f"machine: {open('/proc/cpuinfo').read().split('model name')[1].split(':')[1].splitlines()[0].strip()}; BLAS {blas}")
print(f"window: {l['n']} scans, latency per scan p50 {l['p50_ms']:.1f} ms, p90 {l['p90_ms']:.1f} ms, "
      f"p99 {l['p99_ms']:.1f} ms, max {l['max_ms']:.1f} ms; window wall {s['window_wall_s']:.1f} s")
if b:
    print(f"batch: {b['keyframes']} keyframes, {b['knots']} knots, {b['residuals']} residuals, "
          f"{b['iterations']} iterations, {b['wall_s']:.1f} s wall (covariances {b['covariance_s']:.1f} s)")
else:
    print("batch: FAILED:", s.get("batch_error"))
print(f"peak memory (whole process) {s['peak_rss_mb']:.0f} MB")
PY
echo; echo "== window"; cat "$W/estimate/window/evaluation/report.md" | grep -v '^!\['
echo; echo "== batch"; cat "$W/estimate/evaluation/report.md" | grep -v '^!\['
