"""Input validation shared by the solvers.

Every public entry point checks its arguments here, so that bad input fails
early with a :class:`ValueError` that names the parameter and the allowed
range, instead of propagating NaN or inf into a result.
"""

from __future__ import annotations

import numbers
import warnings

import numpy as np

__all__ = ["real_scalar", "real_array", "flag", "InputTypeError"]


class InputTypeError(TypeError, ValueError):
    """A wrong type of argument.

    A :class:`TypeError`, and also a :class:`ValueError` so that callers that
    catch ``ValueError`` for every rejected input keep working.
    """


def _short(value):
    """``repr(value)``, shortened for huge integers and long reprs."""
    if isinstance(value, np.generic):
        value = value.item()        # 2.0, not np.float64(2.0)
    if isinstance(value, numbers.Integral) and not isinstance(value, bool):
        try:
            text = str(int(value))
        except ValueError:          # more digits than str() converts
            return "an integer too large to print"
        if len(text) > 40:
            return f"an integer of {len(text.lstrip('-'))} digits"
        return text
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def flag(name, value):
    """Return ``value`` as a bool, or raise :class:`InputTypeError`.

    Only ``True``, ``False`` and NumPy booleans are flags: ``"no"`` or ``0``
    are refused rather than read by their truth value.

    Examples
    --------
    >>> flag("fusion", False)
    False
    >>> flag("fusion", "no")
    Traceback (most recent call last):
    ...
    dfcn._checks.InputTypeError: fusion must be True or False; got 'no'
    """
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise InputTypeError(f"{name} must be True or False; got {_short(value)}")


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

    Raises
    ------
    InputTypeError
        For a value that is not a real number (a bool, a string, a complex
        number, an array of more than one value).
    ValueError
        For a real number outside the allowed range, or not finite (also an
        integer too large for a float).

    Examples
    --------
    >>> real_scalar("p", 3)
    3.0
    >>> real_scalar("p", 10**400, low=0.0, low_open=True)
    Traceback (most recent call last):
    ...
    ValueError: p must be finite > 0; got an integer of 401 digits
    """
    rng = allowed or _describe(low, high, low_open, high_open)
    if isinstance(value, np.ndarray) and value.ndim == 0 \
            and value.dtype.kind in "iuf":
        value = value[()]        # a 0-d array is a scalar (np.float64 etc.)
    if isinstance(value, (bool, np.bool_)) or not isinstance(
            value, (numbers.Real, np.floating, np.integer)):
        raise InputTypeError(f"{name} must be a real number {rng}; got "
                             f"{_short(value)}")
    try:
        x = float(value)
    except OverflowError:
        raise ValueError(f"{name} must be finite {rng}; got "
                         f"{_short(value)}") from None
    if not np.isfinite(x):
        raise ValueError(f"{name} must be finite {rng}; got {x!r}")
    if low is not None and (x < low or (low_open and x == low)):
        raise ValueError(f"{name} must be {rng}; got {x!r}")
    if high is not None and (x > high or (high_open and x == high)):
        raise ValueError(f"{name} must be {rng}; got {x!r}")
    return x


def real_array(name, value, *, low=None, low_open=False, ndim=None,
               allowed=None, min_size=1, at_least_1d=False):
    """Return ``value`` as a finite float array, or raise ``ValueError``.

    Ragged nestings, complex values, strings and objects are refused with
    an :class:`InputTypeError`; integers too large for a float with a
    ``ValueError``.  With ``at_least_1d`` a scalar becomes a 1-element array
    before the ``ndim`` check.

    Examples
    --------
    >>> real_array("q", [1, 2.5])
    array([1. , 2.5])
    >>> real_array("q", [[1, 2], [3]])
    Traceback (most recent call last):
    ...
    dfcn._checks.InputTypeError: q must be an array of real numbers (any finite value); got [[1, 2], [3]]
    """
    rng = allowed or _describe(low, None, low_open, False)

    def bad_type():
        return InputTypeError(f"{name} must be an array of real numbers "
                              f"{rng}; got {_short(value)}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            raw = np.asarray(value)
    except (TypeError, ValueError, Warning):
        raise bad_type() from None
    if raw.dtype.kind not in "biuf" and not (
            raw.dtype.kind == "O" and all(
                isinstance(v, numbers.Real) for v in raw.reshape(-1))):
        raise bad_type()
    try:
        arr = raw.astype(float)
    except OverflowError:
        raise ValueError(f"{name} must hold finite values only {rng}; got "
                         "an integer too large for a float") from None
    except (TypeError, ValueError):
        raise bad_type() from None
    if at_least_1d:
        arr = np.atleast_1d(arr)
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
                             f"{float(arr.min())!r}")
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
