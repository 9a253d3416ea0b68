"""The set of uniform fixed points and the two Poisson ratios (Secs. 3, 5.1).

The fixed set
-------------
A horizontally and vertically uniform state is a zero of the right-hand side
of Eq. discretemaster.  For every anisotropy ``A >= 0`` and principal-axis
angle ``alpha``

    P_n = exp(A cos(theta_n - alpha))                                   (F)

is such a zero, for every orientation of the star.  Proof: write
``a_n = A cos(theta_n - alpha)``.  Because neighbouring star vectors are
``pi/3`` apart, ``a_{n+1} + a_{n-1} = 2 cos(pi/3) a_n = a_n``, so
``P_{n+1} P_{n-1} = P_n``, ``P_n P_{n+2} = P_{n+1}`` and
``P_n P_{n-2} = P_{n-1}``; the fusion terms then cancel the linear ones
exactly.  The paper's lines are special cases: the horizontal line
``(p, p, 1, 1/p, 1/p, 1)`` is ``A = 2 ln p / sqrt(3)``, ``alpha = 0`` and the
vertical line ``(p^2, p, 1/p, 1/p^2, 1/p, p)`` is ``A = 2 ln p``,
``alpha = 0``.  Opposite directions satisfy ``P_n P_{n+3} = 1``, the relation
the paper assumed for the vertical star.

Because splitting and fusion conserve momentum, ``sum_n v_n R_n = 0``
identically: only four of the six uniform equations are independent, so the
fixed set is generically two-dimensional.  (F) is a two-parameter family; the
tests search numerically for positive zeros off it and find none.

``alpha`` is the direction of the largest chain density.  For the symmetric
stars ``alpha = 0`` gives ``sigma_xz = 0``; for a rotated star the unsheared
fixed point of a given anisotropy has a slightly different ``alpha``, found
here by root finding.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._checks import InputTypeError
from ._fixedset import FixedPoint, _a_alpha_prime, _tangent_over_A
# (The tilt cache is cleared through this module's namespace for cold
# timings, benchmarks/run.py.)
from ._fixedset import _unsheared_tilt  # noqa: F401
from ._resolve import resolve_fixed_point

__all__ = ["FixedPoint", "fixed_point", "poisson_ratios", "PoissonRatios",
           "fixed_set_tangent"]


def fixed_point(star, p=None, *, anisotropy=None, tilt=None):
    """A uniform fixed point of Eq. discretemaster.

    Parameters
    ----------
    star : Star or str or float
        The star (or anything :class:`Star` accepts).
    p : float, optional
        The paper's parameter: ``P1 = p > 0`` on the unsheared
        (``sigma_xz = 0``) fixed line.  Horizontal star:
        ``(p, p, 1, 1/p, 1/p, 1)``; vertical: ``(p^2, p, 1/p, 1/p^2, 1/p, p)``
        (Sec. 3 and Sec. 5.1).  ``p < 1`` gives the same line with upward
        chains dominant.
    anisotropy : float, optional
        ``A >= 0`` of the general family (F).  Give either ``p`` or
        ``anisotropy``.
    tilt : float, optional
        ``alpha`` (radians, any finite value) of the family (F); only with
        ``anisotropy``.  Outside ``[-pi, pi]`` it is reduced exactly to
        ``(-pi, pi]`` (the returned ``tilt``).  When omitted, the tilt that
        makes ``sigma_xz = 0`` (0 for the symmetric stars).

    Returns
    -------
    FixedPoint

    Raises
    ------
    ValueError
        If neither or both of ``p`` and ``anisotropy`` are given, ``tilt``
        comes with ``p``, a value is out of range, or the densities leave
        ``e^-700 .. e^700``.

    Examples
    --------
    >>> fp = fixed_point("horizontal", 3.0)
    >>> fp.P.round(6)
    array([3.      , 3.      , 1.      , 0.333333, 0.333333, 1.      ])
    >>> fixed_point("vertical", anisotropy=1.0, tilt=0.3).tilt
    0.3
    """
    return resolve_fixed_point(star, p, anisotropy=anisotropy, tilt=tilt)


def fixed_set_tangent(fp):
    """Tangent ``dP/dA`` of the unsheared fixed line at ``fp``.

    ``dP_n/dA = P_n (c_n + A s_n alpha'(A))`` with ``c_n = cos(theta_n -
    alpha)``, ``s_n = sin(theta_n - alpha)``; ``alpha'`` vanishes for the
    symmetric stars.  Together with ``P_n s_n`` (rotation of the tilt) it
    spans the null space of the Jacobian at the fixed point.

    Parameters
    ----------
    fp : FixedPoint

    Returns
    -------
    ndarray, shape (6,)

    Examples
    --------
    >>> fixed_set_tangent(fixed_point("horizontal", 1.0)).round(4)
    array([ 0.866,  0.866,  0.   , -0.866, -0.866, -0.   ])
    """
    if not isinstance(fp, FixedPoint):
        raise InputTypeError("fp must be a FixedPoint (see "
                             f"dfcn.fixed_point); got {type(fp).__name__}")
    star = fp.star
    c = np.cos(star.theta - fp.tilt)
    s = np.sin(star.theta - fp.tilt)
    return fp.P * (c + _a_alpha_prime(fp) * s)


@dataclass(frozen=True)
class PoissonRatios:
    """The two Poisson ratios of an unsheared fixed point.

    Unpacks as the pair ``nu1, nu2 = poisson_ratios(star, p)``.

    Attributes
    ----------
    nu1 : float
        ``sigma_xx / sigma_zz`` at the fixed point (scaling all chain
        intensities).
    nu2 : float
        ``d sigma_xx / d sigma_zz`` along the fixed line (changing the chain
        densities).
    fixed_point : FixedPoint or IcosaFixedPoint
        The fixed point they belong to.
    """

    nu1: float
    nu2: float
    fixed_point: FixedPoint

    def __iter__(self):
        return iter((self.nu1, self.nu2))

    def __len__(self):
        return 2

    def __getitem__(self, index):
        return (self.nu1, self.nu2)[index]


def poisson_ratios(star, p=None, *, anisotropy=None):
    """The two Poisson ratios of an unsheared fixed point (Sec. 3, Sec. 5.1).

    Parameters
    ----------
    star : Star or str or float
    p : float, optional
        ``P1`` on the unsheared fixed line (see :func:`fixed_point`).
    anisotropy : float, optional
        Alternatively the anisotropy ``A >= 0``.

    Returns
    -------
    PoissonRatios
        ``nu1 = sigma_xx / sigma_zz`` at the fixed point and ``nu2 = d
        sigma_xx / d sigma_zz`` along the fixed line, computed by
        differentiating the fixed set analytically; unpacks as ``(nu1,
        nu2)``.  Horizontal star: ``nu1 = (4 + p + 1/p) / (3 (p + 1/p))``,
        ``nu2 = 1/3``; vertical: ``nu1 = 3 r1 / (2 r2 + r1)``, ``nu2 = 3 /
        (1 + 4 r1)`` with ``r_n = p^n + p^-n``.  At the isotropic point both
        tend to 1 and 1/3.

    Examples
    --------
    >>> nu1, nu2 = poisson_ratios("horizontal", 3.0)
    >>> round(nu1, 12), round(nu2, 12)
    (0.733333333333, 0.333333333333)
    """
    fp = resolve_fixed_point(star, p, anisotropy=anisotropy)
    star = fp.star
    sig = fp.stress
    nu1 = float(sig.sigma_xx / sig.sigma_zz)
    t = _tangent_over_A(fp)
    nu2 = float(np.dot(star.vx ** 2, t) / np.dot(star.vz ** 2, t))
    return PoissonRatios(nu1=nu1, nu2=nu2, fixed_point=fp)
