"""Deep asymmetric slabs: dfcn's shooting solver vs solve_bvp with continuation.

Rows: the explorer's default vertical data, asymmetric data on the vertical
and a rotated star (phi = -0.3) and the horizontal star, at depths 20 ...
1e4; and the horizontal symmetric types I-III forced through the numerical
method, whose error is measured against the closed forms (Eq. solns).

Error: the largest componentwise relative error of ``P`` at the reference's
depths, against the closed form (horizontal symmetric rows) or against
dfcn at ``tol = 1e-11`` (checked against the closed forms, finite
differences and DOP853 in tests/test_slab_deep.py).  The straightforward
method is :func:`scipy.integrate.solve_bvp` on the same ODE with
continuation in depth (``d = 1, 2, 4, ...``, each solution stretched as the
next guess) from a constant guess, within a time budget per row.

Run alone: ``python benchmarks/bench_slab_deep.py [--quick]``.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_bvp

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from dfcn.slab import slab  # noqa: E402
from dfcn.star import Star, boltzmann  # noqa: E402

EXPLORER = ({0: 3.0, 1: 3.0, 5: 1.0}, {2: 1.0, 3: 3.0, 4: 3.0})
ASYM = ({0: 2.0, 1: 1.0, 5: 0.5}, {2: 0.2, 3: 1.5, 4: 3.0})
ROWS = [
    ("vertical, explorer data", "vertical", *EXPLORER),
    ("vertical, asymmetric", "vertical", *ASYM),
    ("rotated phi=-0.3, asymmetric", -0.3, *ASYM),
    ("horizontal, asymmetric", "horizontal", {0: 3.0, 1: 1.0},
     {3: 2.0, 4: 0.5}),
]
TYPES = [("type I (3, 0.5)", 3.0, 0.5), ("type II (3, 0.1)", 3.0, 0.1),
         ("type III (0.5, 0.3)", 0.5, 0.3)]


def _timed(fn, repeat):
    best, out = np.inf, None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def _rel(a, b):
    return float(np.max(np.abs(a - b) / np.maximum(
        np.abs(b), 1e-12 * np.max(np.abs(b)))))


def _ode(star):
    st = Star(star)
    act = np.flatnonzero(st.vz != 0)
    lat = list(st.lateral)

    def full(y):
        P = np.zeros((6,) + y.shape[1:])
        P[act] = y
        for l in lat:
            P[l] = (P[(l + 1) % 6] + P[(l - 1) % 6] + P[(l + 1) % 6]
                    * P[(l - 1) % 6]) / (1 + P[(l + 2) % 6] + P[(l - 2) % 6])
        return P

    def f(z, y):
        return boltzmann(full(y))[act] / st.vz[act][:, None]

    return st, act, full, f


def baseline(star, top, bottom, d, z, *, budget, tol=1e-8):
    """solve_bvp with continuation in depth; ``(time, P at z or None, msg)``."""
    st, act, full, f = _ode(star)
    pos = {int(n): i for i, n in enumerate(act)}
    it = np.array([pos[n] for n in st.top])
    ib = np.array([pos[n] for n in st.bottom])
    vt = np.array([top[n] for n in st.top])
    vb = np.array([bottom[n] for n in st.bottom])

    def bc(ya, yb):
        return np.concatenate([ya[it] - vt, yb[ib] - vb])

    t0 = time.perf_counter()
    depth = min(1.0, d)
    x = np.linspace(0.0, depth, 41)
    y = np.ones((act.size, x.size))
    while True:
        with np.errstate(all="ignore"):
            sol = solve_bvp(f, bc, x, y, tol=tol, max_nodes=20000)
        spent = time.perf_counter() - t0
        if sol.status != 0:
            return spent, None, f"failed at d = {depth:g}: {sol.message}"
        if depth >= d:
            P = full(sol.sol(z))
            return spent, P, "converged"
        if spent > budget:
            return spent, None, f"over the {budget:g} s budget at d = {depth:g}"
        nxt = min(d, 2.0 * depth)
        # stretch: upper half kept, lower half moved down, middle = mid state
        half = 0.5 * depth
        xs = sol.x
        up = xs <= half
        x = np.concatenate([xs[up], np.linspace(half, nxt - half, 41)[1:-1],
                            xs[~up] + (nxt - depth)])
        ys = sol.sol(half)[:, None]
        y = np.concatenate([sol.y[:, up], np.repeat(ys, 39, axis=1),
                            sol.y[:, ~up]], axis=1)
        depth = nxt


def run(quick: bool) -> dict:
    depths = (20.0, 100.0) if quick else (20.0, 100.0, 1000.0, 1e4)
    budget = 10.0 if quick else 30.0
    repeat = 1
    rows = []
    for name, star, top, bottom in ROWS:
        for d in depths:
            ref = slab(star, top, bottom, d, tol=1e-11)
            t, prof = _timed(lambda: slab(star, top, bottom, d, z=ref.z),
                             repeat)
            tb, Pb, msg = baseline(star, top, bottom, d, ref.z,
                                   budget=budget)
            rows.append(dict(
                case=name, d=d, time=t, error=_rel(prof.P, ref.P),
                estimate=float(prof.error_estimate),
                reference="dfcn tol=1e-11",
                bvp_time=tb, bvp_error=None if Pb is None else _rel(Pb, ref.P),
                bvp_message=msg))
    for name, a, b in TYPES:
        for d in depths:
            if name.startswith("type III") and d > 1e3 and quick:
                continue
            tol = 1e-8 if name.startswith("type III") else 1e-10
            t, prof = _timed(lambda: slab("horizontal", a, b, d,
                                          method="bvp", tol=tol), 1)
            exact = slab("horizontal", a, b, d, z=prof.z)
            tb, Pb, msg = baseline("horizontal", {0: a, 1: a}, {3: b, 4: b},
                                   d, prof.z, budget=budget)
            rows.append(dict(
                case=f"horizontal {name}, method='bvp'", d=d, time=t,
                error=_rel(prof.P, exact.P),
                estimate=float(prof.error_estimate),
                reference="closed form (Eq. solns)",
                bvp_time=tb, bvp_error=None if Pb is None else _rel(
                    Pb, exact.P), bvp_message=msg, closed_time=_timed(
                    lambda: slab("horizontal", a, b, d, z=prof.z), 3)[0]))
    return dict(rows=rows, quick=quick)


def _g(x):
    return "—" if x is None else f"{x:.3g}"


def report(res: dict) -> str:
    L = ["## Deep numerical slabs: multiple shooting vs solve_bvp",
         "",
         "dfcn: `slab(star, top, bottom, d)` (shooting about the interior "
         "fixed point, default tol 1e-10; type III rows tol 1e-8).  "
         "Baseline: `scipy.integrate.solve_bvp` (tol 1e-8, 20000 nodes) "
         "with continuation in depth 1, 2, 4, ... from a constant guess, "
         "same ODE, same run.  Error: largest componentwise relative error "
         "of P against the reference column.",
         "",
         "| case | d | dfcn time (s) | dfcn error | dfcn estimate | "
         "solve_bvp time (s) | solve_bvp error | solve_bvp | reference |",
         "|---|---|---|---|---|---|---|---|---|"]
    for r in res["rows"]:
        L.append(f"| {r['case']} | {r['d']:g} | {r['time']:.3g} | "
                 f"{_g(r['error'])} | {_g(r['estimate'])} | "
                 f"{r['bvp_time']:.3g} | {_g(r['bvp_error'])} | "
                 f"{r['bvp_message']} | {r['reference']} |")
    return "\n".join(L) + "\n"


if __name__ == "__main__":
    res = run("--quick" in sys.argv)
    print(report(res))
    if "--json" in sys.argv:
        print(json.dumps(res))
