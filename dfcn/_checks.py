"""Input validation shared by the solvers.

Every public entry point checks its arguments here, so that bad input fails
early with a :class:`ValueError` that names the parameter and the allowed
range, instead of propagating NaN or inf into a result.
"""

from __future__ import annotations

import numbers

import numpy as np

__all__ = ["real_scalar", "real_array"]


def real_scalar(name, value, *, low=None, high=None, low_open=False,
                high_open=False, allowed=None):
    """Return ``value`` as a finite float, or raise ``ValueError``.

    Parameters
    ----------
    name : str
        Parameter name used in the error message.
    value : object
        The value to check.
    low, high : float, optional
        Bounds of the allowed interval.
    low_open, high_open : bool
        Whether the corresponding bound is excluded.
    allowed : str, optional
        Human-readable description of the allowed range, used in the message
        instead of one derived from the bounds.
    """
    rng = allowed or _describe(low, high, low_open, high_open)
    if isinstance(value, np.ndarray) and value.ndim == 0 \
            and value.dtype.kind in "iuf":
        value = value[()]        # a 0-d array is a scalar (np.float64 etc.)
    if isinstance(value, (bool, np.bool_)) or not isinstance(
            value, (numbers.Real, np.floating, np.integer)):
        raise ValueError(f"{name} must be a real number {rng}; got {value!r}")
    x = float(value)
    if not np.isfinite(x):
        raise ValueError(f"{name} must be finite {rng}; got {x!r}")
    if low is not None and (x < low or (low_open and x == low)):
        raise ValueError(f"{name} must be {rng}; got {x!r}")
    if high is not None and (x > high or (high_open and x == high)):
        raise ValueError(f"{name} must be {rng}; got {x!r}")
    return x


def real_array(name, value, *, low=None, low_open=False, ndim=None,
               allowed=None, min_size=1):
    """Return ``value`` as a finite float array, or raise ``ValueError``."""
    rng = allowed or _describe(low, None, low_open, False)
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of real numbers {rng}; "
                         f"got {value!r}") from None
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"{name} must be a {ndim}-dimensional array; got "
                         f"shape {arr.shape}")
    if arr.size < min_size:
        raise ValueError(f"{name} must hold at least {min_size} value(s)")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must hold finite values only {rng}")
    if low is not None:
        bad = arr <= low if low_open else arr < low
        if np.any(bad):
            raise ValueError(f"{name} must be {rng}; got minimum "
                             f"{arr.min()!r}")
    return arr


def _describe(low, high, low_open, high_open):
    if low is None and high is None:
        return "(any finite value)"
    if high is None:
        return f"{'>' if low_open else '>='} {low:g}"
    if low is None:
        return f"{'<' if high_open else '<='} {high:g}"
    left = "(" if low_open else "["
    right = ")" if high_open else "]"
    return f"in {left}{low:g}, {high:g}{right}"
