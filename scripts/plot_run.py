#!/usr/bin/env python3
"""Draws the profiles and the probes of one run folder of `psc-lbm run`:

  RUN/profiles.png   u_x(y) at each cross-section of output.profiles_at, last step
                     solid, earlier output steps faint
  RUN/probes.png     pressure drop (inlet to outlet) and centre-line u_x at each
                     cross-section against time (output.probes_every)

Usage: scripts/plot_run.py RUN [RUN ...]    (python with numpy and matplotlib:
       "$(scripts/py-venv)" scripts/plot_run.py out/poiseuille)
Reads the CSV headers with units (time_s, dp_pa, ...) and those of earlier
versions (time, dp, ...).
"""
import os
import re
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

plt.rcParams.update({"font.size": 11, "legend.fontsize": 9.5})


def read(path):
    """A CSV of psc-lbm as a structured array, column names without their unit."""
    v = np.atleast_1d(np.genfromtxt(path, delimiter=",", names=True))
    v.dtype.names = tuple(re.sub(r"_(s|m|pa|m_per_s)$", "", n) for n in v.dtype.names)
    return v


def profiles(run):
    path = os.path.join(run, "profiles.csv")
    if not os.path.exists(path):
        return None
    v = read(path)
    steps = np.unique(v["step"])
    fig, ax = plt.subplots(figsize=(7, 5), constrained_layout=True)
    xs = np.unique(v["x"])
    for k, x in enumerate(xs):
        c = plt.cm.plasma(k / max(1, len(xs) - 1) * 0.85)
        for s in steps:
            r = v[(v["x"] == x) & (v["step"] == s)]
            last = s == steps[-1]
            ax.plot(r["ux"], r["y"] * 1e3, color=c, lw=1.4 if last else 0.6, alpha=1 if last else 0.3,
                    label=f"x = {x * 1e3:.2f} mm" if last else None)
    t = v["time"][v["step"] == steps[-1]][0]
    ax.set_xlabel("u_x (m/s)")
    ax.set_ylabel("y (mm)")
    ax.set_title(f"{os.path.basename(os.path.normpath(run))}: u_x(y) at step {int(steps[-1])} (t = {t * 1e3:.3g} ms)"
                 + (", earlier steps faint" if len(steps) > 1 else ""))
    ax.legend(title="cross-section")
    out = os.path.join(run, "profiles.png")
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def probes(run):
    path = os.path.join(run, "probes.csv")
    if not os.path.exists(path):
        return None
    v = read(path)
    t = v["time"] * 1e3
    fig, (a, b) = plt.subplots(2, 1, figsize=(9, 6), sharex=True, constrained_layout=True)
    a.plot(t, v["dp"], "k-", lw=1)
    a.set_ylabel("pressure drop (Pa)")
    a.set_title(f"{os.path.basename(os.path.normpath(run))}: probes")
    cols = [n for n in v.dtype.names if n.startswith("u_centre_")]
    # the cross-sections are output.profiles_at in order; profiles.csv has their x
    prof = os.path.join(run, "profiles.csv")
    xs = list(dict.fromkeys(read(prof)["x"])) if os.path.exists(prof) else []
    for k, n in enumerate(cols):
        i = int(n.rsplit("_", 1)[-1])
        where = f"x = {xs[i] * 1e3:.2f} mm" if i < len(xs) else f"output.profiles_at[{i}]"
        b.plot(t, v[n], lw=1, color=plt.cm.plasma(k / max(1, len(cols) - 1) * 0.85), label=where)
    b.set_ylabel("centre-line u_x (m/s)")
    b.set_xlabel("t (ms)")
    if cols:
        b.legend(title="cross-section")
    out = os.path.join(run, "probes.png")
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    for run in sys.argv[1:]:
        made = [p for p in (profiles(run), probes(run)) if p]
        if not made:
            print(f"{run}: no profiles.csv or probes.csv", file=sys.stderr)
        for p in made:
            print(f"wrote {p}")


if __name__ == "__main__":
    main()
