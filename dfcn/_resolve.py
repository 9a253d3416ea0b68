"""Turn the arguments ``(star, p, anisotropy, tilt)`` into a fixed point.

Every public function that takes a fixed point by its parameters
(:func:`dfcn.fixed_point`, :func:`dfcn.poisson_ratios`, :func:`dfcn.spectrum`,
:func:`dfcn.low_q`, the response) resolves them here, so that the rules
and the messages are the same everywhere:

* exactly one of ``p`` (``> 0``, ``P1`` on the unsheared fixed line) and
  ``anisotropy`` (``A >= 0`` of the family (F) of :mod:`dfcn.fixed`);
* ``tilt`` (radians, any finite value) only with ``anisotropy``;
* with ``linear=True`` the fixed point must also be resolvable by the
  linear theory in double precision (:func:`check_conditioning`).
"""

from __future__ import annotations

import math

import numpy as np

from ._checks import real_scalar
from ._fixedset import (FixedPoint, _anisotropy_for_p, _exact_symmetric,
                        _family, _unsheared_tilt)
from .star import as_star, stress

__all__ = ["resolve_fixed_point", "check_conditioning",
           "MAX_LOG_DENSITY_RATIO", "ARGUMENTS"]

#: The one message for a wrong combination of the fixed-point arguments.
ARGUMENTS = ("give either p (> 0: P1 on the unsheared fixed line) or "
             "anisotropy (>= 0, optionally with tilt in radians), not both; "
             "tilt only with anisotropy")

#: ln(max P / min P) allowed for the linearisation.  Beyond a density ratio
#: of 1e16 double precision no longer resolves the slow branch of the
#: horizontal star (its D ~ p^-2 is lost: relative error ~ eps p), so the
#: linear theory refuses such fixed points instead of returning noise.
MAX_LOG_DENSITY_RATIO = float(np.log(1e16))


def check_conditioning(fp):
    """Raise ``ValueError`` if ``fp`` is too anisotropic for the linear theory.

    The spectrum, ``low_q``, the decaying modes and the response accept fixed
    points with ``max P / min P <= 1e16``: ``1e-8 <= p <= 1e8`` for the
    horizontal star, ``1e-4 <= p <= 1e4`` for the vertical one.

    Examples
    --------
    >>> from dfcn import fixed_point
    >>> check_conditioning(fixed_point("vertical", 3.0)).p
    3.0
    >>> check_conditioning(fixed_point("vertical", 1e5))
    Traceback (most recent call last):
    ...
    ValueError: p = 100000.0 is too anisotropic for the linear theory ...
    """
    if np.ptp(fp.log_P) > MAX_LOG_DENSITY_RATIO * (1 + 1e-12):
        raise ValueError(
            f"p = {fp.p!r} is too anisotropic for the linear theory "
            f"(anisotropy A = {fp.anisotropy!r}): the density ratio max P / "
            "min P must stay <= 1e16 (1e-8 <= p <= 1e8 for the horizontal "
            "star, 1e-4 <= p <= 1e4 for the vertical one, "
            f"A <= {MAX_LOG_DENSITY_RATIO / 2:.4g})")
    return fp


def _reduce_angle(alpha):
    """``alpha`` itself for ``|alpha| <= pi``, else reduced to ``(-pi, pi]``.

    The reduction goes through ``sin`` and ``cos``, whose argument reduction
    is exact, so a tilt of ``1e15`` is the same direction as its exact
    remainder modulo ``2 pi`` (a float ``alpha - 2 pi k`` would be off by
    ``~ k ulp(2 pi)``, and the densities would no longer be a fixed point).
    """
    if abs(alpha) <= math.pi:
        return alpha
    return math.atan2(math.sin(alpha), math.cos(alpha))


def resolve_fixed_point(star, p=None, *, anisotropy=None, tilt=None,
                        linear=False):
    """The fixed point given by ``p``, or by ``anisotropy`` and ``tilt``.

    Parameters
    ----------
    star : Star or str or float
        Anything :class:`dfcn.Star` accepts.
    p : float, optional
        ``P1 > 0`` on the unsheared (``sigma_xz = 0``) fixed line.
    anisotropy : float, optional
        ``A >= 0`` of ``P_n = exp(A cos(theta_n - alpha))``.
    tilt : float, optional
        ``alpha`` (radians, any finite value; returned reduced to
        ``(-pi, pi]`` when it lies outside).  Default: the unsheared tilt.
    linear : bool, default False
        Also apply :func:`check_conditioning` (the linear theory's limit).

    Returns
    -------
    FixedPoint

    Examples
    --------
    >>> resolve_fixed_point("horizontal", 3.0).P.round(4)
    array([3.    , 3.    , 1.    , 0.3333, 0.3333, 1.    ])
    >>> resolve_fixed_point("vertical", 2.0, anisotropy=1.0)
    Traceback (most recent call last):
    ...
    ValueError: give either p (> 0: P1 on the unsheared fixed line) or ...
    """
    star = as_star(star)
    if (p is None) == (anisotropy is None) or (p is not None
                                               and tilt is not None):
        raise ValueError(ARGUMENTS)
    if p is not None:
        p = real_scalar("p", p, low=0.0, low_open=True,
                        allowed="> 0 (P1 on the unsheared fixed line)")
        A_signed = _anisotropy_for_p(star, p)
        alpha = _unsheared_tilt(star, A_signed)
        A, alpha = ((A_signed, alpha) if A_signed >= 0
                    else (-A_signed, alpha + np.pi))
    else:
        A = real_scalar("anisotropy", anisotropy, low=0.0)
        if tilt is None:
            alpha = _unsheared_tilt(star, A)
        else:
            alpha = _reduce_angle(real_scalar("tilt", tilt))
    P, _ = _family(star, A, alpha, "p" if p is not None else "anisotropy")
    if p is not None and star.symmetric:
        # Exact values of the paper's parametrisation.
        P = _exact_symmetric(star, p)
    fp = FixedPoint(star=star, P=P, anisotropy=float(A), tilt=float(alpha),
                    p=float(P[1]), stress=stress(star, P))
    return check_conditioning(fp) if linear else fp
