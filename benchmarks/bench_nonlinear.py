"""Nonlinear response (dfcn.nonlinear): time against achieved error, side by
side with Newton + a generic sparse direct solver, and cost against N.

Run alone: ``python benchmarks/bench_nonlinear.py [--quick]``.
"""

from __future__ import annotations

import json
import math
import sys
import time

import numpy as np

from dfcn import GaussianLoad, Star, fixed_point
from dfcn._nonlinear import (Discretisation, ZMap, continuation,
                             newton_direct)
from dfcn.nonlinear import _evaluate, nonlinear_response

STAR, P, DEPTH, EPS = "horizontal", 3.0, 2.0, 1.5
X = np.linspace(-4.0, 4.0, 81)
Z = np.array([0.5, 1.0, 2.0])


def _best(fn, repeats):
    out, best = None, math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def _error(sig, ref):
    peak = np.max(np.abs(ref.departure().sigma_zz), axis=1)
    return float(np.max(np.max(np.abs(sig - ref.sigma_zz), axis=1) / peak))


def run(quick: bool) -> dict:
    load = GaussianLoad.hhresponse(EPS)
    ref = nonlinear_response(STAR, P, load, X, Z, depth=DEPTH, rtol=1e-8)
    rows = []
    for rtol in ((1e-3, 1e-5) if quick else (1e-3, 1e-4, 1e-5, 1e-6)):
        t, r = _best(lambda: nonlinear_response(STAR, P, load, X, Z,
                                                depth=DEPTH, rtol=rtol), 1)
        rows.append({"method": "dfcn", "setting": f"rtol={rtol:g}",
                     "time": t, "error": _error(r.sigma_zz, ref),
                     "estimate": float(np.max(r.error_estimate)),
                     "grid": list(r.grid),
                     "linear_iterations": r.linear_iterations})
    star = Star(STAR)
    fp = fixed_point(star, P)
    L = ref.box_width
    zmap = ZMap(DEPTH, 4.0)
    for N, K in (((32, 16), (64, 32)) if quick
                 else ((32, 16), (64, 32), (128, 64))):
        def direct():
            disc = Discretisation(star, fp.P, load.top_amplitudes(star),
                                  load.width, L, N, zmap, K, xderiv="fd4")
            u, its = newton_direct(disc, tol=1e-10, scale=EPS)
            return disc, u, its
        t, (disc, u, its) = _best(direct, 1)
        Pn = fp.P[:, None, None] + _evaluate(disc, u, zmap, X, Z)
        sig = np.tensordot(star.stress_weights[0], Pn, axes=(0, 0))
        rows.append({"method": "Newton + sparse LU (FD4 in x, trapezoid)",
                     "setting": f"N={N}, K={K}", "time": t,
                     "error": _error(sig, ref), "newton": its})
    scaling = []
    for N in ((128, 256, 512) if quick else (128, 256, 512, 1024, 2048)):
        disc = Discretisation(star, fp.P, load.top_amplitudes(star),
                              load.width, 8.0 * N / 64, N, zmap, 64)
        t, (u, tr, ni, li, st) = _best(
            lambda: continuation(disc, tol=1e-9, scale=EPS), 1)
        t0 = time.perf_counter()
        v = disc.fourier_precondition(np.ones(disc.size))
        tp = time.perf_counter() - t0
        assert np.all(np.isfinite(v))
        scaling.append({"N": N, "K": 64, "time": t, "linear_iterations": li,
                        "time_per_precond": tp,
                        "per_NlogN_us": 1e6 * tp / (N * math.log2(N))})
    return {"accuracy": rows, "scaling": scaling}


def report(res: dict) -> str:
    lines = ["## Nonlinear response (strong loads, `dfcn.nonlinear`)", "",
             f"Horizontal star, p = {P}, Fig. hhresponse load with amplitude "
             f"{EPS} (half the background density), slab depth {DEPTH}; "
             "error: max over z in (0.5, 1, 2) of max_x |sigma_zz - ref| / "
             "max_x |sigma_zz - sigma*_zz|, ref = dfcn at rtol 1e-8.", "",
             "| method | setting | time (s) | error | estimate |",
             "|---|---|---|---|---|"]
    for r in res["accuracy"]:
        est = f"{r['estimate']:.1e}" if "estimate" in r else "-"
        lines.append(f"| {r['method']} | {r['setting']} | {r['time']:.2f} | "
                     f"{r['error']:.1e} | {est} |")
    dfcn_rows = [r for r in res["accuracy"] if r["method"] == "dfcn"]
    base = [r for r in res["accuracy"] if r["method"] != "dfcn"]
    if dfcn_rows and base:
        b = min(base, key=lambda r: r["error"])
        better = [r for r in dfcn_rows if r["error"] <= b["error"]]
        if better:
            d = min(better, key=lambda r: r["time"])
            lines += ["", f"At the baseline's best error ({b['error']:.1e}, "
                      f"{b['time']:.2f} s) dfcn takes {d['time']:.2f} s "
                      f"(ratio {b['time'] / d['time']:.1f}x) and reaches "
                      f"{d['error']:.1e}."]
    lines += ["", "Cost against N (K = 64): one preconditioner application "
              "(all Fourier modes) and a whole solve.", "",
              "| N | solve (s) | GMRES its | precond (s) | precond / (N log2 N) (us) |",
              "|---|---|---|---|---|"]
    for r in res["scaling"]:
        lines.append(f"| {r['N']} | {r['time']:.2f} | {r['linear_iterations']} "
                     f"| {r['time_per_precond']:.3f} | {r['per_NlogN_us']:.2f} |")
    return "\n".join(lines)


if __name__ == "__main__":
    res = run("--quick" in sys.argv)
    print(report(res))
    if "--json" in sys.argv:
        print(json.dumps(res))
