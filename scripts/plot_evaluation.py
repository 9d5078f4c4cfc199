#!/usr/bin/env python3
"""Plots of `tunnelsam evaluate`: reads <dir>/errors.csv, writes errors.png (axial and
cross-section errors in A(s), and the true arc length, against time) and attitude.png (roll,
pitch, yaw errors in G(s) against time); the window's restarts (<dir>/summary.json) are
dashed lines. Needs Debian's python3-matplotlib and python3-numpy."""
import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def main(directory):
    d = np.genfromtxt(f"{directory}/errors.csv", delimiter=",", names=True)
    if d.size == 0:
        raise SystemExit(f"{directory}/errors.csv: no rows")
    t = d["t"] - d["t"][0]
    try:
        with open(f"{directory}/summary.json") as f:
            restarts = [r["relocalised_at_s"] - d["t"][0] for r in json.load(f).get("restarts", [])
                        if r.get("relocalised_at_s") is not None]
    except (OSError, ValueError, KeyError, TypeError):
        restarts = []

    def mark(axes):
        for a in axes:
            for i, r in enumerate(restarts):
                a.axvline(r, color="red", ls="--", lw=0.8, label="restart" if i == 0 else None)
        if restarts:
            axes[0].legend(loc="best", fontsize=8)

    fig, ax = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
    for a, key, label in zip(ax, ["axial", "y", "z"], ["axial", "lateral y", "vertical z"]):
        a.plot(t, 100 * d[key], lw=1)
        a.set_ylabel(f"{label} [cm]")
        a.grid(alpha=0.3)
    ax[3].plot(t, d["s_true"], lw=1, color="gray")
    ax[3].set_ylabel("true s [m]")
    ax[3].grid(alpha=0.3)
    ax[-1].set_xlabel("time [s]")
    ax[0].set_title("position error in the tunnel frame A(s)")
    mark(ax)
    fig.tight_layout()
    fig.savefig(f"{directory}/errors.png", dpi=110)
    fig, ax = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    for a, key in zip(ax, ["roll_deg", "pitch_deg", "yaw_deg"]):
        a.plot(d["t"] - d["t"][0], d[key], lw=1)
        a.set_ylabel(key.replace("_deg", " [deg]"))
        a.grid(alpha=0.3)
    ax[-1].set_xlabel("time [s]")
    ax[0].set_title("attitude error in G(s)")
    mark(ax)
    fig.tight_layout()
    fig.savefig(f"{directory}/attitude.png", dpi=110)


if __name__ == "__main__":
    if len(sys.argv) != 2:
        raise SystemExit("usage: plot_evaluation.py <evaluation dir>")
    main(sys.argv[1])
