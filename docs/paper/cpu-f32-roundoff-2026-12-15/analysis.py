#!/usr/bin/env python3
"""The fluid-only reference of the paper channel (fluid_ref.toml) with f32
round-off emulated in the CPU engine (emulation.patch) against the f64 run of
session 4: pressure drop and centre-line velocity, as window means and as the
constant of a damped cosine (scripts/paper_report.py, damped_fit); figure dp.png.
Run from the repository root: target/py-venv/bin/python docs/paper/cpu-f32-roundoff-2026-12-15/analysis.py"""
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(here, "..", "..", "..", "scripts"))
from paper_report import damped_fit  # noqa: E402

p0 = 4 * 4000 * math.sqrt(3)  # quarter-wave period 4 L / c_s, steps
grid = np.linspace(0.3 * p0, 2.5 * p0, 111)
runs = [("f64 (session 4)", os.path.join(here, "..", "cpu-800ppm-2026-12-14", "logs", "fluid_ref_probes.csv")),
        ("f32, f stored (as the GPU kernels)", os.path.join(here, "fluid_ref_f32_probes.csv")),
        ("f32, f - w stored (zero-centred)", os.path.join(here, "fluid_ref_zc_probes.csv"))]
runs = [(k, np.genfromtxt(p, delimiter=",", names=True)) for k, p in runs if os.path.exists(p)]
cols = [("dp", "pressure drop", "Pa"), ("u_centre_0", "centre u at 0.5 mm", "m/s"), ("u_centre_6", "centre u at 3.5 mm", "m/s")]


def win(d, lo, hi, col):
    m = (d["step"] >= lo) & (d["step"] <= hi)
    return d["step"][m].astype(float), d[col][m]


base = runs[0][1]
for lo, hi in [(4000, 50000), (41933, 83866)]:
    print(f"steps {lo}-{hi}:")
    for name, d in runs:
        if d["step"][-1] + 500 <= hi:
            continue
        for col, what, unit in cols:
            t, y = win(d, lo, hi, col)
            f = damped_fit(t, y, grid)
            tb, yb = win(base, lo, hi, col)
            fb = damped_fit(tb, yb, grid)
            print(f"  {name:36s} {what:20s} mean {y.mean():.5f} {unit} ({(y.mean() / yb.mean() - 1) * 100:+.3f} %), "
                  f"fit {f[0]:.5f} ({(f[0] / fb[0] - 1) * 100:+.3f} %), period {f[1]:.0f}, decay {f[2]:.0f}, amplitude {f[3]:.4f}")
    print()
fig, ax = plt.subplots(figsize=(8, 3.6))
for name, d in runs:
    ax.plot(d["step"], d["dp"], label=name, lw=1.2)
ax.set_xlabel("step")
ax.set_ylabel("pressure drop (Pa)")
ax.set_title("Fluid-only paper channel, 1000 x 4000, CPU engine: f64 and emulated f32 (zero-centred: to step 50000)", fontsize=10)
ax.legend(fontsize=8)
ax.grid(alpha=0.3)
fig.tight_layout()
fig.savefig(os.path.join(here, "dp.png"), dpi=110)
