#!/usr/bin/env python3
"""The four-way effect at 5 and 10 cells per particle diameter, one flow-through
after insertion, from the probes: four-way against the fluid-only run of the same
resolution, centre velocity at the last probe row (0.5 .. 3.5 mm), pressure drop
over the second half of the run after insertion (mean, and the constant of a
damped cosine, scripts/paper_report.py damped_fit). 5 cells: the main runs
fourway_64 and fluid_ref (the same cases as res_5_*); 10 cells: res_10_*.
Run from the repository root:
  target/py-venv/bin/python docs/paper/gpu-h100-2026-12-15/res10/resolution.py"""
import math
import os
import sys

import numpy as np

here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(here, "..", "..", "..", "..", "scripts"))
from paper_report import damped_fit  # noqa: E402


def load(*p):
    return np.genfromtxt(os.path.join(*p), delimiter=",", names=True)


up = os.path.join(here, "..", "probes")
rows = []
for c, a, r in [(5, load(up, "fourway_64.csv"), load(up, "fluid_ref_f32_centred.csv")),
                (10, load(here, "res_10_fourway_probes.csv"), load(here, "res_10_fluid_probes.csv"))]:
    ch = [(a[f"u_centre_{k}"][-1] / r[f"u_centre_{k}"][-1] - 1) * 100 for k in range(7)]
    ins, end = 4000 * c // 5, a["step"][-1]
    lo = ins + (end - ins) / 2
    m, mr = a["step"] >= lo, r["step"] >= lo
    p0 = 4 * 4000 * c / 5 * math.sqrt(3)  # quarter-wave period in steps at this resolution
    grid = np.linspace(0.3 * p0, 2.5 * p0, 111)
    fa = damped_fit(a["step"][m].astype(float), a["dp"][m], grid)
    fr = damped_fit(r["step"][mr].astype(float), r["dp"][mr], grid)
    print(f"{c:2d} cells: centre u change at the last probe row (step {end:.0f}), 0.5 .. 3.5 mm: "
          + " ".join(f"{x:+.3f}" for x in ch) + f" % (mean {np.mean(ch):+.3f} %); pressure drop, steps {lo:.0f}-{end:.0f}: "
          f"mean {(a['dp'][m].mean() / r['dp'][mr].mean() - 1) * 100:+.3f} %, fit {(fa[0] / fr[0] - 1) * 100:+.3f} % "
          f"({fa[0]:.4f} against {fr[0]:.4f} Pa)")
    rows.append((c, np.mean(ch) / 100, a["dp"][m].mean() / r["dp"][mr].mean() - 1, fa[0] / fr[0] - 1))
# the same columns as scripts/paper_report.py's resolution.csv
with open(os.path.join(here, "resolution_5_10.csv"), "w") as fh:
    fh.write("cells_per_diameter,centre_change,pressure_drop_change,pressure_drop_change_fit\n")
    for row in rows:
        fh.write("%d,%.6g,%.6g,%.6g\n" % row)
