"""Speed against error: dfcn versus the straightforward methods.

Usage::

    python benchmarks/run.py            # full report (a few minutes)
    python benchmarks/run.py --app      # ... after running benchmarks/app_latency.py
    python benchmarks/run.py --quick    # solvers only, fewer settings (< 30 s)

Writes ``benchmarks/out/report.md`` (Markdown tables),
``benchmarks/out/speed_vs_error.png`` (log-log plot, matplotlib Agg) and
``benchmarks/out/results.json`` (every number of the report).

Method
------
* Errors are measured against high-precision references
  (:mod:`references`: mpmath at 40+ digits, stored in
  ``benchmarks/references.json`` by ``python benchmarks/references.py``),
  never against a solver's own output at a tighter setting.  The response
  reference at 1000 x points is a fine double-precision Gauss-Legendre
  evaluation of Eq. responseform, validated in every run against the stored
  mpmath values (the largest difference is printed in the report).
* Timing: ``time.perf_counter``, one warm-up call, then the best of several
  repeats (each repeat loops the call enough times to last a few ms).
* Each comparison gives ratios in the same run, same process, same inputs:
  dfcn time / baseline time at matched error, and the error each reaches at
  matched time.
* A dfcn solver that has not landed yet is reported as "not available";
  the baselines still run.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import importlib
import itertools
import json
import math
import multiprocessing
import os
import platform
import signal
import subprocess
import sys
import time
import types
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(HERE))

import numpy as np  # noqa: E402
import scipy  # noqa: E402

import baselines  # noqa: E402
import references as refs  # noqa: E402
import dfcn  # noqa: E402
from dfcn import Star  # noqa: E402

OUT = HERE / "out"

#: Benchmarks kept in modules of their own, ``benchmarks/bench_<name>.py``,
#: each with ``run(quick) -> dict`` and ``report(res) -> str`` (a markdown
#: section); run after the solver benchmarks above, in this order.
SECTIONS = ("isotropic", "icosa_response")
#: Sections too slow for ``--quick`` (the nonlinear solve: minutes).
FULL_SECTIONS = ("slab_deep", "nonlinear")
APP_JSON = OUT / "app_latency.json"
APP_SCRIPT = HERE / "app_latency.py"

# Targets of the brief (benchmarks, not timed tests).
SLAB_SPEEDUP, SLAB_ERR, SLAB_BVP_TOL = 100.0, 1e-12, 1e-8
SPEC_SPEEDUP, SPEC_ERR, SPEC_N = 20.0, 1e-12, 10_000
RESP_SPEEDUP, RESP_DEEP_ERR, RESP_BAD = 100.0, 1e-6, 1e-2

VERTICAL_TOP = {0: 4.0, 1: 2.5, 5: 2.5}      # Fig. solnv
VERTICAL_BOTTOM = {3: 4.0, 2: 2.5, 4: 2.5}


# ----------------------------------------------------------------------------
# Timing and matching helpers
# ----------------------------------------------------------------------------
class Timer:
    """Best-of-``repeat`` wall time of a call, after one warm-up call."""

    def __init__(self, repeat, budget):
        self.repeat = repeat
        self.budget = budget     # seconds per repeat (loops fast calls)

    def __call__(self, fn):
        t0 = time.perf_counter()
        out = fn()                                   # warm-up
        first = time.perf_counter() - t0
        number = max(1, min(1000, int(self.budget / max(first, 1e-7))))
        best = first
        # Slow calls: fewer repeats (a 1-s call is not noise-dominated).
        repeat = self.repeat if first < 0.2 else (1 if first < 2.0 else 0)
        for _ in range(repeat):
            t0 = time.perf_counter()
            for _ in range(number):
                out = fn()
            best = min(best, (time.perf_counter() - t0) / number)
        return best, out


def _finite(v):
    return v is not None and np.isfinite(v)


def match(dfcn_pts, base_pts):
    """Ratios at matched error and errors at matched time.

    Each point is a dict with ``time`` and ``error`` (and ``ok`` for the
    baseline: a failed or wrong run never counts as reaching an error).

    Returns
    -------
    dict
        ``eps``: the finest error both reach; ``ratio``: dfcn time / baseline
        time to reach ``eps`` (the fastest setting of each that does);
        ``t_match``: the baseline's fastest time; ``err_base_at_t`` and
        ``err_dfcn_at_t``: the best error each reaches within ``t_match``.
    """
    d_ok = [p for p in dfcn_pts if _finite(p["error"])]
    b_ok = [p for p in base_pts if p.get("ok", True) and _finite(p["error"])]
    res = dict(eps=None, ratio=None, t_match=None, err_base_at_t=None,
               err_dfcn_at_t=None)
    if not d_ok or not b_ok:
        return res
    eps = max(min(p["error"] for p in d_ok), min(p["error"] for p in b_ok))
    td = min(p["time"] for p in d_ok if p["error"] <= eps)
    tb = min(p["time"] for p in b_ok if p["error"] <= eps)
    t_match = min(p["time"] for p in base_pts)
    eb = [p["error"] for p in b_ok if p["time"] <= t_match]
    ed = [p["error"] for p in d_ok if p["time"] <= t_match]
    res.update(eps=eps, ratio=td / tb, t_match=t_match,
               err_base_at_t=min(eb) if eb else None,
               err_dfcn_at_t=min(ed) if ed else None)
    return res


def fmt_t(t):
    if t is None or not np.isfinite(t):
        return "-"
    if t < 1e-3:
        return f"{t * 1e6:.0f} us"
    if t < 1:
        return f"{t * 1e3:.2f} ms"
    return f"{t:.2f} s"


def fmt_e(e):
    if e is None:
        return "-"
    if not np.isfinite(e):
        return "nan"
    return f"{e:.1e}"


def fmt_r(r):
    if r is None or not np.isfinite(r):
        return "-"
    return f"{r:.3g}"


_HOME = {"slab": "slab", "spectrum": "spectrum", "low_q": "spectrum",
         "response": "response", "GaussianLoad": "response"}


def api(name):
    """``dfcn.<name>``, or the same name from its module before the lead has
    re-exported it in ``dfcn/__init__.py``; ``None`` while not landed."""
    obj = getattr(dfcn, name, None)
    if obj is not None and not isinstance(obj, types.ModuleType):
        return obj
    try:
        mod = importlib.import_module(f"dfcn.{_HOME[name]}")
    except ImportError:
        return None
    obj = getattr(mod, name, None)
    return None if isinstance(obj, types.ModuleType) else obj


def have(*names):
    return all(api(n) is not None for n in names)


# ----------------------------------------------------------------------------
# 1. Horizontal slab: closed form vs solve_bvp
# ----------------------------------------------------------------------------
def slab_error(P1, P2, P3, ref):
    errs = []
    for got, key in ((P1, "P1"), (P2, "P2"), (P3, "P3")):
        r = np.asarray(ref[key])
        got = np.asarray(got, dtype=float)
        if got.shape != r.shape or not np.all(np.isfinite(got)):
            return float("nan")
        errs.append(np.max(np.abs(got - r) / np.abs(r)))
    return float(max(errs))


def bench_slab(R, timer, quick):
    star = Star("horizontal")
    tols = (1e-3, 1e-6, 1e-8) if quick else (1e-3, 1e-4, 1e-6, 1e-8, 1e-10)
    rows = []
    for kind, (a, b) in refs.SLAB_CASES.items():
        for d in refs.SLAB_DEPTHS:
            ref = R["slab"][f"{kind}:{d:g}"]
            z = np.asarray(ref["z"])
            row = dict(case=kind, a=a, b=b, d=d, G=ref["G"], bvp=[], dfcn=[])
            for tol in tols:
                t, sol = timer(lambda: baselines.slab_solve_bvp(a, b, d, z, tol=tol))
                err = slab_error(sol.P1, sol.P2, sol.P3, ref)
                # "Converged" to the wrong (e.g. negative-density) solution
                # is a failure too: flag anything 1000x worse than asked.
                right = _finite(err) and err < max(1e3 * tol, 1e-2)
                row["bvp"].append(dict(tol=tol, time=t, error=err,
                                       ok=bool(sol.success and right),
                                       success=bool(sol.success),
                                       nodes=sol.nodes, message=sol.message,
                                       negative=bool(np.nanmin(
                                           np.r_[sol.P1, sol.P3]) < 0)
                                       if np.all(np.isfinite(sol.P1)) else None))
            if have("slab"):
                slab = api("slab")
                t, prof = timer(lambda: slab(star, a, b, d, z))
                err = slab_error(prof.P[1], prof.P[2], prof.P[3], ref)
                row["dfcn"].append(dict(time=t, error=err,
                                        kind=getattr(prof, "kind", None),
                                        method=str(getattr(prof, "method", ""))))
            row["match"] = match(row["dfcn"], row["bvp"])
            at = [p for p in row["bvp"] if p["tol"] == SLAB_BVP_TOL]
            if row["dfcn"] and at:
                row["speedup_at_1e-8"] = at[0]["time"] / row["dfcn"][0]["time"]
            rows.append(row)
    return rows


# ----------------------------------------------------------------------------
# 2. Vertical slab (numerical BVP inside dfcn)
# ----------------------------------------------------------------------------
def bench_vertical(timer, quick):
    """Fig. solnv data at several depths and tolerances.

    Each setting runs in a child process with a time limit (the numerical
    BVP can be slow); at a depth, tighter tolerances are skipped once a
    looser one ran out of time.
    """
    if not have("slab"):
        return []
    depths = (1.0,) if quick else (1.0, 10.0, 100.0, 1000.0)
    tols = (1e-6,) if quick else (1e-4, 1e-6, 1e-8, 1e-10)
    limit = 5.0 if quick else 90.0
    rows = []
    for d in depths:
        timed_out = False
        for tol in tols:
            row = dict(d=d, tol=tol, limit=limit)
            if timed_out:
                row.update(time=None, converged=False,
                           message="skipped (looser tolerance timed out)")
            else:
                got = run_with_timeout(_vertical_case, (timer, d, tol), limit)
                if got is None:
                    timed_out = True
                    row.update(time=None, converged=False,
                               message=f"no result within {limit:g} s")
                else:
                    row.update(got)
            rows.append(row)
    return rows


def bench_numerical_check(R, timer, quick):
    """dfcn's numerical BVP (``method="bvp"``) on the horizontal case I,
    where the mpmath closed form gives its true error."""
    if not have("slab"):
        return []
    depths = (10.0,) if quick else refs.SLAB_DEPTHS
    tols = (1e-6,) if quick else (1e-4, 1e-6, 1e-8, 1e-10)
    limit = 5.0 if quick else 90.0
    a, b = refs.SLAB_CASES["I"]
    rows = []
    for d in depths:
        ref = R["slab"][f"I:{d:g}"]
        for tol in tols:
            got = run_with_timeout(_numerical_case, (timer, a, b, d, tol, ref), limit)
            rows.append(dict(d=d, tol=tol, **(got or dict(
                time=None, message=f"no result within {limit:g} s"))))
    return rows


def _numerical_case(timer, a, b, d, tol, ref):
    slab = api("slab")
    z = np.asarray(ref["z"])
    try:
        t, prof = timer(lambda: slab(Star("horizontal"), a, b, d, z, tol=tol,
                                     method="bvp"))
    except Exception as exc:  # report, never abort the benchmark
        return dict(time=None, message=repr(exc)[:160])
    err = slab_error(prof.P[1], prof.P[2], prof.P[3], ref)
    est = _as_float(getattr(prof, "error_estimate", None))
    return dict(time=t, error=err, estimate=est,
                converged=bool(getattr(prof, "converged", True)),
                bounded=None if est is None or not _finite(err) else bool(err <= est),
                message=str(getattr(prof, "message", ""))[:160])


def _vertical_case(timer, d, tol):
    star, slab = Star("vertical"), api("slab")
    try:
        t, prof = timer(lambda: slab(star, VERTICAL_TOP, VERTICAL_BOTTOM, d,
                                     tol=tol))
    except Exception as exc:  # report, never abort the benchmark
        return dict(time=None, converged=False, message=repr(exc)[:160])
    P = np.asarray(prof.P)
    szz = np.asarray(prof.sigma_zz)
    bc = max(max(abs(P[n, 0] - v) / v for n, v in VERTICAL_TOP.items()),
             max(abs(P[n, -1] - v) / v for n, v in VERTICAL_BOTTOM.items()))
    return dict(time=t, converged=bool(getattr(prof, "converged", True)),
                error_estimate=_as_float(getattr(prof, "error_estimate", None)),
                bc_error=float(bc),
                sigma_zz_variation=float(np.ptp(szz) / np.abs(szz).max()),
                residual=_ode_residual(star, prof, d),
                nz=int(P.shape[1]), positive=bool(P.min() > 0),
                message=str(getattr(prof, "message", ""))[:160])


def run_with_timeout(fn, args, limit):
    """``fn(*args)`` in a forked child; ``None`` if it takes over ``limit`` s."""
    ctx = multiprocessing.get_context("fork")
    recv, send = ctx.Pipe(duplex=False)

    def target():
        with np.errstate(all="ignore"):
            send.send(fn(*args))

    proc = ctx.Process(target=target, daemon=True)
    proc.start()
    try:
        if recv.poll(limit):
            return recv.recv()
        return None
    finally:
        if proc.is_alive():
            proc.terminate()
        proc.join()


def _as_float(v):
    try:
        return float(np.max(v))
    except (TypeError, ValueError):
        return None


def _ode_residual(star, prof, d):
    """max |vz dP/dz - R(P)| / max P of the returned solution.

    ``dP/dz`` by central differences (step 1e-6) of the profile's own
    evaluator (``prof.at(z)`` or ``prof(z)``), at 401 depths that avoid the
    faces; the step is far below the mesh spacing, so for a piecewise
    polynomial interpolant the stencil sits inside one piece.
    """
    ev = getattr(prof, "at", None) or (prof if callable(prof) else None)
    if ev is None:
        return None
    z = np.linspace(0.02 * d, 0.98 * d, 401)
    h = 1e-6 * max(1.0, d / 10)
    try:
        Pm, P0, Pp = (np.asarray(_P(ev(z + k * h))) for k in (-1, 0, 1))
    except Exception:
        return None
    res = star.vz[:, None] * (Pp - Pm) / (2 * h) - dfcn.boltzmann(P0)
    return float(np.abs(res).max() / np.abs(P0).max())


def _P(out):
    return out.P if hasattr(out, "P") else out


# ----------------------------------------------------------------------------
# 3. Spectrum: batched dfcn.spectrum vs a loop of eig
# ----------------------------------------------------------------------------
def spectrum_error(kap, ref_re, ref_im):
    """Largest relative eigenvalue error, eigenvalues matched optimally."""
    worst = 0.0
    for row, rr, ri in zip(kap, ref_re, ref_im):
        ref = np.asarray(rr) + 1j * np.asarray(ri)
        best = min(np.max(np.abs(row[list(perm)] - ref) / np.abs(ref))
                   for perm in itertools.permutations(range(len(ref))))
        worst = max(worst, best)
    return float(worst)


def bench_spectrum(R, timer, quick):
    sizes = (100, 10_000) if quick else (100, 1000, 10_000, 100_000)
    rows = []
    for orient, spec in R["spectrum"].items():
        star, p = Star(orient), spec["p"]
        qsub = np.asarray(spec["q"])
        for n in sizes:
            q = np.sort(np.r_[qsub, np.geomspace(1e-3, 1e3, n - qsub.size)])
            where = np.searchsorted(q, qsub)
            row = dict(star=orient, p=p, n=n, dfcn=[], base=[])
            t, kap = timer(lambda: baselines.spectrum_eig_loop(star, p, q))
            row["base"].append(dict(time=t, error=spectrum_error(
                kap[where], spec["re"], spec["im"]), ok=True))
            if have("spectrum"):
                spectrum = api("spectrum")
                t, kap = timer(lambda: spectrum(star, p, q))
                row["dfcn"].append(dict(time=t, error=spectrum_error(
                    np.asarray(kap)[where], spec["re"], spec["im"])))
                row["speedup"] = row["base"][0]["time"] / t
            row["match"] = match(row["dfcn"], row["base"])
            rows.append(row)
    return rows


# ----------------------------------------------------------------------------
# 4. Response: dfcn.response vs the paper's recipe
# ----------------------------------------------------------------------------
def _load():
    return api('GaussianLoad')({0: 1.0, 1: 1.0}, refs.RESPONSE_WIDTH)


def _clear_response_caches(modules=("dfcn.response",)):
    """Empty every cache the given modules keep, so timings are cold (the
    default: the response's own; with ``dfcn.spectrum`` too, also the
    per-fixed-point data, as for a first call at a new ``p``; and
    ``dfcn.fixed``, the tilt of rotated stars)."""
    for name in modules:
        mod = sys.modules.get(name)
        for obj in vars(mod).values() if mod else ():
            clear = getattr(obj, "cache_clear", None)
            if callable(clear):
                clear()


def bench_response(R, timer, quick):
    star, p = Star("horizontal"), refs.RESPONSE_P
    depths = (1.0, 1000.0) if quick else refs.RESPONSE_DEPTHS
    rtols = (1e-3, 1e-6) if quick else (1e-2, 1e-3, 1e-4, 1e-6, 1e-8, 1e-10)
    amps = {0: 1.0, 1: 1.0}
    rows = []
    for z in depths:
        x = refs.response_x(z)
        stored = R["response"][f"{z:g}"]
        ref = refs.response_reference_double(z, x)
        scale = float(np.abs(ref).max())
        valid = float(np.max(np.abs(ref[stored["x_index"]] - stored["sigma_zz"])) / scale)
        row = dict(z=z, nx=x.size, ref_vs_mpmath=valid, recipe=[], dfcn=[])
        t, out = timer(lambda: baselines.response_paper_recipe(
            star, p, amps, refs.RESPONSE_WIDTH, x, z))
        row["recipe"].append(dict(time=t, ok=True, error=float(
            np.abs(out.sigma_zz - ref).max() / scale)))
        if have("response", "GaussianLoad"):
            load, response = _load(), api("response")
            for rtol in rtols:
                def call():
                    _clear_response_caches()
                    return response(star, p, load, x, z, rtol=rtol)
                try:
                    t, res = timer(call)
                except Exception as exc:
                    row["dfcn"].append(dict(rtol=rtol, time=None, error=None,
                                            message=repr(exc)[:160]))
                    continue
                szz = np.asarray(res.sigma_zz).reshape(-1)
                err = float(np.abs(szz - ref).max() / scale)
                est = _as_float(getattr(res, "error_estimate", None))
                # The reference is good to about `valid` (its difference
                # from mpmath): closer than that, the comparison is moot.
                bounded = None if est is None else (
                    "yes" if err <= est else
                    ("within reference accuracy" if err <= est + 2 * valid else "no"))
                row["dfcn"].append(dict(rtol=rtol, time=t, error=err,
                                        estimate=est, bounded=bounded))
            # Warm: a new depth on a ResponseSolver that has answered a
            # nearby one (the explorer's depth slider), at rtol 1e-3.
            # Each timing on a fresh solver, so that z itself is new to it.
            solver_cls = api("ResponseSolver")
            if solver_cls is not None:
                t = np.inf
                for _ in range(2 if quick else 7):
                    _clear_response_caches()
                    solver = solver_cls(star, p, load, 1e-3)
                    solver.evaluate(x, 1.05 * z)
                    t0 = time.perf_counter()
                    res = solver.evaluate(x, z)
                    t = min(t, time.perf_counter() - t0)
                szz = np.asarray(res.sigma_zz).reshape(-1)
                row["warm"] = dict(rtol=1e-3, time=t, error=float(
                    np.abs(szz - ref).max() / scale))
            # New fixed point: the per-fixed-point spectral data (the
            # characteristic polynomial, the deflation) are not cached
            # either, as for a first call at a new p (the explorer's p
            # slider).
            def first():
                _clear_response_caches(("dfcn.response", "dfcn.spectrum",
                                        "dfcn.fixed"))
                return response(star, p, load, x, z, rtol=1e-3)
            t, res = timer(first)
            szz = np.asarray(res.sigma_zz).reshape(-1)
            row["new_fp"] = dict(rtol=1e-3, time=t, error=float(
                np.abs(szz - ref).max() / scale))
        row["match"] = match([d for d in row["dfcn"] if d["time"]], row["recipe"])
        rows.append(row)
    return rows


def response_targets(rows):
    """The two response targets of the brief, evaluated on ``rows``."""
    by_z = {r["z"]: r for r in rows}
    out = {}
    if 1.0 in by_z:
        r1 = by_z[1.0]
        e1 = r1["recipe"][0]["error"]
        out["recipe_err_z1"] = e1
        speed = {}
        for r in rows:
            cand = [d["time"] for d in r["dfcn"] if d["time"] and _finite(d["error"])
                    and d["error"] <= e1]
            speed[r["z"]] = (r["recipe"][0]["time"] / min(cand)) if cand else None
        out["speedup_at_recipe_err_z1"] = speed
    deep = {}
    for r in rows:
        if r["z"] >= 100:
            best = [d["error"] for d in r["dfcn"] if _finite(d["error"])]
            deep[r["z"]] = dict(recipe_err=r["recipe"][0]["error"],
                                dfcn_best=min(best) if best else None)
    out["deep"] = deep
    return out


# ----------------------------------------------------------------------------
# 5. Explorer latency (written by benchmarks/app_latency.py)
# ----------------------------------------------------------------------------
def app_latency(run_it):
    """The explorer's latency numbers; runs ``app_latency.py`` first when
    asked (it starts servers and a browser: its own process group, which is
    interrupted as a whole if it overruns)."""
    if run_it and APP_SCRIPT.exists():
        proc = subprocess.Popen([sys.executable, str(APP_SCRIPT)], cwd=ROOT,
                                stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL,
                                start_new_session=True)
        try:
            proc.wait(timeout=900)
        except subprocess.TimeoutExpired:
            for sig, wait in ((signal.SIGINT, 20), (signal.SIGKILL, 10)):
                try:
                    os.killpg(proc.pid, sig)
                    proc.wait(timeout=wait)
                    break
                except (subprocess.TimeoutExpired, ProcessLookupError):
                    continue
    if APP_JSON.exists():
        try:
            return json.loads(APP_JSON.read_text())
        except json.JSONDecodeError:
            return {"error": "app_latency.json is not valid JSON"}
    return None


def _flatten(d, prefix=""):
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            yield from _flatten(v, key + ".")
        else:
            yield key, v


# ----------------------------------------------------------------------------
# Report
# ----------------------------------------------------------------------------
def _met(flag):
    return "-" if flag is None else ("**met**" if flag else "**not met**")


def targets(res):
    """(description, measured, met) for every target of the brief."""
    rows = []
    slab = res["slab"]
    if any(r["dfcn"] for r in slab):
        sp = [r.get("speedup_at_1e-8") for r in slab]
        er = [r["dfcn"][0]["error"] for r in slab if r["dfcn"]]
        ok = all(s is not None and s >= SLAB_SPEEDUP for s in sp) and \
            all(_finite(e) and e <= SLAB_ERR for e in er)
        rows.append(("Slab: closed form >= 100x faster than solve_bvp at tol 1e-8, "
                     "with error <= 1e-12, at every depth (both cases)",
                     f"speed-up {min(s for s in sp if s):.3g}x .. "
                     f"{max(s for s in sp if s):.3g}x; dfcn error <= {max(er):.1e}", ok))
    else:
        rows.append(("Slab: closed form >= 100x faster than solve_bvp at 1e-8 with 1e-12 error",
                     "dfcn.slab not available", None))
    spec = [r for r in res["spectrum"] if r["n"] == SPEC_N]
    if spec and all(r["dfcn"] for r in spec):
        parts, ok = [], True
        for r in spec:
            e_d, e_b = r["dfcn"][0]["error"], r["base"][0]["error"]
            parts.append(f"{r['star']}: {r['speedup']:.3g}x, error dfcn {e_d:.1e} / "
                         f"loop {e_b:.1e}")
            ok &= r["speedup"] >= SPEC_SPEEDUP and e_d <= SPEC_ERR
        rows.append(("Spectrum: 1e4 wavenumbers >= 20x faster than the per-q eig loop, "
                     "at 1e-12 accuracy", "; ".join(parts), ok))
    else:
        rows.append(("Spectrum: 1e4 wavenumbers >= 20x faster than the eig loop",
                     "dfcn.spectrum not available", None))
    rt = res.get("response_targets", {})
    sp = rt.get("speedup_at_recipe_err_z1", {})
    if sp and sp.get(1.0) is not None:
        rows.append(("Response: one depth, 1000 x, at the error the recipe reaches at z = 1 "
                     f"({rt['recipe_err_z1']:.1e}): >= 100x faster than the recipe",
                     f"{sp[1.0]:.3g}x at z = 1", sp[1.0] >= RESP_SPEEDUP))
    else:
        rows.append(("Response: >= 100x faster than the recipe at its z = 1 error",
                     "dfcn.response not available or did not reach that error", None))
    deep = rt.get("deep", {})
    bad = {z: v for z, v in deep.items() if v["recipe_err"] > RESP_BAD}
    if bad and all(v["dfcn_best"] is not None for v in bad.values()):
        rows.append(("Response: at z >= 100 where the recipe's error exceeds 1e-2, "
                     "dfcn reaches 1e-6 or better",
                     "; ".join(f"z = {float(z):g}: recipe {v['recipe_err']:.1e}, dfcn "
                               f"{v['dfcn_best']:.1e}" for z, v in bad.items()),
                     all(v["dfcn_best"] <= RESP_DEEP_ERR for v in bad.values())))
    elif bad:
        rows.append(("Response: dfcn reaches 1e-6 where the recipe exceeds 1e-2",
                     "dfcn.response not available", None))
    return rows


def write_report(res, path, figure):
    L = []
    m = res["meta"]
    L += ["# dfcn: speed against error", "",
          f"Generated by `{m['command']}` on {m['date']} "
          f"({m['machine']}; Python {m['python']}, NumPy {m['numpy']}, "
          f"SciPy {m['scipy']}). Mode: **{m['mode']}**.", "",
          "Times are the best of several repeats (`time.perf_counter`, warm-up "
          "first) in one process; only ratios between methods in the same run "
          "are meaningful. Errors are against high-precision references "
          "(mpmath, 40+ digits; see `benchmarks/references.py`).", "",
          f"![speed against error]({figure.name})", "",
          "## Targets", "", "| target | measured | |", "|---|---|---|"]
    for desc, meas, ok in targets(res):
        L.append(f"| {desc} | {meas} | {_met(ok)} |")

    L += ["", "## Slab profiles, horizontal star (Eq. hp13, Eq. solns)", "",
          "dfcn: `dfcn.slab(Star('horizontal'), a, b, d, z)` (closed form). "
          "Baseline: `scipy.integrate.solve_bvp` on Eq. hp13 (101-node mesh, "
          "constant guess (a, b), max_nodes 1e5). Error: max relative error "
          "of P1, P2, P3 on 201 uniform depths, against Eq. solns in mpmath. "
          "Case I: a = b = 3 (tanh branch, transition at d/2); case III: "
          "a = 0.5, b = 0.25 (tan branch). A solve_bvp run counts as failed "
          "when it says so or when its error is > 1000 tol (it 'converged' "
          "to another, unphysical solution).", "",
          "| case | d | dfcn time | dfcn error | solve_bvp @1e-8 time | error | status "
          "| speed-up @1e-8 | matched error | dfcn/bvp time at matched error "
          "| error at bvp's fastest time: bvp / dfcn |",
          "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in res["slab"]:
        at = next((p for p in r["bvp"] if p["tol"] == SLAB_BVP_TOL), None)
        dd = r["dfcn"][0] if r["dfcn"] else {}
        mt = r["match"]
        L.append(f"| {r['case']} | {r['d']:g} | {fmt_t(dd.get('time'))} | "
                 f"{fmt_e(dd.get('error'))} | {fmt_t(at['time'])} | {fmt_e(at['error'])} | "
                 f"{_status(at)} | {fmt_r(r.get('speedup_at_1e-8'))} | {fmt_e(mt['eps'])} | "
                 f"{fmt_r(mt['ratio'])} | {fmt_e(mt['err_base_at_t'])} / "
                 f"{fmt_e(mt['err_dfcn_at_t'])} |")
    L += ["", "solve_bvp at every tolerance:", "",
          "| case | d | tol | time | error | nodes | status |", "|---|---|---|---|---|---|---|"]
    for r in res["slab"]:
        for p in r["bvp"]:
            L.append(f"| {r['case']} | {r['d']:g} | {p['tol']:g} | {fmt_t(p['time'])} | "
                     f"{fmt_e(p['error'])} | {p['nodes']} | {_status(p)} |")

    L += ["", "## Slab profiles, vertical star (numerical BVP, Fig. solnv data)", ""]
    if res["vertical"]:
        L += ["Boundary data of Fig. solnv: P0(0) = 4, P1(0) = P5(0) = 2.5, "
              "P3(d) = 4, P2(d) = P4(d) = 2.5. No closed form exists; the columns "
              "are dfcn's own error estimate and independent checks: boundary "
              "conditions, the spread of sigma_zz (force balance: constant), and "
              "the ODE residual |vz dP/dz - R(P)| / max P with dP/dz by central "
              "differences (step 1e-6) of the returned interpolant.", "",
              "| d | tol | time | converged | error estimate | BC error | "
              "sigma_zz spread | ODE residual | positive | message |",
              "|---|---|---|---|---|---|---|---|---|---|"]
        for r in res["vertical"]:
            if r.get("time") is None:
                L.append(f"| {r['d']:g} | {r['tol']:g} | - | no | - | - | - | - | "
                         f"- | {_cell(r.get('message', ''))} |")
                continue
            L.append(f"| {r['d']:g} | {r['tol']:g} | {fmt_t(r['time'])} | "
                     f"{'yes' if r['converged'] else 'no'} | {fmt_e(r['error_estimate'])} | "
                     f"{fmt_e(r['bc_error'])} | {fmt_e(r['sigma_zz_variation'])} | "
                     f"{fmt_e(r['residual'])} | {'yes' if r['positive'] else 'no'} | "
                     f"{_cell(r.get('message', ''))} |")
    else:
        L.append("dfcn.slab not available in this run.")
    if res.get("numerical"):
        L += ["", "The same numerical solver (`method='bvp'`) on the horizontal case I "
              "(a = b = 3), where the mpmath closed form gives its true error "
              "(max relative error of P1, P2, P3 on 201 depths):", "",
              "| d | tol | time | converged | true error | error estimate | bounds? | "
              "closed-form time |", "|---|---|---|---|---|---|---|---|"]
        closed = {r["d"]: r["dfcn"][0]["time"] for r in res["slab"]
                  if r["case"] == "I" and r["dfcn"]}
        for r in res["numerical"]:
            bnd = {None: "-", True: "yes", False: "**no**"}[r.get("bounded")]
            L.append(f"| {r['d']:g} | {r['tol']:g} | {fmt_t(r.get('time'))} | "
                     f"{'yes' if r.get('converged') else 'no'} | {fmt_e(r.get('error'))} | "
                     f"{fmt_e(r.get('estimate'))} | {bnd} | {fmt_t(closed.get(r['d']))} |")

    L += ["", "## Spectra kappa(q) (Eq. linearh)", "",
          "dfcn: `dfcn.spectrum(star, p, q)` (batched). Baseline: the same reduced "
          "M(q) (`dfcn.linear.fourier_operator`, built batched, included in the "
          "time), then a Python loop of `numpy.linalg.eigvals`. q: geometric "
          "1e-3 .. 1e3 plus 13 reference wavenumbers; error: largest relative "
          "eigenvalue error at those 13 against mpmath.eig (40 digits).", "",
          "| star, p | n_q | dfcn time | dfcn error | loop time | loop error | "
          "loop/dfcn time | dfcn/loop time at matched error | error within the "
          "loop's time: loop / dfcn |",
          "|---|---|---|---|---|---|---|---|---|"]
    for r in res["spectrum"]:
        dd = r["dfcn"][0] if r["dfcn"] else {}
        b, mt = r["base"][0], r["match"]
        L.append(f"| {r['star']}, {r['p']:g} | {r['n']} | {fmt_t(dd.get('time'))} | "
                 f"{fmt_e(dd.get('error'))} | {fmt_t(b['time'])} | {fmt_e(b['error'])} | "
                 f"{fmt_r(r.get('speedup'))} | {fmt_r(mt['ratio'])} | "
                 f"{fmt_e(mt['err_base_at_t'])} / {fmt_e(mt['err_dfcn_at_t'])} |")

    L += ["", "## Response to a localised load (Eq. responseform, Fig. hhresponse)", "",
          "Horizontal star, p = 3, load P0 = P1 = exp(-x^2/0.4) (the paper's "
          "a_j = exp(-q^2/10)), sigma_zz at 1000 x points spanning both peaks "
          "(|x| <= 3 + 1.2 c z + 6 sqrt(2 D z)). Recipe: q = (n - 1/2) 0.01, "
          "n <= 1000, one eig per q, direct cosine sum. Error: max |sigma_zz - "
          "ref| / max |ref| at that depth. Reference: fine composite "
          "Gauss-Legendre quadrature in double precision, validated against "
          "mpmath (40 digits) at 4 x per depth (column 'ref vs mpmath'). dfcn "
          "timings are cold: response caches are cleared before every call.", "",
          "| z | ref vs mpmath | recipe time | recipe error | dfcn rtol | dfcn time | "
          "dfcn error | estimate | bounds? | recipe/dfcn time |",
          "|---|---|---|---|---|---|---|---|---|---|"]
    for r in res["response"]:
        rc = r["recipe"][0]
        first = True
        for d in r["dfcn"] or [{}]:
            lead = (f"| {r['z']:g} | {fmt_e(r['ref_vs_mpmath'])} | {fmt_t(rc['time'])} | "
                    f"{fmt_e(rc['error'])} |" if first else "| | | | |")
            first = False
            if not d:
                L.append(lead + " - | not available | | | | |")
                continue
            sp = rc["time"] / d["time"] if d.get("time") else None
            bnd = {None: "-", "no": "**no**"}.get(d.get("bounded"), d.get("bounded"))
            L.append(lead + f" {d['rtol']:g} | {fmt_t(d.get('time'))} | {fmt_e(d.get('error'))} | "
                     f"{fmt_e(d.get('estimate'))} | {bnd} | {fmt_r(sp)} |")
    L += ["", "Per depth, matched: the finest error both reach, dfcn/recipe time to "
          "reach it, and the best error each reaches within the recipe's time.", "",
          "| z | matched error | dfcn/recipe time | error within the recipe's time: "
          "recipe / dfcn |", "|---|---|---|---|"]
    for r in res["response"]:
        mt = r["match"]
        L.append(f"| {r['z']:g} | {fmt_e(mt['eps'])} | {fmt_r(mt['ratio'])} | "
                 f"{fmt_e(mt['err_base_at_t'])} / {fmt_e(mt['err_dfcn_at_t'])} |")
    warm = [r for r in res["response"] if r.get("warm")]
    if warm:
        L += ["", "Warm (not a target; the explorer's depth slider): "
              "`ResponseSolver(..., rtol=1e-3).evaluate(x, z)` on a fresh "
              "solver that has answered z' = 1.05 z only (best of 7); mostly "
              "exponentials, transforms and the error control run, plus any "
              "wavenumbers z needs beyond those of z'. New fixed point (not a "
              "target; the p slider): the same cold call at rtol 1e-3 with the "
              "per-fixed-point caches of `dfcn.spectrum` and `dfcn.fixed` cleared too (the "
              "cold rows above keep them):", "",
              "| z | warm time | error | recipe/warm time | new fixed point time "
              "| recipe/new fixed point time |", "|---|---|---|---|---|---|"]
        for r in warm:
            w, nf = r["warm"], r.get("new_fp")
            rec = r['recipe'][0]['time']
            L.append(f"| {r['z']:g} | {fmt_t(w['time'])} | {fmt_e(w['error'])} | "
                     f"{fmt_r(rec / w['time'])} | "
                     + (f"{fmt_t(nf['time'])} | {fmt_r(rec / nf['time'])} |"
                        if nf else "- | - |"))
    rt = res.get("response_targets", {})
    if rt.get("speedup_at_recipe_err_z1"):
        L += ["", f"At the recipe's z = 1 error ({fmt_e(rt['recipe_err_z1'])}), recipe "
              "time / fastest dfcn time reaching it, per depth: " +
              ", ".join(f"z = {float(z):g}: {fmt_r(v)}"
                        for z, v in rt["speedup_at_recipe_err_z1"].items()) + "."]

    L += ["", "## Explorer latency", ""]
    app = res.get("app")
    if app:
        L += ["From `benchmarks/out/app_latency.json` (written by "
              "`benchmarks/app_latency.py`: slider change to data update in "
              "headless Chromium, Panel's 50 ms debounce included):", "",
              "| run | quantity | n | median | p95 |", "|---|---|---|---|---|"]
        rest = {}
        for section, val in app.items():
            stats = val if isinstance(val, dict) else {}
            timed = {k: v for k, v in stats.items()
                     if isinstance(v, dict) and "median_ms" in v}
            for name, v in timed.items():
                L.append(f"| {section} | {_cell(name)} | {v.get('n', '-')} | "
                         f"{v['median_ms']:.0f} ms | {v.get('p95_ms', float('nan')):.0f} ms |")
            if not isinstance(val, dict):
                rest[section] = val
            elif len(timed) < len(val):
                rest[section] = {k: v for k, v in val.items() if k not in timed}
        if rest:
            L += ["", "| other | value |", "|---|---|"]
            L += [f"| {_cell(k)} | {_cell(v)} |" for k, v in _flatten(rest)]
    else:
        L.append("`benchmarks/out/app_latency.json` not present in this run "
                 "(`--quick` never runs the app benchmark).")
    for name in SECTIONS + FULL_SECTIONS:
        if res.get(name) is not None:
            L += ["", importlib.import_module(f"bench_{name}").report(res[name])]
    L.append("")
    path.write_text("\n".join(L))


def _cell(text):
    return str(text).replace("|", "/").replace("\n", " ")


def _status(p):
    if p["ok"]:
        return "ok"
    if not p["success"]:
        return "failed: " + _cell(p["message"].split(".")[0][:60])
    return ("converged to a wrong solution" +
            (" (negative densities)" if p.get("negative") else ""))


# ----------------------------------------------------------------------------
# Figure
# ----------------------------------------------------------------------------
def plot(res, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lo, hi = 1e-17, 1e2
    clip = lambda e: hi if not _finite(e) else min(max(e, lo), hi)  # noqa: E731
    fig, axes = plt.subplots(2, 2, figsize=(12, 9))
    cmap = plt.get_cmap("viridis")

    ax = axes[0, 0]
    depths = refs.SLAB_DEPTHS
    for r in res["slab"]:
        col = cmap(depths.index(r["d"]) / max(1, len(depths) - 1))
        mk = "o" if r["case"] == "I" else "s"
        pts = sorted(r["bvp"], key=lambda p: p["tol"])
        ax.plot([clip(p["error"]) for p in pts], [p["time"] for p in pts], "-",
                color=col, marker=mk, mfc="none", alpha=0.8)
        for p in pts:
            if not p["ok"]:
                ax.plot(clip(p["error"]), p["time"], "x", color="red", ms=9)
        for p in r["dfcn"]:
            ax.plot(clip(p["error"]), p["time"], mk, color=col, ms=8)
    ax.set_title("Slab (horizontal): dfcn filled, solve_bvp open (x = failed)\n"
                 "o case I, s case III; colour = depth 1 .. 1e3")
    ax = axes[0, 1]
    for i, r in enumerate(res["spectrum"]):
        col = cmap(math.log10(r["n"]) / 5)
        mk = "o" if r["star"] == "horizontal" else "^"
        b = r["base"][0]
        ax.plot(clip(b["error"]), b["time"], mk, mfc="none", color=col, ms=9)
        for p in r["dfcn"]:
            ax.plot(clip(p["error"]), p["time"], mk, color=col, ms=9)
            ax.annotate(f"{r['n']:.0e}", (clip(p["error"]), p["time"]), fontsize=7)
    ax.set_title("Spectrum: dfcn filled, eig loop open\n"
                 "o horizontal p=3, ^ vertical p=2; label = number of q")
    ax = axes[1, 0]
    zs = [r["z"] for r in res["response"]]
    for r in res["response"]:
        col = cmap(zs.index(r["z"]) / max(1, len(zs) - 1))
        rc = r["recipe"][0]
        ax.plot(clip(rc["error"]), rc["time"], "D", mfc="none", color=col, ms=9,
                label=f"z = {r['z']:g}")
        pts = [d for d in r["dfcn"] if d.get("time")]
        ax.plot([clip(d["error"]) for d in pts], [d["time"] for d in pts], "o-",
                color=col)
    ax.legend(fontsize=8)
    ax.set_title("Response (1000 x): dfcn over rtol (filled), paper recipe (open)")
    ax = axes[1, 1]
    vs = [r for r in res["vertical"] if r.get("time") and r.get("error_estimate")]
    vd = sorted({r["d"] for r in vs})
    for d in vd:
        pts = sorted((r for r in vs if r["d"] == d), key=lambda r: r["tol"])
        ax.plot([clip(r["error_estimate"]) for r in pts], [r["time"] for r in pts],
                "o-", label=f"d = {d:g}")
    if vd:
        ax.legend(fontsize=8)
    ax.set_title("Vertical slab (dfcn BVP): time vs its error estimate")
    for ax in axes.ravel():
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlim(lo / 3, hi * 3)           # errors beyond 1e2 sit at 1e2
        ax.set_xlabel("error")
        ax.set_ylabel("time [s]")
        ax.grid(True, which="major", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ----------------------------------------------------------------------------
def main(argv=None):
    ap = argparse.ArgumentParser(description="dfcn speed-against-error benchmark")
    ap.add_argument("--quick", action="store_true",
                    help="solvers only, fewer settings and repeats (< 30 s)")
    ap.add_argument("--out", type=Path, default=OUT, help="output directory")
    ap.add_argument("--app", action="store_true",
                    help="run benchmarks/app_latency.py first (full mode; it "
                         "serves the app and drives Chromium, a few minutes); "
                         "otherwise the existing out/app_latency.json is used")
    ap.add_argument("--refresh-references", action="store_true",
                    help="recompute benchmarks/references.json first (~2 min)")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.refresh_references or not refs.JSON_PATH.exists():
        refs.main(["--out", str(refs.JSON_PATH)])
    R = refs.load()
    timer = Timer(repeat=2, budget=0.005) if args.quick else Timer(repeat=7, budget=0.05)
    t0 = time.perf_counter()
    res = {"meta": dict(
        command="python benchmarks/run.py" + (" --quick" if args.quick else ""),
        mode="quick" if args.quick else "full",
        date=_dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        machine=f"{platform.machine()}, {os.cpu_count()} cores",
        python=platform.python_version(), numpy=np.__version__,
        scipy=scipy.__version__)}
    with np.errstate(all="ignore"):
        for name, fn in (("slab", lambda: bench_slab(R, timer, args.quick)),
                         ("vertical", lambda: bench_vertical(timer, args.quick)),
                         ("numerical", lambda: bench_numerical_check(R, timer, args.quick)),
                         ("spectrum", lambda: bench_spectrum(R, timer, args.quick)),
                         ("response", lambda: bench_response(R, timer, args.quick))):
            t1 = time.perf_counter()
            res[name] = fn()
            print(f"{name}: {time.perf_counter() - t1:.1f} s", flush=True)
        for name in SECTIONS + (() if args.quick else FULL_SECTIONS):
            t1 = time.perf_counter()
            res[name] = importlib.import_module(f"bench_{name}").run(args.quick)
            print(f"{name}: {time.perf_counter() - t1:.1f} s", flush=True)
    res["response_targets"] = response_targets(res["response"])
    res["app"] = None if args.quick else app_latency(run_it=args.app)
    res["meta"]["seconds"] = time.perf_counter() - t0
    fig = args.out / "speed_vs_error.png"
    plot(res, fig)
    write_report(res, args.out / "report.md", fig)
    (args.out / "results.json").write_text(json.dumps(res, indent=1, default=_json) + "\n")
    for desc, meas, ok in targets(res):
        print(f"[{'-' if ok is None else ('met' if ok else 'NOT met')}] {desc}: {meas}")
    print(f"wrote {args.out / 'report.md'} and {fig.name} "
          f"({res['meta']['seconds']:.1f} s)")
    return 0


def _json(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.bool_):
        return bool(o)
    raise TypeError(type(o))


if __name__ == "__main__":
    sys.exit(main())
