"""Floating-point helpers: exact products and a bracketing root finder.

``two_product`` splits a product into its rounded value and the exact
rounding error (Dekker); ``product_minus_one`` rounds ``x y - 1`` once;
``brent`` is :func:`scipy.optimize.brentq`'s loop in plain floats.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["EPS", "SMALLEST_NORMAL", "two_product", "product_minus_one",
           "brent"]

EPS = float(np.finfo(float).eps)                # 2**-52, spacing at 1
SMALLEST_NORMAL = float(np.finfo(float).tiny)   # 2**-1022; below: subnormal

_SPLIT = 134217729.0                # 2**27 + 1 (Veltkamp splitting)


def two_product(x, y):
    """``x y = p + e`` exactly (Dekker), elementwise, for ``|x|, |y| <=
    1e100`` (the splitting cannot overflow); also used by the response's
    exact chirp phases."""
    p = x * y
    c = _SPLIT * x
    xh = c - (c - x)
    xl = x - xh
    c = _SPLIT * y
    yh = c - (c - y)
    yl = y - yh
    return p, ((xh * yh - p) + xh * yl + xl * yh) + xl * yl


def product_minus_one(x, y):
    """``x y - 1`` rounded once (``math.fsum`` of the exact pieces).

    Where ``e`` underflows, ``x y < 1e-290`` and there is nothing to cancel.
    """
    p, e = two_product(x, y)
    return math.fsum((p, -1.0, e))



def brent(f, xa, xb, *, xtol, rtol, maxiter):
    """Root of ``f`` in ``[xa, xb]`` (``f(xa) f(xb) <= 0``) by Brent's method.

    The iterates and the termination test (``|step| < (xtol + rtol |x|)/2``)
    of :func:`scipy.optimize.brentq` (its C loop, statement for statement),
    in plain floats: without its per-evaluation wrapper and call overhead,
    which cost more than the few evaluations of these ``F``.
    """
    xpre, xcur = xa, xb
    fpre, fcur = float(f(xpre)), float(f(xcur))
    if fpre == 0.0:
        return xpre
    if fcur == 0.0:
        return xcur
    # Signs by comparison, as the C loop's signbit: the product of two tiny
    # values underflows to -0.0 or 0.0 (then the bracket would be lost).
    if (fpre < 0.0) == (fcur < 0.0):  # pragma: no cover - brackets checked
        raise ValueError("f(a) and f(b) must have different signs")
    xblk = fblk = spre = scur = 0.0
    for _ in range(maxiter):
        if (fpre < 0.0) != (fcur < 0.0):
            xblk, fblk = xpre, fpre
            spre = scur = xcur - xpre
        if abs(fblk) < abs(fcur):
            xpre, xcur, xblk = xcur, xblk, xcur
            fpre, fcur, fblk = fcur, fblk, fcur
        delta = (xtol + rtol * abs(xcur)) / 2.0
        sbis = (xblk - xcur) / 2.0
        if fcur == 0.0 or abs(sbis) < delta:
            return xcur
        if abs(spre) > delta and abs(fcur) < abs(fpre):
            # (A zero or non-finite denominator, where C's IEEE arithmetic
            # makes stry inf or NaN and so bisects, bisects here too.)
            stry = math.inf
            if xpre == xblk:                                # interpolate
                den = fcur - fpre
                if den != 0.0:
                    stry = -fcur * (xcur - xpre) / den
            else:                                           # extrapolate
                dpre = (fpre - fcur) / (xpre - xcur)
                dblk = (fblk - fcur) / (xblk - xcur)
                den = dblk * dpre * (fblk - fpre)
                if den != 0.0 and math.isfinite(den):
                    stry = -fcur * (fblk * dblk - fpre * dpre) / den
            if not math.isfinite(stry):
                stry = math.inf
            if 2.0 * abs(stry) < min(abs(spre), 3.0 * abs(sbis) - delta):
                spre, scur = scur, stry                     # short step
            else:
                spre = scur = sbis                          # bisect
        else:
            spre = scur = sbis                              # bisect
        xpre, fpre = xcur, fcur
        xcur += scur if abs(scur) > delta else (delta if sbis > 0.0
                                                else -delta)
        fcur = float(f(xcur))
    raise RuntimeError(  # pragma: no cover
        f"root finding did not converge in {maxiter} steps; please report")

