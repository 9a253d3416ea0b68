"""Every public function under hostile input: a finite result or a clear error.

For each public function of dfcn a valid call is written out once, argument by
argument; the fuzzer then replaces one argument at a time by a value from a
pool of extreme floats, huge integers, wrong types and wrong shapes, in a
seeded order and a bounded number of calls.  The only acceptable outcomes are

* a result whose every floating-point number is finite (``inf`` only where
  the function documents it as an answer, e.g. "no critical depth below
  ``max_depth``"), or
* ``ValueError`` / ``TypeError`` whose message names the argument that was
  replaced,

with no warning escaping (warnings are errors here) and within a time and a
memory bound.  Anything else -- ``OverflowError``, ``RuntimeError``,
``LinAlgError``, ``AttributeError``, ``MemoryError``, a NaN in a result, a
warning, a call that runs away -- fails the test and names the call.
"""

from __future__ import annotations

import dataclasses
import math
import random
import resource
import threading
import time
import warnings

import numpy as np
import pytest

import dfcn

#: Scalars that break naive checks: signed zeros, subnormals, values next to
#: the usual boundaries, the float limits, non-finite values, integers beyond
#: the float range, and values of the wrong type.
SCALARS = [
    0.0, -0.0, 5e-324, 1e-300, 1e-12, -1e-12, 1.0 + 1e-12, 1.0 - 1e-12, 1e-3,
    0.5, 2.0, 1e8, 1e15, 1e300, 1e308, -1e308, -1.0, math.inf, -math.inf,
    math.nan, 10**400, -10**400, 2**63, True, False, None, "abc", "3",
    1 + 1j, [1.0, 2.0], np.float32(2.5), np.int64(7), np.array([2.0]),
    {}, object(),
]

#: Arrays of every bad kind: empty, non-finite, extreme, ragged, complex,
#: the wrong dimension, the wrong type.
ARRAYS = [
    [], [math.nan], [math.inf], [-math.inf], [1e308, -1e308], [5e-324],
    [[1.0, 2.0], [3.0]], [[1.0, 2.0], [3.0, 4.0]], np.array([1 + 1j]),
    np.zeros((2, 2, 2)), "abc", None, 3.0, [True, False], [10**400],
    np.array(["a", "b"]), [0.0, 1e-300, 1.0],
]

#: Star arguments: names, angles of every kind, wrong types.
STARS = ["horizontal", "vertical", "sideways", "", 0.2, -0.2, 1e-12, -1e-12,
         1e15, 1e308, math.nan, math.inf, 10**400, None, True, 3, [0.1]]

#: Loads for the response: mappings with bad keys/values and wrong types.
LOADS = [{0: 1e308, 1: 1e308}, {0: -1e308}, {0: math.nan}, {0: math.inf},
         {7: 1.0}, {-1: 1.0}, {"a": 1.0}, {0: 0.0}, {}, None, 3.0, "load",
         {0: 10**400}, {1.5: 1.0}]

#: Other words by which a message may name an argument.
ALIASES = {
    "star": ("orientation", "angle", "n "),
    "orientation": ("angle",),
    "fp": ("fixed point", "fixed_point"),
    "amplitudes": ("amplitude",),
}

MAX_SECONDS = 20.0        # one call
MAX_BYTES = 6 * 2**30     # address space while fuzzing (a runaway allocation fails)


def _fp():
    return dfcn.fixed_point("horizontal", 3.0)


def _ifp():
    return dfcn.icosa_fixed_point(2.0)


def _load():
    return dfcn.GaussianLoad({0: 1.0, 1: 1.0}, 0.63)


def _solver_evaluate(star, p, load, rtol, x, z):
    return dfcn.ResponseSolver(star, p, load, rtol).evaluate(x, z)


@dataclasses.dataclass(frozen=True)
class Case:
    """A valid call of one public function and the pool for each argument."""

    name: str
    call: object
    args: dict
    pools: dict
    allow_inf: bool = False
    calls: int = 48


