#!/usr/bin/env python3
"""H100 runs of 2026-12-15 against the CPU f64 runs (sessions 4-6), from the
probes (pressure drop and centre-line velocity every 500 steps):
 1. the fluid-only paper channel: GPU f64, GPU f32 storing f (the kernels before
    this session), GPU f32 storing f - w (now), each against the CPU f64 run;
 2. the sweep's 163- and 600-particle four-way runs (f32, f - w, two flow-throughs)
    against the sweep's own fluid-only run, and the 163-particle one against the
    CPU f64 run of the same case (docs/paper/cpu-800ppm-2flow-2026-12-15).
Window means and the constant of a damped cosine (scripts/paper_report.py,
damped_fit). Run from the repository root:
  target/py-venv/bin/python docs/paper/gpu-h100-2026-12-15/compare.py"""
import math
import os
import sys

import numpy as np

here = os.path.dirname(os.path.abspath(__file__))
paper = os.path.join(here, "..")
sys.path.insert(0, os.path.join(paper, "..", "..", "scripts"))
from paper_report import damped_fit  # noqa: E402

p0 = 4 * 4000 * math.sqrt(3)  # quarter-wave period 4 L / c_s, steps
grid = np.linspace(0.3 * p0, 2.5 * p0, 111)


def load(*p):
    return np.genfromtxt(os.path.join(*p), delimiter=",", names=True)


def win(d, lo, hi, col):
    m = (d["step"] >= lo) & (d["step"] <= hi)
    return d["step"][m].astype(float), d[col][m]


cols = [("dp", "pressure drop", "Pa"), ("u_centre_0", "centre u 0.5 mm", "m/s"), ("u_centre_6", "centre u 3.5 mm", "m/s")]
cpu = load(paper, "cpu-800ppm-2026-12-14", "logs", "fluid_ref_probes.csv")
print("1. fluid-only channel (83 866 steps) against the CPU f64 run")
for name, f in [("GPU f64", "fluid_ref_f64.csv"), ("GPU f32, f stored", "fluid_ref_f32_f_stored.csv"),
                ("GPU f32, f - w stored", "fluid_ref_f32_centred.csv")]:
    d = load(here, "probes", f)
    n = min(len(d), len(cpu))
    worst = max(np.abs(d["dp"][:n] / cpu["dp"][:n] - 1).max(), 0)
    print(f"  {name}: largest pointwise relative difference of the pressure drop {worst:.1e}")
    for lo, hi in [(4000, 50000), (41933, 83866)]:
        for col, what, unit in cols:
            t, y = win(d, lo, hi, col)
            tb, yb = win(cpu, lo, hi, col)
            g, gb = damped_fit(t, y, grid), damped_fit(tb, yb, grid)
            print(f"    steps {lo}-{hi} {what:16s} mean {y.mean():.5f} {unit} ({(y.mean() / yb.mean() - 1) * 100:+.3f} %), "
                  f"fit {g[0]:.5f} ({(g[0] / gb[0] - 1) * 100:+.3f} %), period {g[1]:.0f} (CPU {gb[1]:.0f}), "
                  f"decay {g[2]:.0f} (CPU {gb[2]:.0f})")
print()
print("2. sweep, four-way, two flow-throughs (163 732 steps), f32 with f - w stored")
ref = load(here, "probes", "sweep_fluid.csv")
long_cpu = load(paper, "cpu-800ppm-2flow-2026-12-15", "fourway_163_long_probes.csv")
for name, f in [("163 particles (800 ppm)", "sweep_fourway_163.csv"), ("600 particles (2945 ppm)", "sweep_fourway_600.csv")]:
    d = load(here, "probes", f)
    last = d["step"][-1]
    for lo, hi, what in [(83866, last, "second flow-through"), (123799, last, "second half of it")]:
        t, y = win(d, lo, hi, "dp")
        tr, yr = win(ref, lo, hi, "dp")
        g, gr = damped_fit(t, y, grid), damped_fit(tr, yr, grid)
        line = (f"  {name}, {what}: pressure drop mean {y.mean():.4f} Pa ({(y.mean() / yr.mean() - 1) * 100:+.2f} % against the "
                f"fluid-only run's {yr.mean():.4f}), fit {g[0]:.4f} ({(g[0] / gr[0] - 1) * 100:+.2f} % against {gr[0]:.4f})")
        if f == "sweep_fourway_163.csv":
            tc, yc = win(long_cpu, lo, hi, "dp")
            gc = damped_fit(tc, yc, grid)
            line += f"; CPU f64 same run: mean {yc.mean():.4f}, fit {gc[0]:.4f}"
        print(line)
    ch = []
    for k in range(7):
        col = f"u_centre_{k}"
        g = damped_fit(*win(d, 83866, last, col), grid)[0]
        gr = damped_fit(*win(ref, 83866, last, col), grid)[0]
        ch.append((g / gr - 1) * 100)
    print(f"  {name}, centre u, second flow-through (fit) against the fluid-only run, 0.5 .. 3.5 mm: "
          + ", ".join(f"{c:+.3f}" for c in ch) + " %")
