#!/usr/bin/env python3
"""A sphere settling midway between two walls against Faxen's correction.

Runs cases/validation/sphere_settling_walls.toml through `psc-lbm run` at
several resolutions (cells per diameter; the gap H = 4 d, so k = a / l = 0.25)
and periods of the box in x and z (in gaps), each with --set overrides of
cells_across, the lattice velocity (tau 1), the box, the body force that
cancels the mean flow, and the steps (0.8 H^2 / nu: the fall is steady from
about 0.4), reads particles.csv and prints the terminal velocity (the mean of
the last fifth) against U_Stokes (1 - 1.004 k + 0.418 k^3 + 0.21 k^4
- 0.169 k^5). Writes sphere_settling.csv into OUT.

Usage: sphere_settling.py --bin PSC_LBM --out OUT [--backend cuda]
                          [--cells 8,12,16] [--periods 3]
"""
import argparse
import math
import os
import sys

from case_series import HERE, column, common_args, last_windows, run_case, write_rows

CASE = os.path.join(HERE, "cases", "validation", "sphere_settling_walls.toml")
D, H = 1.0e-3, 4.0e-3  # the sphere's diameter and the gap (m)
RHO_F, RHO_P, NU, G = 1000.0, 1100.0, 3.4e-5, 9.81
U_REF = 1.6e-3  # the case's physical.velocity
TAU = 1.0


def faxen(k):
    return 1.0 - 1.004 * k + 0.418 * k**3 + 0.21 * k**4 - 0.169 * k**5


def run(args, n, periods):
    a = D / 2
    u_stokes = 2.0 / 9.0 * (RHO_P - RHO_F) * G * a * a / (RHO_F * NU)
    u_ref = u_stokes * faxen(a / (H / 2))
    dx = H / (4 * n)
    u_lb = (TAU - 0.5) * U_REF * dx / (3.0 * NU)
    length = periods * H
    v_p = math.pi / 6 * D**3
    accel = (RHO_P - RHO_F) * v_p * G / (RHO_F * (length * length * H - v_p))
    h_cells = 4 * n
    steps = int(math.ceil(0.8 * h_cells**2 * 3.0 / (TAU - 0.5) / 100.0)) * 100
    every = max(steps // 100, 10)
    out = os.path.join(args.out, f"d{n}_p{periods:g}")
    centre = f"[{length / 2!r}, {H / 2!r}, {length / 2!r}]"
    sets = [
        f"numerical.cells_across={h_cells}",
        f"numerical.lattice_velocity={u_lb!r}",
        f"physical.length={length!r}",
        f"physical.depth={length!r}",
        f"numerical.body_force=[{accel!r}, 0.0, 0.0]",
        f"numerical.steps={steps}",
        f"output.forces_every={every}",
        f"particles.placed=[{{x = {centre}, v = [0.0, 0.0, 0.0]}}]",
        f"output.slice_z={length / 2!r}",
    ]
    wall = run_case(args, CASE, out, sets, f"d = {n}, period {periods:g} H")
    if wall is None:
        return None
    vx = column(os.path.join(out, "particles.csv"), "vx_m_per_s", -1.0)
    last, before = last_windows(vx, 5)
    row = {
        "cells_per_d": n, "period_over_gap": periods, "steps": steps,
        "u_terminal_m_per_s": last, "u_faxen_m_per_s": u_ref, "u_stokes_m_per_s": u_stokes,
        "error": last / u_ref - 1.0, "drift": last / before - 1.0,
        "re": last * D / NU, "wall_s": wall,
    }
    print(
        f"d = {n:>2} cells, period {periods:g} H, {steps:>6} steps: U {last:.5e} m/s, "
        f"U / U_Stokes {last / u_stokes:.4f} (Faxen {faxen(0.25):.4f}: {100 * row['error']:+.2f} %), "
        f"last fifth vs the one before {row['drift']:+.1e}, Re {row['re']:.3f}, {wall:.0f} s",
        flush=True,
    )
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    common_args(ap)
    ap.add_argument("--periods", default="3")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    rows = []
    for periods in [float(p) for p in args.periods.split(",")]:
        for n in [int(c) for c in args.cells.split(",")]:
            r = run(args, n, periods)
            if r:
                rows.append(r)
    if rows:
        write_rows(os.path.join(args.out, "sphere_settling.csv"), rows)
    return 0 if rows else 1


if __name__ == "__main__":
    sys.exit(main())
