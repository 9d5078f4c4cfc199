#!/usr/bin/env bash
# IMU and lidar dropouts (issue 6, bad input): `tunnelsam odometry` on simulated center-hill flights
# (17 s to 14 s, and the 60 s flight; seed 1, no cameras) with IMU samples removed from
# mav0/imu0/data.csv over short intervals at different phases of the flight (climb, cruise,
# braking, hover, the turn at the gate), with the defaults (dropouts up to imu.bridge_max_gap
# = 0.6 s bridged; longer ones restart: re-localised on the map, window.restart), without the
# restart (the odometry ends), and with imu.bridge_max_gap 1.1 (a 1.0 s dropout bridged); the
# spike rows add 20 m/s^2 to the y acceleration over their interval instead of removing
# samples (the estimate leaves the tube: the odometry ends, or with
# window.restart_after_loss restarts); the lidar rows remove scans from mav0/lidar0/data.csv
# instead (the map is bridged across what the robot flew past unseen, map_builder.max_bridge;
# beyond that the estimate leaves its map and the odometry ends). `evaluate` on each: world
# cross-section y / z RMSE, own-map y / z RMSE, axial RMSE, keyframes, restarts.
# Usage: bash bench/dropout_bench.sh [work dir]
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-out/dropout_bench}
T=${TUNNELSAM:-./build/apps/tunnelsam}  # another build: TUNNELSAM=build2/apps/tunnelsam
[ -x "$T" ] || { echo "build first: bash scripts/build.sh" >&2; exit 2; }
mkdir -p "$W"
for dur in 17 60; do
  [ -d "$W/flight_$dur" ] || "$T" simulate --preset center-hill --duration "$dur" --seed 1 \
    --cameras 0 --out "$W/flight_$dur" > "$W/simulate_$dur.log" 2>&1
