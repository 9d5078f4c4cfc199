#!/usr/bin/env bash
# Robustness of the sliding window (issue 6) across simulator seeds: the 60 s center-hill
# acceptance flight (lidar + IMU) with seeds 1..N (different sensor noise, IMU biases,
# passers-by), `tunnelsam odometry` and `evaluate` on each, one line per seed. Seed 1 is the
# flight bench/estimator_bench.sh measures in detail; the others show whether its figures
# carry over; the last columns are `evaluate`'s end-wall scores (distance to the gate while
# it is in view against the truth: final values, walls found, and in real time). Two flights
# run at a time (2 cores), so no latency is reported here. Below the table: mean / median /
# max of the main columns over the seeds. "world axial": the position error along the tube
# from the first pose (`evaluate`'s axial_world), the quantity sigma_axial describes.
# Usage: bash bench/estimator_seeds.sh [work dir] [number of seeds, default 3] [config.yaml]
#        [odometry|batch, default odometry: `batch` scores the full batch after the window;
#        outputs in odometry_N either way]. Environment: DURATION (flight length [s], default
#        60; 20 is the odometry test's flight) and SIM_CONFIG (a config for `simulate`, e.g.
#        sim.imu.noise_scale / sim.lidar.noise_scale 0 for exact sensors) and PRESET (the
#        simulator's scene, default center-hill; `straight` is a featureless tube without a
#        gate, where nothing but the IMU measures the axial motion and the reported axial
#        sigma must grow with the dead reckoning: the last summary line compares the two).
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-out/estimator_seeds}
N=${2:-3}
CFG=${3:-}
MODE=${4:-odometry}
[ "$MODE" = odometry ] || [ "$MODE" = batch ] || { echo "mode: odometry or batch" >&2; exit 2; }
T=${TUNNELSAM:-./build/apps/tunnelsam}  # another build: TUNNELSAM=build2/apps/tunnelsam
[ -x "$T" ] || { echo "build first: bash scripts/build.sh" >&2; exit 2; }
mkdir -p "$W"
one() {  # seed
  local F="$W/flight_$1" O="$W/odometry_$1"
  [ -d "$F" ] || "$T" ${SIM_CONFIG:+--config "$SIM_CONFIG"} simulate --preset "${PRESET:-center-hill}" \
    --duration "${DURATION:-60}" --seed "$1" --cameras 0 --out "$F" > "$W/simulate_$1.log" 2>&1
  rm -rf "$O"
  "$T" ${CFG:+--config "$CFG"} "$MODE" "$F" --out "$O" > "$W/odometry_$1.log" 2>&1 || true
  "$T" evaluate "$O" --gt "$F" > "$W/evaluate_$1.log" 2>&1 || true
}
for ((s = 1; s <= N; s += 2)); do
  one "$s" &
  if ((s + 1 <= N)); then one $((s + 1)) & fi
  wait
done
echo "machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); config: ${CFG:-default}; $MODE; ${DURATION:-60} s ${PRESET:-center-hill} flights${SIM_CONFIG:+ simulated with $SIM_CONFIG}"
/usr/bin/python3 - "$W" "$N" <<'PY'
import json, sys
w, n = sys.argv[1], int(sys.argv[2])
print("| seed | arc-length RMSE [cm] | axial NEES | world axial RMSE [cm] / NEES | own-map y / z [cm] | yaw own map [deg] | "
      "world z [cm] | roll / pitch [deg] | radius [%] | inclination [deg] | "
      "inclination's shape [deg] (best shift [m]) | gate distance [cm] | "
      "walls | gate distance in real time, RMSE / max [cm] |")
print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
cols = {}  # name -> per-seed values, for the summary below the table
for s in range(1, n + 1):
    try:
        j = json.load(open(f"{w}/odometry_{s}/evaluation/summary.json"))
    except (OSError, ValueError) as e:
        print(f"| {s} | failed: {e} |||||||||")
        continue
    o, mp, aw = j["own_map"], j["map"], j["axial_world"]
    for name, v in (("arc length [cm]", 100 * o["axial_travelled_m"]["rmse"]),
                    ("axial NEES", o["axial_nees"]),
                    ("world axial [cm]", 100 * aw["error_m"]["rmse"]),
                    ("world axial NEES", aw["nees"]),
                    ("own-map y [cm]", 100 * o["cross_section_y_m"]["rmse"]),
                    ("own-map z [cm]", 100 * o["cross_section_z_m"]["rmse"]),
                    ("roll [deg]", j["roll_deg"]["rmse"]), ("pitch [deg]", j["pitch_deg"]["rmse"]),
                    ("yaw own map [deg]", o["yaw_deg"]["rmse"]),
                    ("radius [%]", mp["radius_pct"]["rmse"]),
                    ("inclination [deg]", mp["inclination_deg"]["rmse"])):
        cols.setdefault(name, []).append(v)
    if "realtime_distance_error_m" in j.get("walls", {}):
        cols.setdefault("gate distance in real time [cm]", []).append(
            100 * j["walls"]["realtime_distance_error_m"]["rmse"])
    print(f"| {s} | {100 * o['axial_travelled_m']['rmse']:.1f} | {o['axial_nees']:.0f} | "
          f"{100 * aw['error_m']['rmse']:.1f} / {aw['nees']:.1f} | "
          f"{100 * o['cross_section_y_m']['rmse']:.2f} / {100 * o['cross_section_z_m']['rmse']:.2f} | "
          f"{o['yaw_deg']['rmse']:.2f} | {100 * j['cross_section_z_m']['rmse']:.1f} | "
          f"{j['roll_deg']['rmse']:.2f} / {j['pitch_deg']['rmse']:.2f} | "
          f"{mp['radius_pct']['rmse']:.2f} | {mp['inclination_deg']['rmse']:.2f} | "
          f"{mp['inclination_shape_deg']['rmse']:.2f} ({mp['profile_shift_m']:+.2f}) | "
          + (f"{100 * j['walls']['distance_error_m']['rmse']:.1f} ({j['walls']['keyframes_with_wall']} kf) | "
             f"{j['walls']['walls']} |"
             if j.get("walls", {}).get("keyframes_with_wall") else "- | - |")
          + (f" {100 * j['walls']['realtime_distance_error_m']['rmse']:.1f} / "
             f"{100 * j['walls']['realtime_distance_error_m']['max']:.1f} |"
             if "realtime_distance_error_m" in j.get("walls", {}) else " - |"))
