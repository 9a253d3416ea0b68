"""Speed against error: the 3D icosahedral response (dfcn.icosa_response).

dfcn versus the straightforward method: a dense square wavevector grid
``q = h (i, j)``, ``|i|, |j| <= m``, one 20 x 20 eigenproblem per wavevector
(``numpy.linalg.eig`` in a loop), the ten decaying modes fitted to the load
and the trapezoid sum taken directly.  The baseline is given dfcn's step
``h`` and the smallest ``m`` whose error is at most dfcn's (its best case,
equal error); both errors are measured against the polar high-precision
reference of
``tests/test_icosa_response.py`` (Gauss-Legendre in ``|q|`` x trapezoid in
the azimuth with Schur-form modes, agreeing with dfcn at 1e-9 to 4e-12).

The last table shows where the full response approaches the two
large-depth forms (``icosa_large_depth``).

Usage::

    python benchmarks/bench_icosa_response.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from dfcn.icosa import (icosa_boltzmann_jacobian, icosa_fixed_point,  # noqa: E402
                        icosa_star)
from dfcn.icosa_response import (GaussianLoad3D, icosa_large_depth,  # noqa: E402
                                 icosa_response)

# Reference (tests/test_icosa_response.py, REF_*): p = 2, load {0: 1, 2: 0.5},
# width 2, z = 1, sigma_zz at the points (x_i, y_i).
REF_X = np.array([0.0, 1.5, -2.0])
REF_Y = np.array([0.0, 0.7, 2.5])
REF_SZZ = np.array([1.135608431884722, 0.6812924709465038, 0.09001979618529425])
LOAD = GaussianLoad3D({0: 1.0, 2: 0.5}, 2.0)
Z = 1.0


def baseline_coefficients(fp, load, z, h, n):
    """sigma_zz's Fourier coefficients S(q) on the dense square ``q = h (i, j)``,
    ``|i|, |j| <= n``: one eig per wavevector, in a loop."""
    st = icosa_star()
    M0 = icosa_boltzmann_jacobian(fp.P) / st.sz[:, None]
    ex, ey = st.vectors[:, 0] / st.sz, st.vectors[:, 1] / st.sz
    wz = st.sz ** 2
    a = load.top_amplitudes()
    S = np.empty((2 * n + 1, 2 * n + 1), complex)
    idx = np.arange(20)
    for i in range(-n, n + 1):
        for j in range(-n, n + 1):
            qx, qy = i * h, j * h
            g = math.pi * load.width ** 2 * math.exp(
                -(qx * qx + qy * qy) * load.width ** 2 / 4) * a
            if i == 0 and j == 0:
                # q = 0: kernel P w plus the four fast decaying modes.
                w, v = np.linalg.eig(M0)
                fast = w.real < -1e-7 * np.abs(w).max()
                V = np.concatenate([fp.P[:, None] * st.charges, v[:, fast]], axis=1)
                kappa = np.concatenate([np.zeros(6), w[fast]])
            else:
                M = M0.astype(complex)
                M[idx, idx] -= 1j * (qx * ex + qy * ey)
                w, v = np.linalg.eig(M)
                k = np.argsort(w.real)[:10]
                V, kappa = v[:, k], w[k]
            c = np.linalg.solve(V[:10], g)
            S[i + n, j + n] = wz @ (V @ (np.exp(kappa * z) * c))
    return S


def baseline_sum(S, h, x, y, m=None):
    """The trapezoid sum (ny, nx) of the central (2m+1)^2 block of S."""
    n = (S.shape[0] - 1) // 2
    m = n if m is None else m
    k = np.arange(-m, m + 1) * h
    B = S[n - m:n + m + 1, n - m:n + m + 1]
    Ex, Ey = np.exp(1j * np.outer(k, x)), np.exp(1j * np.outer(k, y))
    return (Ey.T @ B.T @ Ex).real * (h * h / (4 * np.pi ** 2))


def _timed(f):
    t = time.perf_counter()
    r = f()
    return time.perf_counter() - t, r


def _case(name, x, y, pick, rtol, fp):
    t_d, res = _timed(lambda: icosa_response(fp, LOAD, x, y, [Z], rtol=rtol))
    err_d = float(np.abs(pick(res.sigma_zz[0]) - REF_SZZ).max() / REF_SZZ[0])
    h, qmax = float(res.q_step[0]), float(res.q_max[0])
    # Equal error: the smallest square (half-width m h) whose error at the
    # reference points is at most dfcn's, found from one set of
    # coefficients, then timed from scratch.
    n = int(math.ceil(qmax / h))
    S = baseline_coefficients(fp, LOAD, Z, h, n)
    m = n
    for mm in range(n, 0, -1):
        e = np.abs(np.diag(baseline_sum(S, h, REF_X, REF_Y, mm)) - REF_SZZ).max()
        if e / REF_SZZ[0] > err_d:
            break
        m = mm
    t_b, sb = _timed(lambda: baseline_sum(
        baseline_coefficients(fp, LOAD, Z, h, m), h, x, y))
    err_b = float(np.abs(pick(sb) - REF_SZZ).max() / REF_SZZ[0])
    return dict(case=name, rtol=rtol, t_dfcn=t_d, err_dfcn=err_d,
                est_dfcn=float(res.error_estimate[0]), solves_dfcn=res.n_eigen_solves,
                t_base=t_b, err_base=err_b, solves_base=(2 * m + 1) ** 2, h=h,
                q_max=qmax, q_base=m * h, speedup=t_b / t_d)


def run(quick: bool = False) -> dict:
    fp = icosa_fixed_point(2.0)
    rows = []
    # (quick: one tolerance and no large-depth rows, about 10 s)
    rtols = (1e-3,) if quick else (1e-3, 1e-6, 1e-9)
    for rtol in rtols:
        rows.append(_case("3 points", REF_X, REF_Y, np.diag, rtol, fp))
    # A 21 x 101 map containing the reference points.
    xm, ym = np.linspace(-5, 5, 21), np.linspace(-5, 5, 101)
    ix = [int(np.argmin(np.abs(xm - v))) for v in REF_X]
    iy = [int(np.argmin(np.abs(ym - v))) for v in REF_Y]
    for rtol in rtols[:2]:
        rows.append(_case("21 x 101 map", xm, ym, lambda s: s[iy, ix], rtol, fp))
    # Large depth: the full response against the two forms on y = 0.
    deep = []
    load = GaussianLoad3D({0: 1.0}, 2.0)
    for z in (() if quick else (8.0, 16.0, 32.0)):
        x = np.linspace(-1.6 * z - 6, 1.6 * z + 6, 41)
        full = icosa_response(fp, load, x, [0.0], [z], rtol=1e-4)
        slow = icosa_large_depth(fp, load, x, [0.0], [z], rtol=1e-5)
        closed = icosa_large_depth(fp, load, x, [0.0], [z], form="closed",
                                   rtol=1e-5)
        m = np.abs(full.sigma_zz).max()
        l1 = np.abs(full.sigma_zz).sum()
        deep.append(dict(
            z=z, est_full=float(full.error_estimate[0]),
            slow_max=float(np.abs(full.sigma_zz - slow.sigma_zz).max() / m),
            slow_l1=float(np.abs(full.sigma_zz - slow.sigma_zz).sum() / l1),
            closed_max=float(np.abs(full.sigma_zz - closed.sigma_zz).max() / m),
            closed_l1=float(np.abs(full.sigma_zz - closed.sigma_zz).sum() / l1)))
    return dict(rows=rows, deep=deep, quick=quick)


def report(res: dict) -> str:
    lines = ["## 3D icosahedral response (p = 2, load {0: 1, 2: 0.5}, w = 2, z = 1)",
             "",
             "dfcn (quarter-disc grid by conjugation and the y-mirror, batched "
             "eig, nested ladder, cut-off and step chosen by the error "
             "control) vs a dense square grid with one eig per wavevector, "
             "at dfcn's step and the smallest square half-width whose error "
             "is at most dfcn's (found beforehand, then timed from scratch). "
             "Errors: max over the reference points relative to max "
             "sigma_zz, against the polar Schur-mode reference.",
             "",
             "| case | rtol | h | q_max (disc) | dfcn eigs | dfcn time (s) | dfcn error "
             "| estimate | square half-width | baseline eigs | baseline time (s) "
             "| baseline error | speed-up |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in res["rows"]:
        lines.append(
            f"| {r['case']} | {r['rtol']:.0e} | {r['h']:g} | {r['q_max']:.3g} | "
            f"{r['solves_dfcn']} | {r['t_dfcn']:.2f} | {r['err_dfcn']:.2e} | "
            f"{r['est_dfcn']:.2e} | {r['q_base']:.3g} | {r['solves_base']} | "
            f"{r['t_base']:.2f} | "
            f"{r['err_base']:.2e} | {r['speedup']:.1f}x |")
    lines += ["", "Large depth (load {0: 1}, w = 2, sigma_zz on y = 0, "
              "41 points over the cone): relative distance of the full "
              "response from the six-mode slow form and from the closed "
              "(decoupled-branch) form.", "",
              "| z | full estimate | slow: max | slow: L1 | closed: max | closed: L1 |",
              "|---|---|---|---|---|---|"]
    for d in res["deep"]:
        lines.append(f"| {d['z']:g} | {d['est_full']:.1e} | {d['slow_max']:.4f} | "
                     f"{d['slow_l1']:.4f} | {d['closed_max']:.4f} | "
                     f"{d['closed_l1']:.4f} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    out = run(args.quick)
    print(report(out))
    (ROOT / "benchmarks" / "out").mkdir(exist_ok=True)
    (ROOT / "benchmarks" / "out" / "icosa_response.json").write_text(
        json.dumps(out, indent=1))