def _cases():
    fp = _fp()
    P = np.asarray(fp.P)
    ifp = _ifp()
    x = np.linspace(-3.0, 3.0, 7)
    return [
        Case("Star", dfcn.Star, {"orientation": "vertical"},
             {"orientation": STARS}),
        Case("boltzmann", dfcn.boltzmann, {"P": P, "fusion": True},
             {"P": ARRAYS, "fusion": SCALARS}),
        Case("boltzmann_jacobian", dfcn.boltzmann_jacobian,
             {"P": P, "fusion": True}, {"P": ARRAYS, "fusion": SCALARS}),
        Case("stress", dfcn.stress, {"star": "horizontal", "P": P},
             {"star": STARS, "P": ARRAYS}),
        Case("fixed_point", dfcn.fixed_point, {"star": "horizontal", "p": 3.0},
             {"star": STARS, "p": SCALARS}),
        Case("fixed_point(anisotropy, tilt)", dfcn.fixed_point,
             {"star": "vertical", "anisotropy": 1.0, "tilt": 0.1},
             {"star": STARS, "anisotropy": SCALARS, "tilt": SCALARS}),
        Case("fixed_set_tangent", dfcn.fixed_set_tangent, {"fp": fp},
             {"fp": [None, 3.0, "fp", P, ifp]}),
        Case("poisson_ratios", dfcn.poisson_ratios,
             {"star": "vertical", "p": 2.0}, {"star": STARS, "p": SCALARS}),
        Case("low_q", dfcn.low_q, {"star": "vertical", "p": 2.0},
             {"star": STARS, "p": SCALARS}),
        Case("spectrum", dfcn.spectrum,
             {"star": "vertical", "p": 2.0, "q": [0.0, 0.5, 3.0]},
             {"star": STARS, "p": SCALARS, "q": ARRAYS}),
        Case("decaying_modes", dfcn.decaying_modes, {"fp": fp, "q": [0.5, 2.0]},
             {"fp": [None, 3.0, ifp], "q": ARRAYS}),
        Case("slow_branches", dfcn.slow_branches,
             {"star": "horizontal", "p": 3.0}, {"star": STARS, "p": SCALARS}),
        Case("GaussianLoad", dfcn.GaussianLoad,
             {"amplitudes": {0: 1.0}, "width": 0.5},
             {"amplitudes": LOADS, "width": SCALARS}),
        Case("response", dfcn.response,
             {"star": "horizontal", "p": 3.0, "load": _load(), "x": x,
              "z": [1.0], "rtol": 1e-6, "fields": "all"},
             {"star": STARS, "p": SCALARS, "load": LOADS, "x": ARRAYS,
              "z": ARRAYS + SCALARS, "rtol": SCALARS,
              "fields": ["sigma_xx", "", None, np.array([1, 2]), 3, True]}),
        Case("ResponseSolver.evaluate", _solver_evaluate,
             {"star": "vertical", "p": 2.0, "load": _load(), "rtol": 1e-6,
              "x": x, "z": [2.0]},
             {"star": STARS, "p": SCALARS, "rtol": SCALARS, "x": ARRAYS,
              "z": ARRAYS + SCALARS}),
        Case("asymptotic_response", dfcn.asymptotic_response,
             {"star": "horizontal", "p": 3.0, "x": x, "z": 50.0,
              "force_z": 1.0, "force_x": 0.0},
             {"star": STARS, "p": SCALARS, "x": ARRAYS, "z": SCALARS,
              "force_z": SCALARS, "force_x": SCALARS}),
        Case("flamant", dfcn.flamant,
             {"x": x, "z": 1.0, "force": 1.0, "force_x": 0.0},
             {"x": ARRAYS, "z": SCALARS, "force": SCALARS,
              "force_x": SCALARS}),
        Case("slab", dfcn.slab,
             {"star": "horizontal", "top": 3.0, "bottom": 3.0, "depth": 10.0,
              "tol": 1e-10, "fusion": True},
             {"star": STARS[:2] + STARS[4:], "top": SCALARS, "bottom": SCALARS,
              "depth": SCALARS, "tol": SCALARS, "fusion": SCALARS}),
        Case("nonlinear_response", dfcn.nonlinear_response,
             {"star": "horizontal", "p": 3.0,
              "load": dfcn.GaussianLoad({0: 0.1, 1: 0.1}, 0.63),
              "x": [0.0, 1.0], "z": [0.5], "depth": 1.0, "rtol": 1e-2},
             {"star": STARS, "p": SCALARS, "load": LOADS + [
                 dfcn.GaussianLoad({0: -5.0}, 0.63)], "x": ARRAYS,
              "z": ARRAYS, "depth": SCALARS, "rtol": SCALARS}, calls=16),
        Case("phase_portrait", dfcn.phase_portrait,
             {"p1_max": 4.0, "p3_max": 4.0, "depth": 2.0, "n_fixed": 50,
              "n_region": 40},
             {"p1_max": SCALARS, "p3_max": SCALARS, "depth": SCALARS,
              "n_fixed": SCALARS, "n_region": SCALARS, "G": ARRAYS}),
        Case("nfold_star", dfcn.nfold_star, {"n": 6, "splittings": 1},
             {"n": SCALARS, "splittings": SCALARS}),
        Case("nfold_modes", dfcn.nfold_modes, {"star": 6},
             {"star": SCALARS}),
        Case("nfold_slab", dfcn.nfold_slab,
             {"star": 6, "depth": 0.5, "top": [1.0, 1.0, 1.0]},
             {"star": SCALARS, "depth": SCALARS, "top": ARRAYS,
              "bottom": ARRAYS}),
        Case("nfold_critical_depth", dfcn.nfold_critical_depth,
             {"star": 6, "max_depth": 5.0, "step": 0.01},
             {"star": SCALARS, "max_depth": SCALARS, "step": SCALARS},
             allow_inf=True),
        Case("nfold_negativity_depth", dfcn.nfold_negativity_depth,
             {"star": 6, "top": [1.0, 1.0, 1.0], "max_depth": 5.0},
             {"star": SCALARS, "top": ARRAYS, "max_depth": SCALARS,
              "step": SCALARS, "xtol": SCALARS}, allow_inf=True),
        Case("nfold_most_unstable_mode", dfcn.nfold_most_unstable_mode,
             {"n": 6}, {"n": SCALARS, "max_angle": SCALARS}),
        Case("nfold_symmetric_block", dfcn.nfold_symmetric_block, {"star": 6},
             {"star": SCALARS}),
        Case("icosa_fixed_point", dfcn.icosa_fixed_point, {"p": 2.0},
             {"p": SCALARS, "beta": SCALARS}),
        Case("icosa_poisson_ratios", dfcn.icosa_poisson_ratios, {"p": 2.0},
             {"p": SCALARS, "beta": SCALARS}),
        Case("icosa_low_q", dfcn.icosa_low_q, {"fp": ifp, "azimuth": 0.3},
             {"fp": [None, 2.0, fp], "azimuth": SCALARS}),
        Case("icosa_spectrum", dfcn.icosa_spectrum,
             {"fp": ifp, "q": [0.0, 1.0], "azimuth": 0.3},
             {"fp": [None, fp], "q": ARRAYS + [[1e308]], "azimuth": SCALARS}),
        Case("icosa_boltzmann", dfcn.icosa_boltzmann,
             {"P": np.asarray(ifp.P)}, {"P": ARRAYS}),
        Case("icosa_boltzmann_jacobian", dfcn.icosa_boltzmann_jacobian,
             {"P": np.asarray(ifp.P), "fusion": True},
             {"P": ARRAYS, "fusion": SCALARS}),
        Case("fourier_operator", dfcn.fourier_operator,
             {"fp": fp, "q": [0.5, 1.0]}, {"fp": [None, 3.0, ifp], "q": ARRAYS}),
        Case("GaussianLoad3D", dfcn.GaussianLoad3D,
             {"amplitudes": {0: 1.0}, "width": 1.0},
             {"amplitudes": LOADS + [{12: 1.0}, {20: 1.0}], "width": SCALARS}),
        Case("icosa_response", dfcn.icosa_response,
             {"fixed_point": ifp, "load": dfcn.GaussianLoad3D({0: 1.0}, 2.0),
              "x": [0.0, 1.0], "y": [0.0], "z": [1.0], "rtol": 1e-2},
             {"fixed_point": [None, "p", 0.5, 10**400, math.nan, fp],
              "load": [None, 3.0, _load()], "x": ARRAYS, "y": ARRAYS,
              "z": ARRAYS, "rtol": SCALARS}),
        Case("icosa_large_depth", dfcn.icosa_large_depth,
             {"fixed_point": ifp, "load": dfcn.GaussianLoad3D({0: 1.0}, 2.0),
              "x": [0.0, 1.0], "y": [0.0], "z": [10.0], "rtol": 1e-2},
             {"fixed_point": [None, 0.5, fp], "x": ARRAYS, "y": ARRAYS,
              "z": ARRAYS, "rtol": SCALARS,
              "form": ["fast", None, 3, True]}),
        Case("icosa_stress", dfcn.icosa_stress, {"P": np.asarray(ifp.P)},
             {"P": ARRAYS}),
    ]


