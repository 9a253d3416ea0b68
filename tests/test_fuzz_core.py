"""Seeded fuzz of the core public functions (issue 17, "Public API").

Extreme floats, huge integers, wrong types and shapes: every call either
returns finite numbers or raises a ValueError / TypeError, and no warning
escapes (warnings are errors here; floating-point traps are on, see
conftest.py).
"""

import dataclasses
import math
import warnings

import numpy as np
import pytest

import dfcn

_SCALARS = [0.0, -0.0, 5e-324, 1e-320, 1e-12, -1e-12, 0.2, 1.0, 1.001, 3.0,
            -2.0, 1e15, -1e15, 1e308, -1e308, math.inf, -math.inf, math.nan,
            10 ** 400, -10 ** 400, 7, True, "3", None, 1 + 1j, [1.0],
            np.float32(2.5), np.array(3.0)]
_ARRAYS = [[1.0], [0.0, 1.0], [1e-300], [1e100], [1e101], [-1e15, 2.0],
           [[1.0, 2.0], [3.0]], [1 + 1j], ["a"], [], [[1.0], [2.0]],
           np.arange(3.0), [math.nan], 5.0, [10 ** 400], [True, False]]
_STARS = ["horizontal", "vertical", "diagonal", -0.3, 0.2, 1e-12, 1e15,
          math.nan, None, 10 ** 400]


def _finite(value):
    """Every number reachable from a result is finite."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return all(_finite(getattr(value, f.name))
                   for f in dataclasses.fields(value))
    if isinstance(value, dfcn.Star):
        return True
    if isinstance(value, (tuple, list)):
        return all(_finite(v) for v in value)
    if isinstance(value, (float, int, np.number, np.ndarray)):
        arr = np.asarray(value)
        return arr.dtype.kind not in "fc" or bool(np.all(np.isfinite(arr)))
    return True


def _calls(rng):
    pick = lambda pool: pool[rng.integers(len(pool))]  # noqa: E731
    fp = dfcn.fixed_point("vertical", 2.0)
    yield lambda: dfcn.Star(pick(_STARS + _SCALARS))
    yield lambda: dfcn.fixed_point(pick(_STARS), pick(_SCALARS))
    yield lambda: dfcn.fixed_point(pick(_STARS), anisotropy=pick(_SCALARS),
                                   tilt=pick(_SCALARS))
    yield lambda: dfcn.poisson_ratios(pick(_STARS), pick(_SCALARS))
    yield lambda: dfcn.spectrum(pick(_STARS), pick(_SCALARS), pick(_ARRAYS))
    yield lambda: dfcn.low_q(pick(_STARS), pick(_SCALARS))
    yield lambda: dfcn.decaying_modes(fp, pick(_ARRAYS),
                                      polish=pick([True, False, "no", 1]))
    yield lambda: dfcn.boltzmann(np.full(6, pick([1.0, 1e200, 0.0])),
                                 fusion=pick([True, False, "no", None]))
    yield lambda: dfcn.fixed_set_tangent(pick([fp, None, "fp", 3.0]))
    # (inf is its documented "no critical depth in the range")
    yield lambda: min(1e300, dfcn.nfold_critical_depth(
        6, max_depth=pick(_SCALARS), step=pick([0.01, 1.0, 1e-12, 0.0])))


def test_core_functions_give_finite_results_or_clear_errors():
    rng = np.random.default_rng(20261218)
    makers = list(_calls(rng))
    outcomes = {"result": 0, "error": 0}
    for _ in range(20):
        for make in makers:
            with warnings.catch_warnings():
                warnings.simplefilter("error")
                try:
                    out = make()
                except (ValueError, TypeError) as exc:
                    assert str(exc) and len(str(exc)) < 600, exc
                    outcomes["error"] += 1
                    continue
            assert _finite(out), out
            outcomes["result"] += 1
    assert outcomes["result"] > 25 and outcomes["error"] > 25


@pytest.mark.parametrize("call", [
    lambda: dfcn.fixed_point("horizontal", 10 ** 400),
    lambda: dfcn.spectrum("vertical", 2, [[1, 2], [3]]),
    lambda: dfcn.boltzmann(np.ones(6), fusion="no"),
    lambda: dfcn.fixed_set_tangent(None),
    lambda: dfcn.nfold_critical_depth(6, max_depth=1e8),
    lambda: dfcn.icosa_spectrum(dfcn.icosa_fixed_point(2.0), [1e308]),
])
def test_issue_17_cases_are_clear_errors(call):
    with pytest.raises((ValueError, TypeError)):
        call()