if cols:
    print(f"\nover {len(cols['axial NEES'])} seeds, mean / median / max: " + "; ".join(
        f"{k} {sum(v) / len(v):.2f} / {sorted(v)[len(v) // 2]:.2f} / {max(v):.2f}"
        for k, v in cols.items()))
    print(f"seeds with inclination > 0.5 deg: {sum(x > 0.5 for x in cols['inclination [deg]'])}, "
          f"roll > 0.3 deg: {sum(x > 0.3 for x in cols['roll [deg]'])}")

# The world-frame axial error at the last 5 s of each flight against the sigma the estimator
# reported there (axial_world.csv: t, error, sigma; sigma only every few scans).
ends = []
for s in range(1, n + 1):
    try:
        rows = [l.split(",") for l in open(f"{w}/odometry_{s}/evaluation/axial_world.csv")][1:]
        rows = [(float(a), float(b), float(c)) for a, b, c in rows]
    except (OSError, ValueError):
        continue
    if not rows:
        continue
    t_end = rows[-1][0]
    last = [(abs(e), sg) for t, e, sg in rows if t >= t_end - 5 and sg == sg and sg > 0]
    if last:
        ends.append((sum(e for e, _ in last) / len(last), sum(sg for _, sg in last) / len(last)))
if ends:
    med = lambda v: sorted(v)[len(v) // 2]
    print(f"world axial over the last 5 s, median over {len(ends)} seeds: |error| "
          f"{100 * med([e for e, _ in ends]):.1f} cm, reported sigma {100 * med([s for _, s in ends]):.1f} cm; "
          f"seeds with |error| > 3 sigma there: {sum(e > 3 * sg for e, sg in ends)}")

# Roll against what a static start cannot tell it from: the true accelerometer bias across
# the tube (horizontal, normal to the direction flown in the first 15 s) at t = 2 s, as the
# roll b_lat / g it fakes until a yaw turn separates them (the simulator's turn-on bias has
# sigma 0.05 m/s^2 per axis: 0.29 deg).
import math
def truth_rows(s):
    out = []
    for line in open(f"{w}/flight_{s}/mav0/state_groundtruth_estimate0/data.csv"):
        if line.startswith("#"):
            continue
        r = [float(x) for x in line.split(",")]
        if r[0] >= 2e9:
            out.append(r)
        if r[0] > 17e9:
            break
    return out
pairs = []
for s in range(1, n + 1):
    try:
        roll = json.load(open(f"{w}/odometry_{s}/evaluation/summary.json"))["roll_deg"]["rmse"]
        rows = truth_rows(s)
    except (OSError, ValueError, KeyError):
        continue
    qw, qx, qy, qz = rows[0][4:8]
    R = [[1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)],
         [2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx)],
         [2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy)]]
    b = [sum(R[i][k] * rows[0][14 + k] for k in range(3)) for i in range(3)]
    dx, dy = rows[-1][1] - rows[0][1], rows[-1][2] - rows[0][2]
    h = math.hypot(dx, dy) or 1.0
    b_lat = (-dy * b[0] + dx * b[1]) / h
    pairs.append((roll, math.degrees(abs(b_lat) / 9.81), s))
if len(pairs) >= 3:
    xs, ys = [p[1] for p in pairs], [p[0] for p in pairs]
    mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
    cov = sum((x - mx) * (y - my) for x, y in zip(xs, ys))
    r = cov / math.sqrt(sum((x - mx) ** 2 for x in xs) * sum((y - my) ** 2 for y in ys))
    top = sorted(pairs, reverse=True)[:4]
    print(f"roll against the true lateral accelerometer bias at take-off (|b_lat| / g): "
          f"correlation {r:.2f} over {len(pairs)} seeds; largest roll: " + ", ".join(
              f"seed {s} {roll:.2f} deg (|b_lat| / g {f:.2f} deg)" for roll, f, s in top))
PY
