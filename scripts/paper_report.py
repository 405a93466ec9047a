#!/usr/bin/env python3
"""Figures, tables and the markdown report of the paper study (issue "paper").

Reads the run folders that scripts/paper.sh writes under OUT (each with its
fields_*.h5 frames and run.log) and writes into DOC:

  fig5.png / fig5_*.csv   |u| over the channel with the particles, one-way above four-way
  fig6.png / fig6.csv     u(y) at cross-sections, one-way vs four-way vs analytic Poiseuille
                          (64 particles; the 800 ppm case as fig5_800ppm.png, fig6_800ppm.*)
  sweep.png / sweep.csv   centre-velocity and pressure-drop change against volume fraction
  resolution.csv          four-way result at 5, 10, 20 cells per particle diameter
  report.md               the numbers, with what agrees with the paper and what does not

Usage: paper_report.py OUT DOC
"""
import csv
import glob
import math
import os
import re
import sys

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def last_frame(run_dir):
    files = sorted(glob.glob(os.path.join(run_dir, "fields_*.h5")))
    return files[-1] if files else None


def load(run_dir):
    """Last frame of a run: fields, particles, attributes, and the run log."""
    path = last_frame(run_dir)
    if path is None:
        return None
    with h5py.File(path, "r") as f:
        d = {k: f.attrs[k] for k in f.attrs.keys()}
        d["rho"] = f["rho"][...]
        d["u"] = f["u"][...]
        if "particles" in f:
            g = f["particles"]
            d["px"] = g["x"][...]
            d["pr"] = g["radius"][...]
        else:
            d["px"] = np.zeros((0, 2))
            d["pr"] = np.zeros(0)
    d["dir"] = run_dir
    d["frame"] = path
    probes = os.path.join(run_dir, "probes.csv")
    d["probes"] = np.genfromtxt(probes, delimiter=",", names=True) if os.path.exists(probes) else None
    if d["probes"] is not None and d["probes"].dtype.names:
        # column names carry their units (dp_pa, time_s); older files have none
        d["probes"].dtype.names = tuple(re.sub(r"_(s|pa|m_per_s)$", "", n) for n in d["probes"].dtype.names)
    log = os.path.join(run_dir, "run.log")
    d["log"] = open(log).read() if os.path.exists(log) else ""
    # a run resumed from its checkpoint (scripts/paper.sh) logs one "ran" line per part
    parts = re.findall(r"ran (\d+) steps .* in ([0-9.]+) s: ([0-9.]+) MLUPS", d["log"])
    # MLUPS x seconds is each part's count of fluid updates (one-way runs update the
    # fluid only up to insertion, so their steps are not the count)
    d["wall_s"] = sum(float(p[1]) for p in parts) if parts else float("nan")
    d["mlups"] = sum(float(p[2]) * float(p[1]) for p in parts) / d["wall_s"] if parts and d["wall_s"] > 0 else float("nan")
    m = re.search(r"engine: (.*)", d["log"])
    d["engine"] = m.group(1).strip() if m else "?"
    return d


def scalar(d, k):
    v = d[k]
    return float(v[()] if hasattr(v, "shape") else v)


def geometry(d):
    ny, nx = d["rho"].shape
    dx = scalar(d, "dx")
    return nx, ny, dx


def centre_profile(d, x_m):
    nx, ny, dx = geometry(d)
    col = min(nx - 1, max(0, int(round(x_m / dx - 0.5))))
    return d["u"][:, col, 0]


def pressure_drop(d):
    """Cross-section mean pressure at the inlet minus the outlet (Pa): p = c_s^2 rho."""
    dx, dt = scalar(d, "dx"), scalar(d, "dt")
    cs2 = (dx / dt) ** 2 / 3.0
    rho = d["rho"]
    return (rho[:, 1].mean() - rho[:, -2].mean()) * cs2


def pct(v, digits):
    """A fraction as a signed percentage, or n/a (too short a window to fit)."""
    return f"{v * 100:+.{digits}f} %" if np.isfinite(v) else "n/a"


def insert_step(d):
    case = d["case"].decode() if isinstance(d["case"], bytes) else str(d["case"])
    m = re.search(r"^insert_after = (\d+)", case, re.M)
    return int(m.group(1)) if m else 0


def dp_window(d):
    """(steps, pressure drop) of probes.csv over the second half of the run after
    the particles were inserted, or None without probes."""
    p = d.get("probes")
    if p is None or p.size < 4:
        return None
    steps = np.atleast_1d(p["step"]).astype(float)
    start = insert_step(d)
    sel = steps >= start + (steps.max() - start) / 2
    return steps[sel], np.atleast_1d(p["dp"])[sel]