done
printf "imu:\n  bridge_max_gap: 1.1\n" > "$W/bridge11.yaml"
printf "window:\n  restart: false\n" > "$W/no_restart.yaml"
printf "window:\n  restart_after_loss: true\n" > "$W/restart_after_loss.yaml"
printf "map_builder:\n  max_bridge: 2\n" > "$W/bridge2.yaml"
one() {  # name flight t0 t1 max-duration [config]
  local name=$1 src=$W/flight_$2 t0=$3 t1=$4 maxd=$5 cfg=${6:-}
  local D="$W/$name" S
  S=$(cd "$src" && pwd)
  rm -rf "$D"
  mkdir -p "$D/flight/mav0"
  for x in calib dataset.yaml simulation.yaml groundtruth; do ln -s "$S/$x" "$D/flight/$x"; done
  ln -s "$S/mav0/state_groundtruth_estimate0" "$D/flight/mav0/state_groundtruth_estimate0"
  if [[ $name == lidar* ]]; then  # scans removed, the IMU whole
    ln -s "$S/mav0/imu0" "$D/flight/mav0/imu0"
    mkdir -p "$D/flight/mav0/lidar0"
    ln -s "$S/mav0/lidar0/data" "$D/flight/mav0/lidar0/data"
    awk -F, -v a="$t0" -v b="$t1" '/^#/ || !($1 > a * 1e9 && $1 < b * 1e9)' \
      "$S/mav0/lidar0/data.csv" > "$D/flight/mav0/lidar0/data.csv"
  else
    ln -s "$S/mav0/lidar0" "$D/flight/mav0/lidar0"
    mkdir -p "$D/flight/mav0/imu0"
    if [[ $name == spike* ]]; then  # +20 m/s^2 along y instead of a dropout
      awk -F, -v a="$t0" -v b="$t1" 'BEGIN { OFS = "," } !/^#/ && $1 > a * 1e9 && $1 < b * 1e9 \
        { $6 += 20 } { print }' "$S/mav0/imu0/data.csv" > "$D/flight/mav0/imu0/data.csv"
    else
      awk -F, -v a="$t0" -v b="$t1" '/^#/ || !($1 > a * 1e9 && $1 < b * 1e9)' \
        "$S/mav0/imu0/data.csv" > "$D/flight/mav0/imu0/data.csv"
    fi
  fi
  "$T" ${cfg:+--config "$cfg"} odometry "$D/flight" --out "$D/est" --max-duration "$maxd" \
    > "$D/odometry.log" 2>&1 || true
  "$T" evaluate "$D/est" --gt "$D/flight" --no-plots > "$D/evaluate.log" 2>&1 || true
}
# name, flight, dropout start and end [s], --max-duration, config (- for the defaults)
RUNS=(
  "none_17 17 0 0 14 -" "climb_4.0 17 4.0 4.2 14 -" "cruise_6.0 17 6.0 6.2 14 -"
  "braking_7.3 17 7.3 7.5 14 -" "braking_8.0_0.1 17 8.0 8.1 14 -"
  "braking_8.0_0.2 17 8.0 8.2 14 -" "climb_5.0_0.3 17 5.0 5.3 14 -"
  "cruise_6.0_0.3 17 6.0 6.3 14 -" "braking_8.0_0.5 17 8.0 8.5 14 -" "none_60 60 0 0 100 -"
  "cruise_15.0 60 15.0 15.2 100 -" "braking_25.0 60 25.0 25.2 100 -"
  "cruise_45.0 60 45.0 45.2 100 -" "climb_3.0_0.5 60 3.0 3.5 100 -"
  "cruise_15.0_0.5 60 15.0 15.5 100 -" "braking_25.0_0.5 60 25.0 25.5 100 -"
  "gate_turn_31.0_0.5 60 31.0 31.5 100 -" "cruise_45.0_0.5 60 45.0 45.5 100 -"
  "cruise_15.0_1.0 60 15.0 16.0 100 -" "cruise_15.0_1.0_no_restart 60 15.0 16.0 100 $W/no_restart.yaml"
  "cruise_15.0_1.0_bridge_1.1 60 15.0 16.0 100 $W/bridge11.yaml" "cruise_15.0_2.0 60 15.0 17.0 100 -"
  "braking_25.0_1.0 60 25.0 26.0 100 -" "gate_turn_31.0_1.0 60 31.0 32.0 100 -"
  "cruise_45.0_1.0 60 45.0 46.0 100 -" "braking_8.0_1.0 17 8.0 9.0 14 -"
  "spike_6.0_0.5 17 6.0 6.5 14 -" "spike_6.0_0.5_restart_after_loss 17 6.0 6.5 14 $W/restart_after_loss.yaml"
  "lidar_cruise_15.0_1.0 60 15.0 16.0 100 -" "lidar_cruise_15.0_2.5 60 15.0 17.5 100 -"
  "lidar_cruise_15.0_2.5_bridge_2 60 15.0 17.5 100 $W/bridge2.yaml"
  "lidar_cruise_15.0_4.5 60 15.0 19.5 100 -" "lidar_gate_31.0_2.0 60 31.0 33.0 100 -"
)
NAMES=()
for ((i = 0; i < ${#RUNS[@]}; i += 2)); do  # two at a time (two cores)
  for r in "${RUNS[@]:i:2}"; do
    read -r name fl t0 t1 maxd cfg <<< "$r"
    NAMES+=("$name")
    [ "$cfg" = - ] && cfg=
    one "$name" "$fl" "$t0" "$t1" "$maxd" "$cfg" &
  done
  wait
done
echo "machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)"
/usr/bin/python3 - "$W" "${NAMES[@]}" <<'PY'
import json, sys
w, rows = sys.argv[1], sys.argv[2:]
print("| run (flight phase, dropout start [s], length if not 0.2 s; lidar: scans removed) | world y / z [cm] | "
      "own map y / z [cm] | axial [cm] | keyframes | restarts (re-localised at [s]) |")
print("|---|---|---|---|---|---|")
for r in rows:
    try:
        e = json.load(open(f"{w}/{r}/est/evaluation/summary.json"))
        s = json.load(open(f"{w}/{r}/est/summary.json"))
    except (OSError, ValueError) as ex:
        print(f"| {r} | failed: {ex} | | | | |")
        continue
    o = e["own_map"]
    print(f"| {r} | {100 * e['cross_section_y_m']['rmse']:.2f} / "
          f"{100 * e['cross_section_z_m']['rmse']:.2f} | {100 * o['cross_section_y_m']['rmse']:.2f}"
          f" / {100 * o['cross_section_z_m']['rmse']:.2f} | {100 * e['axial_m']['rmse']:.1f} | "
          f"{s.get('keyframes', '?')} | "
          + (", ".join(f"{r['relocalised_at_s']:.1f}" if r['relocalised_at_s'] is not None
                       else "never" for r in s.get('restarts', [])) or "-")
          + (f" (ended: {s['lost'][:40]})" if s.get('lost') else "") + " |")
PY