def _floats(obj, seen=None):
    """Every float array or number reachable from a result object."""
    seen = set() if seen is None else seen
    if id(obj) in seen:
        return
    seen.add(id(obj))
    if isinstance(obj, (bool, int, str, bytes, type(None))):
        return
    if isinstance(obj, (float, complex, np.floating, np.complexfloating)):
        yield np.asarray(obj)
        return
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind in "fc":
            yield obj
        elif obj.dtype == object:
            for item in obj.ravel():
                yield from _floats(item, seen)
        return
    if isinstance(obj, dict):
        for item in obj.values():
            yield from _floats(item, seen)
        return
    if isinstance(obj, (list, tuple)):
        for item in obj:
            yield from _floats(item, seen)
        return
    if dataclasses.is_dataclass(obj):
        for f in dataclasses.fields(obj):
            if not f.name.startswith("_"):
                yield from _floats(getattr(obj, f.name), seen)


def _run(case, args):
    """Call with a watchdog; return (outcome, value or exception, seconds)."""
    box = {}

    def target():
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("error")
                with np.errstate(all="warn", under="ignore"):
                    box["value"] = case.call(**args)
            box["outcome"] = "ok"
        except BaseException as exc:  # noqa: BLE001 - every outcome is judged
            box["outcome"] = "raised"
            box["value"] = exc
        box["seconds"] = time.perf_counter() - t0

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    thread.join(MAX_SECONDS)
    if thread.is_alive():
        return "timeout", None, MAX_SECONDS
    return box["outcome"], box["value"], box["seconds"]


