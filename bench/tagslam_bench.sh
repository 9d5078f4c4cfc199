#!/usr/bin/env bash
# TagSLAM benchmark (issue 7): `tunnelsam tags` on every tagslam_test case (wall time and
# peak memory of the whole process, /usr/bin/time), `tags compare` against TagSLAM's
# reference.bag where there is one, and a table next to TagSLAM's own timings on this
# machine kind (docs/TAGSLAM.md); also the processing time alone (summary.json
# time_s.processing: without reading the case — bunzip2 and the bag; TagSLAM's timings are
# "the whole processing (incremental + final batch)"). One thread; run it on an otherwise
# idle machine.
# Usage: bash bench/tagslam_bench.sh [work dir] [case ...]   (default: all cases)
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-out/tagslam_bench}
shift || true
T=${TUNNELSAM:-./build/apps/tunnelsam}  # another build: TUNNELSAM=build2/apps/tunnelsam
D=../shared/data/tagslam_test
[ -x "$T" ] || { echo "build first: bash scripts/build.sh" >&2; exit 2; }
CASES=${*:-"1 2 3 4 11 12 13 14 21 22 20"}
mkdir -p "$W"
rm -f "$W/start.time"
for n in $CASES; do
  c=test_$n
  echo "== $c" >&2
  rm -rf "$W/$c"
  /usr/bin/time -f "%e %M" -o "$W/$c.time" "$T" tags "$D/$c" --out "$W/$c" > "$W/$c.log" 2>&1 || {
    echo "$c: tunnelsam tags failed (see $W/$c.log)" >&2
    continue
  }
  if [ -f "$D/$c/reference.bag.bz2" ]; then
    "$T" tags compare "$W/$c" "$D/$c/reference.bag.bz2" > "$W/$c.compare.log" 2>&1 ||
      echo "$c: compare failed (see $W/$c.compare.log)" >&2
  fi
done
# Process start alone (loading the shared libraries of the tag binary, apps/main.cc): the
# floor under every case's wall time.
for i in 1 2 3; do /usr/bin/time -f "%e" -a -o "$W/start.time" "$T" tags --help > /dev/null; done
/usr/bin/python3 - "$W" $CASES <<'PY'
import json, os, sys
w, cases = sys.argv[1], sys.argv[2:]
tagslam = {1: (0.7, 98), 2: (4.5, 206), 3: (73.8, 235), 4: (1.2, 98), 11: (23.7, 251),
           12: (22.3, 251), 13: (11.0, 484), 14: (68.4, 590), 21: (2.5, 166), 22: (0.2, 78)}
cpu = open('/proc/cpuinfo').read().split('model name')[1].split(':')[1].splitlines()[0].strip()
print(f"machine: {cpu}, {os.cpu_count()} cores; one thread")
starts = sorted(float(x) for x in open(f"{w}/start.time").read().split())
print(f"process start (`tunnelsam tags --help`, median of {len(starts)}): {starts[len(starts) // 2]:.2f} s\n")
print("| case | frames | detections used | rig frames (ours/TagSLAM) | rig mean diff [cm] / [deg] | same, frames in >= 2 detections (n) | "
      "tags mean diff [cm] / [deg] | extrinsics [cm] / [deg] | corner RMS ours / TagSLAM [px] | "
      "wall [s] (final batch) | TagSLAM wall [s] | speed-up | processing [s] (speed-up) | "
      "peak RSS [MB] (TagSLAM) |")
print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
for n in cases:
    c = f"test_{n}"
    try:
        s = json.load(open(f"{w}/{c}/summary.json"))
        wall, rss = open(f"{w}/{c}.time").read().split()
    except (OSError, ValueError):
        print(f"| {c} | failed | | | | | | | | | | | | |")
        continue
    wall, rss = float(wall), float(rss) / 1024
    row = [c, str(s["frames"]), f"{s['accepted_detections']} / {s['detections']}"]
    try:
        cmp = json.load(open(f"{w}/{c}/compare.json"))
        b = cmp["bodies"]
        rig = b.get("rig") or next(iter(b.values()))
        b2 = cmp.get("bodies_seen_twice", {})
        rig2 = b2.get("rig") or (next(iter(b2.values())) if b2 else None)
        t, k = cmp["tags"], cmp["cameras"]
        co = cmp["corners"]
        row += [f"{rig['both']} ({rig['ours']}/{rig['reference']})",
                f"{100*rig['mean_position_diff_m']:.2f} / {rig['mean_rotation_diff_deg']:.3f}",
                (f"{100*rig2['mean_position_diff_m']:.2f} / {rig2['mean_rotation_diff_deg']:.3f} "
                 f"({rig2['both']})") if rig2 and rig2['both'] else "",
                f"{100*t['mean_position_diff_m']:.2f} / {t['mean_rotation_diff_deg']:.3f}",
                f"{100*k['mean_position_diff_m']:.2f} / {k['mean_rotation_diff_deg']:.3f}",
                f"{co['ours']['rms_px']:.4f} / {co['reference']['rms_px']:.4f}"]
    except (OSError, KeyError, StopIteration):
        row += ["no reference"] + [""] * 5
    ref = tagslam.get(int(n))
    row += [f"{wall:.2f} ({s['time_s']['final_batch']:.2f})",
            f"{ref[0]:.1f}" if ref else "aborts",
            f"{ref[0]/wall:.1f}x" if ref else "",
            # processing without reading the case (bunzip2, bag): what TagSLAM's timings cover
            (f"{proc:.2f}" + (f" ({ref[0]/proc:.1f}x)" if ref else ""))
            if (proc := s["time_s"].get("processing")) is not None else "",
            f"{rss:.0f} ({ref[1]})" if ref else f"{rss:.0f}"]
    print("| " + " | ".join(row) + " |")
    if s.get("unconstrained"):
        print(f"|  | {c}: {len(s['unconstrained'])} variables not pinned down by their factors, e.g. "
              f"{', '.join(s['unconstrained'][:3])}; covariances: {s['covariances']} |")
PY
