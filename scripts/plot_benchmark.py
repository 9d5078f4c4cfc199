#!/usr/bin/env python3
"""Plots of `tunnelsam benchmark` (thesis Fig. 8.8-8.16): every estimator's lateral, vertical,
roll, pitch and yaw against time in the local frames along the tag centreline and along the
lidar estimators' own maps; the tag-map quality (reprojection error per frame, adjacent-tag
distances, tag-to-plane distances); the centreline with the tags, its control points, the
true spine and the radii. Usage: plot_benchmark.py <benchmark output dir>."""
import csv
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

STYLE = {
    "tags": dict(color="tab:green", marker=".", linestyle="none", markersize=4, label="tags (TagSLAM-like)"),
    "window": dict(color="tab:blue", linewidth=1.0, label="lidar window"),
    "batch": dict(color="tab:orange", linewidth=1.0, label="lidar batch"),
    "truth": dict(color="black", linewidth=0.8, linestyle="--", label="ground truth"),
}


def read(path):
    if not os.path.exists(path):
        return []
    with open(path) as f:
        return list(csv.DictReader(f))


def unwrap_deg(v):
    """Removes the 360-degree jumps of an angle series (yaw about +-180)."""
    out, off = [], 0.0
    for i, x in enumerate(v):
        if i:
            d = x + off - out[-1]
            off -= 360.0 * round(d / 360.0)
        out.append(x + off)
    return out


def local_figure(rows, title, out):
    if not rows:
        return
    series = {}
    for r in rows:
        series.setdefault(r["estimator"], []).append(r)
    fields = [("y", "lateral [cm]", 100), ("z", "vertical [cm]", 100), ("roll_deg", "roll [deg]", 1),
              ("pitch_deg", "pitch [deg]", 1), ("yaw_deg", "yaw [deg]", 1)]
    fig, axes = plt.subplots(len(fields), 1, figsize=(10, 11), sharex=True)
    for ax, (key, label, scale) in zip(axes, fields):
        for name in ("truth", "window", "batch", "tags"):
            v = series.get(name)
            if not v:
                continue
            y = [scale * float(r[key]) for r in v]
            if key == "yaw_deg":
                y = unwrap_deg(y)
            ax.plot([float(r["t"]) for r in v], y, **STYLE[name])
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8, ncol=4)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def quality_figure(d, out):
    rep = read(os.path.join(d, "reprojection.csv"))
    adj = read(os.path.join(d, "adjacent_tags.csv"))
    pla = read(os.path.join(d, "tag_plane.csv"))
    fig, axes = plt.subplots(3, 1, figsize=(10, 9))
    if rep:
        t = [float(r["t"]) for r in rep]
        med = [float(r["median"]) for r in rep]
        mean = [float(r["mean"]) for r in rep]
        sd = [float(r["std"]) for r in rep]
        axes[0].fill_between(t, [float(r["min"]) for r in rep], [float(r["max"]) for r in rep],
                             color="tab:red", alpha=0.2, label="min-max")
        axes[0].fill_between(t, [m - s for m, s in zip(mean, sd)], [m + s for m, s in zip(mean, sd)],
                             color="tab:green", alpha=0.3, label="mean +- std")
        axes[0].plot(t, med, color="darkgreen", linewidth=1, label="median")
        axes[0].set_xlabel("time [s]")
        axes[0].set_ylabel("corner error [px]")
        axes[0].legend(fontsize=8)
        axes[0].set_title("reprojection error per frame (Fig. 8.8)")
    if adj:
        x = range(len(adj))
        axes[1].plot(x, [float(r["distance"]) for r in adj], "o-", label="tag map")
        tru = [float(r["true_distance"]) for r in adj]
        if all(v == v for v in tru):  # no NaN
            axes[1].plot(x, tru, "k.--", label="truth")
        axes[1].set_xlabel("adjacent pair (per side, along s)")
        axes[1].set_ylabel("distance [m]")
        axes[1].legend(fontsize=8)
        axes[1].set_title("adjacent level tags (Fig. 8.9)")
    if pla:
        axes[2].bar([r["id"] for r in pla], [1000 * float(r["distance"]) for r in pla])
        axes[2].set_xlabel("tag id")
        axes[2].set_ylabel("distance [mm]")
        axes[2].set_title("level tags to their plane (Fig. 8.10)")
        axes[2].tick_params(axis="x", labelsize=6, rotation=90)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def centreline_figure(d, out):
    rows = read(os.path.join(d, "centreline.csv"))
    radii = read(os.path.join(d, "tag_radii.csv"))
    if not rows:
        return
    kinds = {}
    for r in rows:
        kinds.setdefault(r["kind"], []).append(r)
    # The true spine only around the tags (it runs the whole tunnel).
    tags = kinds.get("tag", [])
    if tags and kinds.get("truth"):
        lo = [min(float(r[k]) for r in tags) - 3 for k in "xyz"]
        hi = [max(float(r[k]) for r in tags) + 3 for k in "xyz"]
        kinds["truth"] = [r for r in kinds["truth"]
                          if all(lo[i] <= float(r[k]) <= hi[i] for i, k in enumerate("xyz"))]
    fig, axes = plt.subplots(3, 1, figsize=(10, 10))
    for ax, (a, b, lab) in zip(axes[:2], (("x", "y", "top view"), ("x", "z", "side view"))):
        for kind, style in (("truth", dict(color="black", linestyle="--", linewidth=0.8, label="true spine")),
                            ("curve", dict(color="tab:blue", linewidth=1.5, label="tag centreline")),
                            ("control", dict(color="tab:red", marker="x", linestyle="none", label="control points")),
                            ("tag", dict(color="tab:green", marker="s", markersize=3, linestyle="none", label="tags"))):
            v = kinds.get(kind)
            if v:
                ax.plot([float(r[a]) for r in v], [float(r[b]) for r in v], **style)
        ax.set_xlabel(f"{a} (tag map, gravity-aligned) [m]")
        ax.set_ylabel(f"{b} [m]")
        ax.set_title(lab + " (Fig. 8.11)")
        ax.axis("equal")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    if radii:
        s = [float(r["s"]) for r in radii]
        axes[2].plot(s, [float(r["radius"]) for r in radii], "o", label="tag distance from centreline")
        order = sorted(range(len(s)), key=lambda i: s[i])
        axes[2].plot([s[i] for i in order], [float(radii[i]["fitted"]) for i in order], "r-",
                     label="Bernstein fit (degree 2)")
        axes[2].set_xlabel("s along the centreline [m]")
        axes[2].set_ylabel("radius [m]")
        axes[2].set_title("radius along the centreline (Fig. 8.12)")
        axes[2].legend(fontsize=8)
        axes[2].grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main():
    if len(sys.argv) != 2:
        print(__doc__)
        return 2
    d = sys.argv[1]
    local_figure(read(os.path.join(d, "local_tag_centreline.csv")),
                 "local frames along the tag centreline", os.path.join(d, "local_tag_centreline.png"))
    local_figure(read(os.path.join(d, "local_own_map.csv")),
                 "local frames along the lidar maps (tags and truth on the batch map)",
                 os.path.join(d, "local_own_map.png"))
    quality_figure(d, os.path.join(d, "map_quality.png"))
    centreline_figure(d, os.path.join(d, "centreline.png"))
    print(f"plots in {d}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