def dp_mean(d):
    """Pressure drop (Pa) averaged over the second half of the run after the
    particles were inserted (probes.csv). The channel rings: the velocity inlet
    is a closed end and the pressure outlet an open one, so its slowest acoustic
    mode is a quarter wave of period 4 L / c_s (about 28 000 steps at 1000 x 4000),
    and the particles' insertion kicks it hard at high loading. A window of a
    non-whole number of periods keeps part of that ringing (see dp_fit).
    Falls back to the last frame without probes."""
    w = dp_window(d)
    if w is None:
        return pressure_drop(d), 1
    return float(np.mean(w[1])), len(w[1])


def damped_fit(t, y, periods):
    """Least-squares fit y = c + exp(-k t) (a cos w t + b sin w t) over a grid of
    periods and decay rates (linear in c, a, b). Returns (c, period, decay time,
    amplitude, rms residual)."""
    t = t - t[0]
    best = None
    for period in periods:
        w = 2 * np.pi / period
        for k in np.concatenate([[0.0], 1.0 / (period * np.geomspace(0.1, 100.0, 40))]):
            e = np.exp(-k * t)
            a = np.stack([np.ones_like(t), e * np.cos(w * t), e * np.sin(w * t)], 1)
            coef = np.linalg.lstsq(a, y, rcond=None)[0]
            r = float(np.sum((a @ coef - y) ** 2))
            if best is None or r < best[0]:
                best = (r, coef, period, k)
    r, coef, period, k = best
    return float(coef[0]), period, (1.0 / k if k > 0 else math.inf), float(np.hypot(coef[1], coef[2])), math.sqrt(r / len(t))


def dp_fit(d):
    """Pressure drop (Pa) with the ringing fitted out: the constant of a damped
    cosine fitted to the same window as dp_mean, over periods from 0.5 to 2.5
    times the quarter-wave period 4 nx sqrt(3) steps. Needs about one period in
    the window; returns None without probes or when the window is shorter."""
    w = dp_window(d)
    if w is None:
        return None
    nx = geometry(d)[0]
    p0 = 4 * nx * math.sqrt(3)
    t, y = w
    if t[-1] - t[0] < 0.8 * p0 or np.ptp(y) < 1e-9 * max(1.0, abs(y).max()):
        return (float(np.mean(y)), p0, math.inf, 0.0, 0.0) if t[-1] - t[0] >= 0.8 * p0 else None
    return damped_fit(t, y, np.linspace(0.5 * p0, 2.5 * p0, 81))


def dp_change(four, ref):
    """Relative pressure-drop change of a run against its fluid-only reference:
    (by the window means, by the fitted constants or nan when either window is
    too short to fit)."""
    f4, fr = dp_fit(four), dp_fit(ref)
    mean = (dp_mean(four)[0] - dp_mean(ref)[0]) / dp_mean(ref)[0]
    return mean, ((f4[0] - fr[0]) / fr[0] if f4 and fr else math.nan)


def fractions(d):
    nx, ny, dx = geometry(d)
    area = nx * ny * dx * dx
    vf = float(np.sum(math.pi * d["pr"] ** 2) / area)
    case = d["case"].decode() if isinstance(d["case"], bytes) else str(d["case"])
    rho_p = float(re.search(r"^density = ([0-9.eE+-]+)", case.split("[particles]")[-1], re.M).group(1)) if "[particles]" in case else 0.0
    rho_f = scalar(d, "rho_ref")
    return vf, vf * rho_p / rho_f


def analytic(d, y):
    """Poiseuille profile of the case's mean velocity, y in m."""
    nx, ny, dx = geometry(d)
    w = ny * dx
    umean = scalar(d, "u_mean_lb") * dx / scalar(d, "dt")
    return 6.0 * umean * y * (w - y) / w**2


def compare(one, four, xs):
    """Centre and wall-side change of four-way against one-way at each x."""
    nx, ny, dx = geometry(one)
    rows = []
    jc = ny // 2
    jw = int(round(0.1 * ny))  # a tenth of the width from the wall
    for x in xs:
        a, b = centre_profile(one, x), centre_profile(four, x)
        rows.append((x, a[jc], b[jc], (b[jc] - a[jc]) / a[jc], a[jw], b[jw], (b[jw] - a[jw]) / a[jw]))
    return rows


