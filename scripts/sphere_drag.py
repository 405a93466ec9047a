#!/usr/bin/env python3
"""Drag of a fixed sphere at Re 1, 10 and 100 against Schiller & Naumann.

Runs cases/validation/sphere_drag.toml through `psc-lbm run` at several
resolutions (cells per diameter), each with --set overrides of the viscosity
(Re = U d / nu), cells_across (10 d across the periodic section), the lattice
velocity (tau held per Re: diffusive scaling) and the steps (flow-throughs of
the 24 d lattice), reads forces.csv and prints C_D = 2 F_x / (rho U^2 pi d^2/4)
averaged over the last tenth of the run, its change over the tenth before
(the settling left), and its error against C_D = 24/Re (1 + 0.15 Re^0.687).
Writes sphere_drag.csv into OUT.

Usage: sphere_drag.py --bin PSC_LBM --out OUT [--backend cuda] [--cells 8,12,16]
                      [--re 1,10,100] [--flow-throughs 3] [--tau T]
                      [--collision bgk|trt] [--precision f32|f64] [--section 10]
"""
import argparse
import math
import os
import sys

from case_series import HERE, column, common_args, last_windows, run_case, write_rows

CASE = os.path.join(HERE, "cases", "validation", "sphere_drag.toml")
D, U, RHO = 1.0e-3, 0.1, 1000.0  # the case's sphere, inlet velocity, density
LENGTH_D = 24.0  # the lattice's length in diameters
# tau held per Reynolds number (nu_lb = (tau - 1/2) / 3), so that the
# resolution alone changes between the rows of one Re; the lattice velocity
# follows, U_lb = Re nu_lb / n. Re 1 at tau 1, Re 10 at 0.65, Re 100 at 0.55
# (at 0.53 BGK goes unstable at the inlet; at 0.55 it needs d >= 16 for Mach).
TAU = {1.0: 1.0, 10.0: 0.65, 100.0: 0.55}


def schiller_naumann(re):
    return 24.0 / re * (1.0 + 0.15 * re**0.687)


def run(args, re, n):
    tau = args.tau or TAU.get(re, 0.65)
    nu_lb = (tau - 0.5) / 3.0
    u_lb = re * nu_lb / n
    flow_through = LENGTH_D * n / u_lb
    steps = int(math.ceil(args.flow_throughs * flow_through / 100.0)) * 100
    every = max(steps // 200, 10)
    out = os.path.join(args.out, f"re{re:g}_d{n}_w{args.section:g}_{args.collision}_{args.precision}")
    w = args.section * D  # the periodic section's side (m)
    placed = f"[{{x = [{8 * D!r}, {w / 2!r}, {w / 2!r}], motion = \"fixed\"}}]"
    sets = [
        f"physical.viscosity={U * D / re!r}",
        f"numerical.cells_across={round(args.section * n)}",
        f"physical.width={w!r}",
        f"physical.depth={w!r}",
        f"particles.placed={placed}",
        f"output.slice_z={w / 2!r}",
        f"numerical.lattice_velocity={u_lb!r}",
        f"numerical.steps={steps}",
        f"output.forces_every={every}",
        f"numerical.collision=\"{args.collision}\"",
        f"numerical.precision=\"{args.precision}\"",
    ]
    wall = run_case(args, CASE, out, sets, f"Re {re:g}, d = {n}")
    if wall is None:
        return None
    fx = column(os.path.join(out, "forces.csv"), "hydro_fx_n")
    last, before = last_windows(fx, 10)
    cd = 2.0 * last / (RHO * U * U * math.pi * D * D / 4.0)
    ref = schiller_naumann(re)
    row = {
        "re": re, "cells_per_d": n, "section_d": args.section, "tau": tau, "collision": args.collision,
        "precision": args.precision, "u_lb": u_lb, "steps": steps,
        "cd": cd, "cd_sn": ref, "error": cd / ref - 1.0,
        "drift": last / before - 1.0, "wall_s": wall,
    }
    print(
        f"Re {re:>5g}  d = {n:>2} cells  section {args.section:g} d  {args.collision} {args.precision} tau {tau:.3f}  U_lb {u_lb:.4f}  {steps:>7} steps: "
        f"C_D {cd:.4f} (Schiller-Naumann {ref:.4f}, {100 * row['error']:+.2f} %), "
        f"last tenth vs the one before {row['drift']:+.1e}, {wall:.0f} s",
        flush=True,
    )
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    common_args(ap)
    ap.add_argument("--re", default="1,10,100")
    ap.add_argument("--flow-throughs", type=float, default=3.0)
    ap.add_argument("--section", type=float, default=10.0, help="the periodic section's side in diameters")
    ap.add_argument("--tau", type=float, default=None, help="instead of the one per Re")
    ap.add_argument("--collision", default="bgk")
    ap.add_argument("--precision", default="f32", help="the CUDA engine's (the CPU's is f64)")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    rows = []
    for re in [float(r) for r in args.re.split(",")]:
        for n in [int(c) for c in args.cells.split(",")]:
            r = run(args, re, n)
            if r:
                rows.append(r)
    if rows:
        write_rows(os.path.join(args.out, "sphere_drag.csv"), rows)
    return 0 if rows else 1


if __name__ == "__main__":
    sys.exit(main())
