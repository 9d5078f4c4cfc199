#!/usr/bin/env python3
"""Plots of `tunnelsam tags compare`: for every <dir>/compare_<body>.csv (per frame: our and
TagSLAM's position, position and rotation difference) writes compare_<body>.png: the two
trajectories seen from above and from the side, and the differences against time. Needs
Debian's python3-matplotlib and python3-numpy."""
import glob
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def plot(path):
    d = np.genfromtxt(path, delimiter=",", names=True)
    body = os.path.basename(path)[len("compare_"):-len(".csv")]
    if d.size < 2:
        print(f"{path}: fewer than two common frames, no plot")
        return
    t = d["t"] - d["t"][0]
    fig = plt.figure(figsize=(11, 8))
    for k, (a, b, la, lb) in enumerate([("x", "y", "x [m]", "y [m]"), ("x", "z", "x [m]", "z [m]")]):
        ax = fig.add_subplot(2, 2, k + 1)
        ax.plot(d[a + "_ref"], d[b + "_ref"], lw=2, color="0.7", label="TagSLAM")
        ax.plot(d[a], d[b], lw=0.8, color="C0", label="tunnelsam")
        ax.set_xlabel(la)
        ax.set_ylabel(lb)
        ax.axis("equal")
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    ax = fig.add_subplot(2, 2, 3)
    ax.plot(t, 100 * d["position_diff_m"], lw=0.8)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("position difference [cm]")
    ax.grid(alpha=0.3)
    ax = fig.add_subplot(2, 2, 4)
    ax.plot(t, d["rotation_diff_deg"], lw=0.8, color="C1")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("rotation difference [deg]")
    ax.grid(alpha=0.3)
    fig.suptitle(f"body {body}: tunnelsam against TagSLAM's reference.bag "
                 f"(mean {100 * d['position_diff_m'].mean():.2f} cm, "
                 f"{d['rotation_diff_deg'].mean():.3f} deg)")
    fig.tight_layout()
    fig.savefig(path[:-4] + ".png", dpi=100)
    plt.close(fig)


def main(directory):
    files = sorted(glob.glob(f"{directory}/compare_*.csv"))
    if not files:
        raise SystemExit(f"{directory}: no compare_*.csv")
    for f in files:
        plot(f)


if __name__ == "__main__":
    main(sys.argv[1])