def fig5(one, four, path):
    fig, axes = plt.subplots(2, 1, figsize=(10, 5.6), constrained_layout=True)
    vmax = max(np.hypot(one["u"][..., 0], one["u"][..., 1]).max(), np.hypot(four["u"][..., 0], four["u"][..., 1]).max())
    for ax, d, name in zip(axes, (one, four), ("one-way", "four-way")):
        nx, ny, dx = geometry(d)
        mag = np.hypot(d["u"][..., 0], d["u"][..., 1])
        step = max(1, nx // 1000)
        im = ax.imshow(mag[::step, ::step], origin="lower", extent=(0, nx * dx * 1e3, 0, ny * dx * 1e3),
                       cmap="viridis", vmin=0, vmax=vmax, aspect="auto")
        if len(d["pr"]):
            ax.scatter(d["px"][:, 0] * 1e3, d["px"][:, 1] * 1e3, s=6, c="white", edgecolors="black", linewidths=0.3)
        ax.set_title(f"{name}: |u| with particles ({len(d['pr'])}, drawn enlarged)")
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
    fig.colorbar(im, ax=axes, label="|u| (m/s)")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig6(one, four, xs, path, csv_path):
    nx, ny, dx = geometry(one)
    y = (np.arange(ny) + 0.5) * dx
    fig, ax = plt.subplots(figsize=(7, 5))
    ax.plot(analytic(one, y), y * 1e3, "k-", lw=2.5, alpha=0.35, label="analytic Poiseuille")
    with open(csv_path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["x_m", "y_m", "u_one_way", "u_four_way", "u_analytic"])
        for k, x in enumerate(xs):
            a, b = centre_profile(one, x), centre_profile(four, x)
            c = plt.cm.plasma(k / max(1, len(xs) - 1) * 0.85)
            ax.plot(a, y * 1e3, "--", color=c, lw=1)
            ax.plot(b, y * 1e3, "-", color=c, lw=1, label=f"x = {x * 1e3:.1f} mm")
            for j in range(ny):
                w.writerow([x, y[j], a[j], b[j], analytic(one, y[j])])
    ax.set_xlabel("u (m/s)  (dashed: one-way, solid: four-way)")
    ax.set_ylabel("y (mm)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_dp(runs, path):
    """Pressure drop against time (probes.csv) of the given runs, with the
    particles' insertion marked: the ringing the time averages must see past."""
    runs = [r for r in runs if r.get("probes") is not None]
    if not runs:
        return
    fig, ax = plt.subplots(figsize=(8, 3.6), constrained_layout=True)
    dt = scalar(runs[0], "dt")
    for r in runs:
        p = r["probes"]
        ax.plot(np.atleast_1d(p["step"]) * dt * 1e3, np.atleast_1d(p["dp"]), lw=1, label=os.path.basename(r["dir"]))
    ax.axvline(insert_step(runs[-1]) * dt * 1e3, color="k", lw=0.5, ls=":")
    ax.set_xlabel("t (ms)")
    ax.set_ylabel("pressure drop (Pa)")
    ax.legend(fontsize=7)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    with open(path.replace(".png", ".csv"), "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["run", "step", "dp_pa"])
        for r in runs:
            for st, v in zip(np.atleast_1d(r["probes"]["step"]), np.atleast_1d(r["probes"]["dp"])):
                w.writerow([os.path.basename(r["dir"]), int(st), float(v)])


def main():
    out, doc = sys.argv[1], sys.argv[2]
    os.makedirs(doc, exist_ok=True)
    xs = [float(v) for v in os.environ.get("PAPER_XS", "0.5e-3,1.0e-3,1.5e-3,2.0e-3,2.5e-3,3.0e-3,3.5e-3").split(",")]
    head = ["# The paper's study, reproduced: one-way against four-way", ""]
    head += ["Generated by `scripts/paper.sh` (`scripts/paper_report.py`). Each section is also kept as "
             "`section_*.md` beside this file; a section whose runs are not in `" + out + "` is taken from "
             "that file, so phases run in separate GPU calls make one report.", ""]
    lines = []
    runs = {}
    for d in sorted(glob.glob(os.path.join(out, "*"))):
        r = load(d)
        if r is not None:
            runs[os.path.basename(d)] = r
    for tag in ("64", "800ppm"):
        one, four = runs.get(f"oneway_{tag}"), runs.get(f"fourway_{tag}")
        two = runs.get(f"twoway_{tag}")
        if not (one and four):
            continue
        vf, ml = fractions(four)
        lines += [f"## {len(four['pr'])} particles ({vf * 1e6:.0f} ppm area fraction, mass loading {ml:.3f})", ""]
        lines += [f"Frames: `{os.path.relpath(one['frame'], out)}`, `{os.path.relpath(four['frame'], out)}`.", ""]
        lines += ["| x (mm) | centre u one-way (m/s) | centre u four-way | change | wall-side u one-way | four-way | change |",
                  "|---|---|---|---|---|---|---|"]
        rows = compare(one, four, xs)
        for x, a, b, c, aw, bw, cw in rows:
            lines.append(f"| {x * 1e3:.1f} | {a:.4f} | {b:.4f} | {c * 100:+.2f} % | {aw:.4f} | {bw:.4f} | {cw * 100:+.2f} % |")
        dp1, dp4 = pressure_drop(one), pressure_drop(four)
        lines += ["", f"Pressure drop inlet to outlet, last frame: one-way {dp1:.3f} Pa, four-way {dp4:.3f} Pa, change {(dp4 - dp1) / dp1 * 100:+.2f} %."]
        ref = runs.get("fluid_ref")
        if ref:
            (m1, _), (m4, k4), (mr, kr) = dp_mean(one), dp_mean(four), dp_mean(ref)
            rows_ref = compare(ref, four, xs)
            lines += [f"Time-averaged over the second half of the run ({k4} probe rows): one-way {m1:.4f} Pa, fluid-only reference {mr:.4f} Pa, "
                      f"four-way {m4:.4f} Pa: change against one-way {(m4 - m1) / m1 * 100:+.2f} %, against the fluid-only reference {(m4 - mr) / mr * 100:+.2f} %."]
            f4, fr = dp_fit(four), dp_fit(ref)
            if f4 and fr:
                lines += [f"With the ringing fitted out of the same window (damped cosine, `dp_fit`): reference {fr[0]:.4f} Pa "
                          f"(period {fr[1]:.0f} steps, decay time {fr[2]:.0f}, amplitude {fr[3]:.3f} Pa), four-way {f4[0]:.4f} Pa "
                          f"(period {f4[1]:.0f}, decay time {f4[2]:.0f}, amplitude {f4[3]:.3f} Pa, rms residual {f4[4]:.4f} Pa): "
                          f"change {(f4[0] - fr[0]) / fr[0] * 100:+.2f} %."]
            lines += ["Centre-line change against the fluid-only reference at the same instant: "
                      + ", ".join(f"{r[0] * 1e3:.1f} mm {r[3] * 100:+.2f} %" for r in rows_ref) + "."]
        if two:
            dp2 = pressure_drop(two)
            c2 = np.mean([r[3] for r in compare(one, two, xs)])
            lines += [f"Two-way (PSC, no contacts): pressure drop {dp2:.3f} Pa ({(dp2 - dp1) / dp1 * 100:+.2f} %), mean centre change {c2 * 100:+.2f} %."]
        for name, r in (("one-way", one), ("two-way", two), ("four-way", four)):
            if r:
                lines.append(f"- {name}: {r['engine']}, wall time {r['wall_s']:.1f} s, {r['mlups']:.0f} MLUPS")
        lines.append("")
        if tag == "64":
            fig_dp([r for r in (runs.get("fluid_ref"), runs.get("fourway_64"), runs.get("fourway_800ppm")) if r], os.path.join(doc, "dp_main.png"))
            lines += ["![pressure drop against time](dp_main.png)", ""]
        sfx = "" if tag == "64" else f"_{tag}"  # fig5.png for 64 particles, fig5_800ppm.png
        fig5(one, four, os.path.join(doc, f"fig5{sfx}.png"))
        fig6(one, four, xs, os.path.join(doc, f"fig6{sfx}.png"), os.path.join(doc, f"fig6{sfx}.csv"))
        lines += [f"![Fig. 5 analogue](fig5{sfx}.png)", "", f"![Fig. 6 analogue](fig6{sfx}.png)", ""]
    sections = [("main", lines)]
    # loading sweep
    lines = []
    sweep = []
    for name, r in runs.items():
        m = re.match(r"sweep_fourway_(\d+)$", name)
        if m and f"sweep_oneway_{m.group(1)}" in runs:
            one = runs[f"sweep_oneway_{m.group(1)}"]
            vf, ml = fractions(r)
            rows = compare(one, r, xs)
            dc = float(np.mean([row[3] for row in rows]))
            # the sweep's own reference (same steps), else the main one
            ref = runs.get("sweep_fluid") or runs.get("fluid_ref")
            dpf = math.nan
            if ref:
                dc = float(np.mean([row[3] for row in compare(ref, r, xs)]))
                dp, dpf = dp_change(r, ref)
            else:
                dp = (pressure_drop(r) - pressure_drop(one)) / pressure_drop(one)
            sweep.append((vf, ml, len(r["pr"]), dc, dp, dpf))
    if sweep:
        sweep.sort()
        with open(os.path.join(doc, "sweep.csv"), "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["volume_fraction", "mass_loading", "particles", "centre_change", "pressure_drop_change", "pressure_drop_change_fit"])
            w.writerows(sweep)
        fig, ax = plt.subplots(figsize=(6.5, 4.2))
        v = np.array(sweep)
        ax.semilogx(v[:, 0] * 1e6, v[:, 3] * 100, "o-", label="centre velocity change")
        ax.semilogx(v[:, 0] * 1e6, v[:, 4] * 100, "s-", label="pressure drop change (window mean)")
        if np.isfinite(v[:, 5]).any():
            ax.semilogx(v[:, 0] * 1e6, v[:, 5] * 100, "^--", label="pressure drop change (ringing fitted out)")
        ax.axhline(0, color="k", lw=0.5)
        ax.set_xlabel("area fraction (ppm)")
        ax.set_ylabel("four-way vs fluid-only reference (%)")
        ax.legend()
        fig.tight_layout()
        fig.savefig(os.path.join(doc, "sweep.png"), dpi=110)
        plt.close(fig)
        sref = "`sweep_fluid`" if "sweep_fluid" in runs else "`fluid_ref`"
        lines += ["## Loading sweep", "", f"Changes of four-way against the fluid-only reference {sref} (centre line at the last frame, mean over the cross-sections; "
                  "pressure drop over the second half of the run after insertion: its mean, and the constant of a damped cosine fitted to it, which removes the ringing).", "",
                  "| area fraction (ppm) | mass loading | particles | centre change | pressure drop change (mean) | (ringing fitted out) |", "|---|---|---|---|---|---|"]
        for vf, ml, n, dc, dp, dpf in sweep:
            lines.append(f"| {vf * 1e6:.1f} | {ml:.4f} | {n} | {dc * 100:+.2f} % | {dp * 100:+.2f} % | {pct(dpf, 2)} |")
        fig_dp([runs[k] for k in sorted(runs) if k == "sweep_fluid" or k.startswith("sweep_fourway_")], os.path.join(doc, "dp_sweep.png"))
        lines += ["", "![pressure drop against time, sweep](dp_sweep.png)"]
        lines += ["", "![sweep](sweep.png)", ""]
    sections.append(("sweep", lines))
    # resolution
    lines = []
    res = []
    for name, r in runs.items():
        m = re.match(r"res_(\d+)_fourway$", name)
        if m and f"res_{m.group(1)}_fluid" in runs:
            ref = runs[f"res_{m.group(1)}_fluid"]
            rows = compare(ref, r, xs)
            res.append((int(m.group(1)), float(np.mean([row[3] for row in rows])), *dp_change(r, ref)))
    if res:
        res.sort()
        with open(os.path.join(doc, "resolution.csv"), "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["cells_per_diameter", "centre_change", "pressure_drop_change", "pressure_drop_change_fit"])
            w.writerows(res)
        lines += ["## Resolution", "", "Four-way against the fluid-only reference of the same resolution; pressure drop over the second half of the run after insertion "
                  "(mean, and with the ringing fitted out when the window holds about a period).", "",
                  "| cells per diameter | centre change | pressure drop change (mean) | (ringing fitted out) |", "|---|---|---|---|"]
        for c, dc, dp, dpf in res:
            lines.append(f"| {c} | {dc * 100:+.3f} % | {dp * 100:+.3f} % | {pct(dpf, 3)} |")
        lines.append("")
    sections.append(("res", lines))
    lines = head
    for name, body in sections:
        path = os.path.join(doc, f"section_{name}.md")
        if body:
            with open(path, "w") as fh:
                fh.write("\n".join(body) + "\n")
        if os.path.exists(path):
            lines += [open(path).read()]
    notes = os.path.join(out, "notes.md")
    if os.path.exists(notes):
        lines += [open(notes).read()]
    with open(os.path.join(doc, "report.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
