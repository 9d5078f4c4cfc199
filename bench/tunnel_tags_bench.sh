#!/usr/bin/env bash
# Tags in the tunnel estimator (issue 7): simulated center-hill flights rendered with the four
# cameras at 640 x 512 (camera scale 0.5, 10 Hz; at the default 160 x 128 the tags are ~6 px
# and libapriltag finds almost none), `tunnelsam batch` with tags (detection in the images,
# tag landmarks in the window and the batch), the same with tag_detector.decimate 2 (about
# 4x faster detection, fewer small tags), with tunnel_tags.revisit fresh (the default is
# constant) and, for
# comparison, with factors.tags off;
# `evaluate` on every output; mode tags_map localises against the simulator's true tag map
# (`--tag-map groundtruth/tags.yaml`, a surveyed map). Flights (seed 1):
#   short: 26 s, turning early (sim.flight.reach_gate false) after ~13 m along the tag line;
#   long:  the 60 s acceptance flight of issue 6 (takes off at s = 29 m, just past the tag
#          line, to the gate and back). Rendering it takes ~8 min on 2 cores.
# Prints, per output, the axial error while tags are in view and the tag-map error.
# Usage: bash bench/tunnel_tags_bench.sh [work dir] [short|long|both]
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-out/tunnel_tags_bench}
WHICH=${2:-both}
T=${TUNNELSAM:-./build/apps/tunnelsam}  # another build: TUNNELSAM=build2/apps/tunnelsam
[ -x "$T" ] || { echo "build first: bash scripts/build.sh" >&2; exit 2; }
mkdir -p "$W"
printf "sim:\n  flight:\n    reach_gate: false\n" > "$W/short.yaml"
printf "factors:\n  tags:\n    enabled: false\n" > "$W/no_tags.yaml"
printf "tag_detector:\n  decimate: 2\n" > "$W/decimate2.yaml"
printf "tunnel_tags:\n  revisit: fresh\n" > "$W/fresh.yaml"
echo "machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(nproc) cores"
run() {  # name duration sim-config
  local name=$1 dur=$2 cfg=$3
  local F="$W/$name/flight"
  mkdir -p "$W/$name"
  if [ ! -d "$F" ]; then
    "$T" ${cfg:+--config "$cfg"} simulate --preset center-hill --duration "$dur" --seed 1 \
      --camera-scale 0.5 --camera-rate 10 --out "$F" > "$W/$name/simulate.log" 2>&1
  fi
  for mode in tags tags_map tags_decimate2 tags_fresh no_tags; do
    local O="$W/$name/$mode"
    rm -rf "$O"
    if [ "$mode" = tags ]; then
      "$T" batch "$F" --out "$O" > "$O.log" 2>&1
    elif [ "$mode" = tags_map ]; then
      # Localisation against the surveyed tag map (the simulator's true tags).
      "$T" batch "$F" --out "$O" --tag-map "$F/groundtruth/tags.yaml" > "$O.log" 2>&1
    elif [ "$mode" = tags_decimate2 ]; then
      "$T" --config "$W/decimate2.yaml" batch "$F" --out "$O" > "$O.log" 2>&1
    elif [ "$mode" = tags_fresh ]; then
      # A frozen tag seen again re-initialised from that view (tunnel_tags.revisit: fresh).
      "$T" --config "$W/fresh.yaml" batch "$F" --out "$O" > "$O.log" 2>&1
    else
      "$T" --config "$W/no_tags.yaml" batch "$F" --out "$O" > "$O.log" 2>&1
      # Score the same keyframes as the run with tags.
      cp "$W/$name/tags/tag_views.csv" "$O/"
      cp "$W/$name/tags/window/tag_views.csv" "$O/window/"
    fi
    for d in "$O/window" "$O"; do "$T" evaluate "$d" --gt "$F" > /dev/null 2>&1; done
    if [ "$mode" = tags_map ]; then
      # In the map's frame, against the truth without any alignment.
      for d in "$O/window" "$O"; do
        mkdir -p "$d/in_map"
        cp "$d/trajectory_map.tum" "$d/in_map/trajectory.tum"
        cp "$d/tag_views.csv" "$d/in_map/"
        "$T" evaluate "$d/in_map" --gt "$F" --align none --no-plots > /dev/null 2>&1
      done
    fi
  done
  /usr/bin/python3 - "$W/$name" "$dur" <<'PY'
import csv, json, sys
root, dur = sys.argv[1], sys.argv[2]
print(f"\n== {dur} s flight")
for mode in ("tags", "tags_decimate2"):
    s = json.load(open(f"{root}/{mode}/summary.json"))
    t = s["tags"]
    print(f"{mode}: {t['detections']} detections in {t['images']} images "
          f"({t['observations_used']} used), {t['tags_mapped']} tags mapped; detection per image "
          f"p50 {t['detect_ms']['p50_ms']:.1f} ms, p99 {t['detect_ms']['p99_ms']:.1f} ms; "
          f"scan latency p50 {s['latency']['p50_ms']:.1f} ms, p99 {s['latency']['p99_ms']:.1f} ms")
for mode in ("tags", "tags_map", "tags_decimate2", "tags_fresh", "no_tags"):
    for sub, label in (("window", "window"), ("", "batch")):
        e = json.load(open(f"{root}/{mode}/{sub}/evaluation/summary.json".replace("//", "/")))
        g = e.get("tags", {})
        a, o = g.get("axial_in_view_m"), g.get("own_map_axial_in_view_m")
        line = f"{mode:14s} {label:6s}: in view on {g.get('keyframes_in_view', 0)} keyframes, axial "
        line += f"RMS {100*a['rmse']:.1f} / max {100*a['max']:.1f} cm (aligned)" if a else "-"
        if o:
            line += f", {100*o['rmse']:.1f} / {100*o['max']:.1f} cm (own map, travelled)"
        line += f"; whole flight axial RMS {100*e['axial_m']['rmse']:.1f} cm"
        if "position_error_m" in g:
            p, r = g["position_error_m"], g["rotation_error_deg"]
            line += (f"; tag map {g['mapped']} tags: position median {100*p['median']:.1f} / max "
                     f"{100*p['max']:.1f} cm, rotation median {r['median']:.2f} / max {r['max']:.1f} deg")
        print(line)
        if mode == "tags_map":
            m = json.load(open(f"{root}/{mode}/{sub}/in_map/evaluation/summary.json".replace("//", "/")))
            a = m.get("tags", {}).get("axial_in_view_m")
            # The keyframes with tags in view after the map's registration.
            t_reg = json.load(open(f"{root}/{mode}/summary.json"))["tag_map"]["registered_at_s"]
            seen = {round(int(r["t_ns"]) * 1e-3) for r in csv.DictReader(
                open(f"{root}/{mode}/{sub}/tag_views.csv".replace("//", "/")))
                if int(r["tag_observations"]) > 0}
            after = [abs(float(r["axial"])) for r in csv.DictReader(
                open(f"{root}/{mode}/{sub}/in_map/evaluation/errors.csv".replace("//", "/")))
                if float(r["t"]) >= t_reg and round(float(r["t"]) * 1e6) in seen]
            rms = (sum(x * x for x in after) / max(1, len(after))) ** 0.5
            print(f"{'':14s} {label:6s}: in the map frame, no alignment: in view axial RMS "
                  f"{100*a['rmse']:.1f} / max {100*a['max']:.1f} cm; after the registration at "
                  f"{t_reg:.1f} s ({len(after)} keyframes) {100*rms:.1f} / "
                  f"{100*max(after, default=0):.1f} cm; whole flight axial RMS "
                  f"{100*m['axial_m']['rmse']:.1f} cm, cross-section RMS "
                  f"{100*m['cross_section_y_m']['rmse']:.1f} / {100*m['cross_section_z_m']['rmse']:.1f} cm")
PY
}
case "$WHICH" in
  short) run short 26 "$W/short.yaml" ;;
  long) run long 60 "" ;;
  *) run short 26 "$W/short.yaml"; run long 60 "" ;;
esac
