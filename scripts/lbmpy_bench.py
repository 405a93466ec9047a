#!/usr/bin/env python3
"""The CPU peer of `psc-lbm bench`: lbmpy's generated SRT kernel (f64, fzyx
layout, OpenMP) on a periodic box without boundaries, MLUPS as the median of
three timed blocks. docs/PERFORMANCE.md compares it with psc-lbm's CPU engine
on the same machine.

    python3 -m venv /tmp/lbmpy && /tmp/lbmpy/bin/pip install lbmpy==2.0
    /tmp/lbmpy/bin/python scripts/lbmpy_bench.py --stencil D3Q19 --size 128 --threads 2
    /tmp/lbmpy/bin/python scripts/lbmpy_bench.py --stencil D2Q9 --size 4000 1000
"""
import argparse
import time

import numpy as np
import pystencils as ps
from lbmpy import LBMConfig, LBMOptimisation, LBStencil, Method, Stencil, create_lb_function


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--stencil", default="D3Q19", choices=["D2Q9", "D3Q19"])
    ap.add_argument("--size", type=int, nargs="+", default=[128], help="cells per side, or one per axis")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--tau", type=float, default=0.8)
    a = ap.parse_args()
    dim = 3 if a.stencil == "D3Q19" else 2
    q = 19 if dim == 3 else 9
    size = a.size * dim if len(a.size) == 1 else a.size
    src, dst = ps.fields(f"src({q}), dst({q}): double[{dim}D]", layout="fzyx")
    cfg = LBMConfig(stencil=LBStencil(getattr(Stencil, a.stencil)), method=Method.SRT,
                    relaxation_rate=1.0 / a.tau, compressible=True)
    opt = LBMOptimisation(symbolic_field=src, symbolic_temporary_field=dst)
    kc = ps.CreateKernelConfig(target=ps.Target.CPU, cpu_openmp=a.threads)
    fn = create_lb_function(lbm_config=cfg, lbm_optimisation=opt, config=kc)
    shape = tuple(s + 2 for s in size) + (q,)  # one ghost layer a side
    f = np.zeros(shape, order="F")
    w = [1 / 3] + [1 / 18] * 6 + [1 / 36] * 12 if dim == 3 else [4 / 9] + [1 / 9] * 4 + [1 / 36] * 4
    for i in range(q):
        f[..., i] = w[i]
    g = f.copy()
    fn(src=f, dst=g)
    f, g = g, f
    cells = int(np.prod(size))
    rates = []
    for _ in range(3):
        t = time.perf_counter()
        for _ in range(a.steps):
            fn(src=f, dst=g)
            f, g = g, f
        rates.append(cells * a.steps / (time.perf_counter() - t) / 1e6)
    rates.sort()
    print(f"lbmpy {a.stencil} SRT {'x'.join(map(str, size))} f64, {a.threads} threads: {rates[1]:.1f} MLUPS (median of 3 x {a.steps} steps)")


if __name__ == "__main__":
    main()
