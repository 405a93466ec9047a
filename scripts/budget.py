#!/usr/bin/env python3
"""The x-momentum budget of a run, per window: budget.csv (output.budget_every)
averaged over windows of WINDOW steps, every term in Pa over the channel's
cross-section, or of spheres (the 3D lattice) in N over the duct's, without
the layer (src/probes.rs names the columns).

    python3 scripts/budget.py RUN_DIR [WINDOW_STEPS] [--across]

Per window: the rates of change of the fluid's and the particles' momentum
(from the first and the last row), the window means of the sources, and the
residual d(P_f + P_p)/dt - (inlet + outlet - walls + layer + body - held +
contacts), which is the sampling error of the means (the sum closes exactly
step by step: tests/budget.rs). Settled means dP_p/dt and dP_f/dt near zero:
then dp + flux_inlet - flux_outlet ~ inlet + outlet = walls - layer - body +
held - contacts. --across adds the particles' distribution across the channel
(across.csv) at the last row: area (of spheres volume) fraction, particle and
fluid u_x per band.
Standard library only.
"""
import csv
import sys


def rows(path):
    with open(path) as f:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]


TERMS = ["inlet", "outlet", "walls", "layer", "body", "hydrodynamic", "held", "contacts",
         "hydro_inlet"]
STRESSES = ["dp_pa", "flux_inlet_pa", "flux_outlet_pa"]


def main(argv):
    args = [a for a in argv if not a.startswith("--")]
    if not args:
        sys.exit(__doc__)
    run = args[0]
    b = rows(f"{run}/budget.csv")
    if len(b) < 2:
        sys.exit(f"{run}/budget.csv has {len(b)} rows: need two or more")
    # forces in Pa (2D) or N (spheres), momenta in Pa s or N s
    unit = "_pa" if "fluid_momentum_pa_s" in b[0] else "_n"
    terms = [t for t in TERMS if t + unit in b[0]]
    sources = [t + unit for t in terms] + STRESSES
    every = b[1]["step"] - b[0]["step"]
    window = int(args[1]) if len(args) > 1 else int(every * max(1, (len(b) - 1) // 10))
    per = max(1, round(window / every))
    head = ["steps", "dPf/dt", "dPp/dt"] + terms + [s[:-3] for s in STRESSES] + ["residual"]
    print(" ".join(f"{h[:10]:>10}" for h in head))
    for a in range(0, len(b) - per, per):
        w = b[a:a + per + 1]
        dt = w[-1]["time_s"] - w[0]["time_s"]
        dpf = (w[-1][f"fluid_momentum{unit}_s"] - w[0][f"fluid_momentum{unit}_s"]) / dt
        dpp = (w[-1][f"particle_momentum{unit}_s"] - w[0][f"particle_momentum{unit}_s"]) / dt
        m = {s: sum(r[s] for r in w[1:]) / per for s in sources}
        t = {n: m.get(n + unit, 0.0) for n in TERMS}
        res = dpf + dpp - (t["inlet"] + t["outlet"] - t["walls"] + t["layer"]
                           + t["body"] - t["held"] + t["contacts"])
        label = f"{int(w[0]['step'])}-{int(w[-1]['step'])}"
        vals = [dpf, dpp] + [m[s] for s in sources] + [res]
        print(f"{label:>10} " + " ".join(f"{v:10.4g}" for v in vals))
    if "--across" in argv:
        a = rows(f"{run}/across.csv")
        last = a[-1]["step"]
        print(f"\nacross the channel at step {int(last)}:")
        fraction = "area_fraction" if "area_fraction" in a[0] else "volume_fraction"
        print(f"{'y_m':>10} {'particles':>10} {fraction[:-4]:>10} {'u_p m/s':>10} {'u_f m/s':>10} {'slip m/s':>10}")
        for r in (r for r in a if r["step"] == last):
            slip = r["particle_ux_m_per_s"] - r["fluid_ux_m_per_s"]
            print(f"{r['y_m']:10.4g} {int(r['particles']):10d} {r[fraction]:10.4f} "
                  f"{r['particle_ux_m_per_s']:10.4g} {r['fluid_ux_m_per_s']:10.4g} {slip:10.3g}")


if __name__ == "__main__":
    main(sys.argv[1:])
