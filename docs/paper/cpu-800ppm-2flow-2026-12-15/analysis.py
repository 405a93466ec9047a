#!/usr/bin/env python3
"""The 800 ppm four-way run over two flow-throughs (fourway_163_long.toml, CPU f64)
against the fluid-only reference of session 4 (one flow-through, its ringing fitted
out): pressure drop and centre-line velocity, as a window mean and as the constant
of a damped cosine (scripts/paper_report.py, damped_fit).
Run from the repository root: target/py-venv/bin/python docs/paper/cpu-800ppm-2flow-2026-12-15/analysis.py [PROBES]"""
import math
import os
import sys

import numpy as np

here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(here, "..", "..", "..", "scripts"))
from paper_report import damped_fit  # noqa: E402

p0 = 4 * 4000 * math.sqrt(3)  # quarter-wave period 4 L / c_s, steps
grid = np.linspace(0.5 * p0, 2.5 * p0, 81)
# argument: another four-way run's probes.csv of the same schedule (default: this
# folder's 800 ppm run; docs/paper/cpu-314ppm-2flow-2026-12-15 uses it for 64 particles)
probes = sys.argv[1] if len(sys.argv) > 1 else os.path.join(here, "fourway_163_long_probes.csv")
L = np.genfromtxt(probes, delimiter=",", names=True)
R = np.genfromtxt(os.path.join(here, "..", "cpu-800ppm-2026-12-14", "logs", "fluid_ref_probes.csv"), delimiter=",", names=True)


def win(d, lo, hi, col="dp"):
    m = (d["step"] >= lo) & (d["step"] <= hi)
    return d["step"][m].astype(float), d[col][m]


rc = damped_fit(*win(R, 43933, 83866), grid)
print("reference, steps 43933-83866: fit c = %.4f Pa (period %.0f, decay time %.0f, amplitude %.3f, rms %.4f)" % rc)
last = L["step"][-1]
for lo, hi, what in [(43933, 83866, "second half of the first flow-through"), (83866, last, "second flow-through"),
                     (123799, last, "second half of the second flow-through")]:
    t, y = win(L, lo, hi)
    f = damped_fit(t, y, grid)
    print(f"four-way, {what} ({lo}-{hi:.0f}): mean {y.mean():.4f} Pa ({(y.mean() - rc[0]) / rc[0] * 100:+.2f} %), "
          f"fit {f[0]:.4f} Pa ({(f[0] - rc[0]) / rc[0] * 100:+.2f} %; period {f[1]:.0f}, decay {f[2]:.0f}, amplitude {f[3]:.3f}, rms {f[4]:.4f})")
for k, x in enumerate([0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5]):
    col = f"u_centre_{k}"
    r = damped_fit(*win(R, 43933, 83866, col), grid)[0]
    t, y = win(L, 83866, last, col)
    f = damped_fit(t, y, grid)[0]
    print(f"centre u at {x} mm: reference {r:.5f} m/s, four-way (second flow-through) fit {f:.5f} ({(f - r) / r * 100:+.3f} %), "
          f"mean {y.mean():.5f} ({(y.mean() - r) / r * 100:+.3f} %)")
