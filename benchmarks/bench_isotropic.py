"""Benchmark: the response close to and at the isotropic point (issue 12).

A first call of :func:`dfcn.response.response` (every cache cleared: the
response's, the spectrum's and the fixed point's) at ``p = 1 + 1e-3``,
``1 + 1e-4``, ``1`` and ``p = 3``, horizontal star, the Fig. hhresponse load,
``z = 1``, 1000 x in ``[-8, 8]``, ``rtol = 1e-6``; side by side the same call
with the straightforward method, the alias-controlled trapezoid rule of
main (used by dfcn away from p = 1; forced here by raising the switch), where
it runs (not at p = 1, where its step would have to be 0).

Errors are against an independent reference at 7 points: the decaying modes
of the generalised eigenproblem ``(J - i q S) v = kappa C v`` (scipy.linalg,
not dfcn's spectrum), integrated by scipy's adaptive Gauss-Kronrod
(``quad_vec``, 1e-12) on panels graded down to ``1e-3 c / D``; relative to
``max |sigma_zz|`` of the reference.

Run alone: ``python benchmarks/bench_isotropic.py [--quick]``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from dfcn.fixed import fixed_point
from dfcn.response import GaussianLoad, response
from quad_reference import q_low, response_quadrature

CASES = (3.0, 1.001, 1.0001, 1.0)
Z = 1.0
X = np.linspace(-8.0, 8.0, 1000)
RTOL = 1e-6
_REF_IDX = (0, 250, 400, 500, 560, 700, 999)


def _clear():
    for name in ("dfcn.response", "dfcn.spectrum", "dfcn.fixed"):
        mod = sys.modules.get(name)
        for obj in vars(mod).values() if mod else ():
            clear = getattr(obj, "cache_clear", None)
            if callable(clear):
                clear()


def reference(p, x, z, load):
    """sigma_zz at the points ``x`` (independent of dfcn's solvers)."""
    fp = fixed_point("horizontal", p)
    return response_quadrature(fp, load, x, z, q_low(p, fp.star))[0]


def _time(call, reps):
    best, out = math.inf, None
    for _ in range(reps):
        _clear()
        t0 = time.perf_counter()
        out = call()
        best = min(best, time.perf_counter() - t0)
    return best, out


def run(quick: bool) -> dict:
    mod = sys.modules["dfcn.response"]
    load = GaussianLoad.hhresponse()
    reps = 3 if quick else 7
    rows = []
    for p in CASES:
        xr = X[list(_REF_IDX)]
        ref = reference(p, xr, Z, load)
        scale = float(np.abs(ref).max())
        row = dict(p=p)
        t, r = _time(lambda: response("horizontal", p, load, X, Z, rtol=RTOL), reps)
        row["dfcn"] = dict(time=t, method="graded" if mod.ResponseSolver(
            "horizontal", p, load, RTOL).graded else "trapezoid",
            error=float(np.abs(r.sigma_zz[list(_REF_IDX)] - ref).max() / scale),
            estimate=float(r.error_estimate))
        if p != 1.0:
            saved = mod._D_GRADED
            mod._D_GRADED = math.inf
            try:
                t, r = _time(lambda: response("horizontal", p, load, X, Z,
                                              rtol=RTOL), 1 if quick else 3)
                row["trapezoid"] = dict(time=t, error=float(
                    np.abs(r.sigma_zz[list(_REF_IDX)] - ref).max() / scale),
                    estimate=float(r.error_estimate))
            finally:
                mod._D_GRADED = saved
        rows.append(row)
    base = next(r for r in rows if r["p"] == 3.0)["dfcn"]["time"]
    for r in rows:
        r["dfcn"]["vs_p3"] = r["dfcn"]["time"] / base
        if "trapezoid" in r:
            r["trapezoid"]["vs_dfcn"] = r["trapezoid"]["time"] / r["dfcn"]["time"]
    return dict(z=Z, nx=int(X.size), rtol=RTOL, rows=rows)


def report(res: dict) -> str:
    L = ["## Response near the isotropic point (issue 12)", "",
         f"First call (all caches cleared), horizontal star, Fig. hhresponse "
         f"load, z = {res['z']:g}, {res['nx']} x in [-8, 8], rtol = "
         f"{res['rtol']:g}; errors against an independent quadrature (scipy "
         "eig of the pencil + quad_vec) at 7 points, relative to max "
         "|sigma_zz|. Baseline: main's trapezoid rule (the method dfcn keeps "
         "away from p = 1), forced; it cannot run at p = 1.", "",
         "| p | dfcn method | dfcn time (ms) | x p = 3 | dfcn error | estimate "
         "| trapezoid time (ms) | trapezoid error | trapezoid / dfcn |",
         "|---|---|---|---|---|---|---|---|---|"]
    for r in res["rows"]:
        d = r["dfcn"]
        t = r.get("trapezoid")
        L.append(
            f"| {r['p']:g} | {d['method']} | {1e3 * d['time']:.1f} | "
            f"{d['vs_p3']:.1f} | {d['error']:.1e} | {d['estimate']:.1e} | "
            + (f"{1e3 * t['time']:.1f} | {t['error']:.1e} | {t['vs_dfcn']:.1f} |"
               if t else "does not run (step 0) | - | - |"))
    return "\n".join(L) + "\n"


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    print(report(run(ap.parse_args().quick)))
