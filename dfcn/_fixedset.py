"""The uniform fixed set ``P_n = exp(A cos(theta_n - alpha))`` (engine).

The densities of the family (F) of :mod:`dfcn.fixed` from ``(A, alpha)``,
the tilt ``alpha(A)`` of the unsheared fixed line (``sigma_xz = 0``, a root
of the shear function), the anisotropy of a given ``p = P1`` on that line,
and the line's tangent, all kept accurate down to the isotropic point
``A -> 0``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.optimize import brentq
from scipy.special import exprel

from .star import Star, Stress, boltzmann

@dataclass(frozen=True)
class FixedPoint:
    """A uniform fixed point ``P_n = exp(A cos(theta_n - alpha))``.

    Attributes
    ----------
    star : Star
    P : ndarray, shape (6,)
        Chain densities.
    anisotropy : float
        ``A >= 0``.
    tilt : float
        ``alpha`` (radians): direction of the largest density, measured like
        ``theta`` from the downward vertical toward +x.
    p : float
        ``P[1]``, the paper's parameter of the fixed line.
    stress : Stress
        ``(sigma_zz, sigma_xx, sigma_xz)`` of the fixed point.
    """

    star: Star
    P: np.ndarray
    anisotropy: float
    tilt: float
    p: float
    stress: Stress

    @property
    def log_P(self):
        """``A cos(theta_n - alpha)``, accurate even where P under/overflows."""
        return self.anisotropy * np.cos(self.star.theta - self.tilt)

    @property
    def residual(self):
        """Right-hand side of Eq. discretemaster at the fixed point."""
        return boltzmann(self.P)


def _family(star, A, alpha, name="anisotropy"):
    """Densities (F) and their logs.

    Refuses densities outside ``e^-700 .. e^700`` (checked on the logs,
    before ``exp`` can overflow); ``name`` is the parameter blamed.
    """
    logP = A * np.cos(star.theta - alpha)
    if np.max(np.abs(logP)) > 700.0:
        if name == "p":
            # |ln p| = A |cos(theta_1 - alpha)| at the largest allowed A.
            c = np.abs(np.cos(star.theta - alpha))
            bound = f"|ln p| <= {700.0 * c[1] / c.max():.4g}"
        else:
            bound = "A |cos(theta_n - tilt)| <= 700"
        raise ValueError(f"{name} must keep the fixed point's densities "
                         f"within e^-700 .. e^700 ({bound} for the "
                         f"{star.name} star); got A = {float(A)!r}")
    return np.exp(logP), logP


def _shear_function(star, A, alpha):
    """A positive multiple of ``sum_n sin(2 theta_n) exp(A cos(theta_n - alpha))``.

    Only its sign and root in ``alpha`` matter.  For ``A >= 1`` the largest
    exponent is subtracted (no overflow).  For ``A < 1`` the constant and
    linear terms of ``exp``, whose sums against ``sin(2 theta_n)`` vanish
    identically on the 6-fold star, are removed and the rest divided by
    ``A^2``: ``sum_n sin(2 theta_n) c_n^2 h(A c_n)``, ``h(e) = (e^e - 1 -
    e)/e^2``, so no cancellation hides the ``O(A^2 alpha)`` signal and the
    root keeps full accuracy down to ``A -> 0`` (where ``alpha ~ A^2``).
    """
    s2 = np.sin(2 * star.theta)
    c = np.cos(star.theta - alpha)
    e = A * c
    if A >= 1.0:
        return np.sum(s2 * np.exp(e - e.max()))
    return np.sum(s2 * c * c * _expm1_minus_x_over_x2(e))


_H_SERIES = 1.0 / np.array([math.factorial(k + 2) for k in range(18)])


def _expm1_minus_x_over_x2(e):
    """``(exp(e) - 1 - e) / e^2`` to rounding for every ``|e| <= 1``.

    Taylor series ``sum_k e^k / (k + 2)!`` (18 terms: truncation
    ``< 1e-22`` relative) for ``|e| < 1/2``, where the direct form cancels;
    the direct form beyond.
    """
    small = np.abs(e) < 0.5
    es = np.where(small, 0.0, e)
    direct = np.where(small, 0.0, (np.expm1(es) - es)
                      / np.where(small, 1.0, es * es))
    series = np.polynomial.polynomial.polyval(np.where(small, e, 0.0),
                                              _H_SERIES)
    return np.where(small, series, direct)


@lru_cache(maxsize=4096)
def _unsheared_tilt(star, A):
    """Tilt alpha(A) of the fixed point with sigma_xz = 0.

    For the symmetric stars it is exactly 0.  For a rotated star
    (-pi/6 < phi < 0) the root lies in [phi, phi + pi/6]: at alpha = phi the
    dominant direction theta_0 = phi shears one way, at the bisector
    phi + pi/6 of theta_0 and theta_1 the pair shears the other way.
    The shear function is even in A, so the same alpha serves A and -A.
    Near isotropy ``alpha ~ A^2`` (``0.010144 A^2`` at ``phi = -0.3``,
    30-digit check in the tests); the rescaled shear function keeps it
    accurate to ~1e-16 absolute for every ``A``.
    """
    A = abs(A)
    if star.symmetric or A == 0.0:
        return 0.0
    lo, hi = star.phi, star.phi + np.pi / 6
    f = lambda al: _shear_function(star, A, al)  # noqa: E731
    flo, fhi = f(lo), f(hi)
    if flo == 0.0:
        return lo
    if fhi == 0.0:
        return hi
    if np.sign(flo) == np.sign(fhi):  # pragma: no cover - guarded by theory
        raise RuntimeError("no unsheared fixed point bracketed; please report")
    # xtol far below the root's size (alpha ~ 0.01 A^2 for small A).
    return brentq(f, lo, hi, xtol=1e-300, rtol=4 * np.finfo(float).eps,
                  maxiter=500)


def _anisotropy_for_p(star, p):
    """Signed A with P1 = p on the unsheared family (A < 0 for p < 1)."""
    lp = np.log(p)
    if lp == 0.0:
        return 0.0
    if star.symmetric:
        return lp / star.vz[1]
    target = abs(lp)
    g = lambda A: A * np.cos(star.theta[1] - _unsheared_tilt(star, A)) - target  # noqa: E731
    # theta_1 - alpha lies in [pi/6, pi/3]: cos in [1/2, sqrt(3)/2].
    lo, hi = target / np.cos(np.pi / 6) * (1 - 1e-12), 2 * target * (1 + 1e-12)
    A = brentq(g, lo, hi, xtol=1e-300, rtol=4 * np.finfo(float).eps,
               maxiter=200)
    return np.copysign(A, lp)


def _exact_symmetric(star, p):
    if star.is_horizontal:
        return np.array([p, p, 1.0, 1 / p, 1 / p, 1.0])
    return np.array([p * p, p, 1 / p, 1 / (p * p), 1 / p, p])


def _a_alpha_prime(fp):
    """``A * alpha'(A)`` on the unsheared line (finite at ``A = 0``).

    From ``f(alpha(A), A) = 0`` with ``f = sum_n sin(2 theta_n) P_n``:
    ``alpha' = -f_A / f_alpha``; ``f_A / A`` and ``f_alpha / A^2`` are finite
    because the sums of odd harmonics over the star vanish.
    """
    star = fp.star
    A = fp.anisotropy
    if star.symmetric or A == 0.0:
        return 0.0
    c = np.cos(star.theta - fp.tilt)
    s = np.sin(star.theta - fp.tilt)
    e = exprel(A * c)
    s2 = np.sin(2 * star.theta)
    return -np.sum(s2 * c * c * e) / np.sum(s2 * s * c * e)


def _tangent_over_A(fp):
    """``(dP/dA)/A`` along the unsheared line, up to terms that contract to 0.

    Contracted with a second-harmonic weight (``vz^2``, ``vx^2``, ``vx vz``)
    the A-independent parts of ``P_n c_n`` and ``P_n s_n`` give zero, so
    ``P_n c_n / A`` may be replaced by ``c_n^2 exprel(A c_n)`` and
    ``P_n s_n / A`` by ``s_n c_n exprel(A c_n)``, both finite at ``A = 0``.
    """
    star = fp.star
    c = np.cos(star.theta - fp.tilt)
    s = np.sin(star.theta - fp.tilt)
    e = exprel(fp.anisotropy * c)
    return c * c * e + _a_alpha_prime(fp) * s * c * e

