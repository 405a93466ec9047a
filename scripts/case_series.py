"""What the validation series (scripts/sphere_drag.py, scripts/sphere_settling.py)
share: the common arguments, one `psc-lbm run` of a case with --set overrides,
a column of one of its CSV logs, the mean of the last window against the one
before, and the rows written as a CSV."""
import csv
import os
import subprocess
import time

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def common_args(ap):
    """--bin, --out, --backend and --cells."""
    ap.add_argument("--bin", default=os.path.join(HERE, "target", "release", "psc-lbm"))
    ap.add_argument("--out", required=True)
    ap.add_argument("--backend", default="cpu")
    ap.add_argument("--cells", default="8,12,16")


def run_case(args, case, out, sets, label):
    """Runs `case` into `out` with the `sets` (KEY=VALUE strings); the wall
    time in s, or None (with the error printed under `label`) when it fails."""
    cmd = [args.bin, "run", case, "--out", out, "--backend", args.backend]
    for s in sets:
        cmd += ["--set", s]
    t0 = time.time()
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        print(f"{label}: exit {p.returncode}\n{p.stderr[-2000:]}", flush=True)
        return None
    return time.time() - t0


def column(path, name, scale=1.0):
    """The column `name` of the CSV log at `path`, times `scale`."""
    with open(path) as f:
        return [scale * float(r[name]) for r in csv.DictReader(f)]


def last_windows(values, parts):
    """The mean of the last 1/parts of `values` and of the window before it."""
    k = max(len(values) // parts, 1)
    return sum(values[-k:]) / k, sum(values[-2 * k:-k]) / k


def write_rows(path, rows):
    """The rows (dicts with the same keys) as a CSV at `path`."""
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