def _judge(case, slot, args):
    outcome, value, _ = _run(case, args)
    shown = {k: (type(v).__name__ if k != slot else repr(v)[:60])
             for k, v in args.items()}
    where = f"{case.name}({shown})"
    if outcome == "timeout":
        return f"{where}: still running after {MAX_SECONDS:.0f} s"
    if outcome == "raised":
        if isinstance(value, (ValueError, TypeError)):
            message = str(value)
            names = {slot, slot.replace("_", " "), *ALIASES.get(slot, ())}
            if not any(n.lower() in message.lower() for n in names):
                return (f"{where}: {type(value).__name__} does not name "
                        f"{slot!r}: {message[:200]}")
            if "np.float64(" in message or "np.int64(" in message:
                return f"{where}: message leaks a NumPy repr: {message[:200]}"
            return None
        return f"{where}: {type(value).__name__}: {str(value)[:200]}"
    for arr in _floats(value):
        bad = ~np.isfinite(arr)
        if case.allow_inf:
            bad &= ~np.isinf(arr)
        if np.any(bad):
            return f"{where}: returned a non-finite value"
    return None


def _plan(case, rng):
    calls = [(slot, v) for slot, pool in case.pools.items() for v in pool]
    rng.shuffle(calls)
    return calls[:case.calls]


@pytest.fixture(scope="module")
def address_space_limit():
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    limit = MAX_BYTES if hard == resource.RLIM_INFINITY else min(MAX_BYTES, hard)
    resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    yield
    resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


CASES = _cases()


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_hostile_input_gives_a_finite_result_or_a_clear_error(
        case, address_space_limit):
    rng = random.Random(f"dfcn-fuzz-{case.name}")
    failures = []
    for slot, value in _plan(case, rng):
        args = {**case.args, slot: value}
        problem = _judge(case, slot, args)
        if problem:
            failures.append(problem)
    assert not failures, "\n".join(failures)


def test_the_valid_calls_are_valid():
    """The baseline of every case succeeds (else the fuzzer tests nothing)."""
    for case in CASES:
        outcome, value, _ = _run(case, case.args)
        assert outcome == "ok", (case.name, value)


#: Public functions that take no argument (nothing to fuzz).
NO_ARGUMENTS = {"icosa_star"}


def test_every_public_function_is_fuzzed():
    covered = {c.name.split("(")[0].split(".")[0] for c in CASES}
    functions = {n for n in dfcn.__all__
                 if callable(getattr(dfcn, n))
                 and not isinstance(getattr(dfcn, n), type)}
    assert functions - NO_ARGUMENTS <= covered, sorted(functions - covered)
