"""Linearisation about a uniform fixed point, in Fourier space (Sec. 4).

Perturbations ``p_n(x, z) = P_n - P_n^0`` of a fixed point obey, to first
order, ``vz_n d_z p_n + vx_n d_x p_n = sum_m J_nm p_m`` with ``J`` the
Jacobian of Eq. discretemaster at the fixed point.  A Fourier mode
``p_n = Q_n(q, z) exp(i q x)`` then satisfies (Eq. linearh)

    C dQ/dz = (J - i q S) Q,        C = diag(vz),  S = diag(vx).

Directions with ``vz = 0`` (the horizontal ones of the horizontal star)
carry no z-derivative: their rows are algebraic and are eliminated
generically (Schur complement), leaving ``dQ_r/dz = M(q) Q_r`` for the
``k`` non-horizontal components.  The eliminated rows have diagonal
``J_ll - i q vx_l`` with ``Re J_ll = -1 - P_{l+2} - P_{l-2} < 0``, so the
elimination never divides by zero.  For stars without horizontal
directions nothing is eliminated and ``M = C^{-1} (J - i q S)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._checks import InputTypeError, _short, real_array
from ._fixedset import FixedPoint
from .star import boltzmann_jacobian

__all__ = ["FourierOperator", "fourier_operator"]


@dataclass(frozen=True)
class FourierOperator:
    """The reduced linear operator ``M(q)`` of Eq. linearh and its lift.

    Attributes
    ----------
    q : ndarray, shape (nq,)
        Wavenumbers.
    M : ndarray, shape (nq, k, k), complex
        ``dQ_r/dz = M Q_r`` for the non-horizontal components ``Q_r``.
    lift : ndarray, shape (nq, 6, k), complex
        Maps ``Q_r`` to all six components ``Q = lift @ Q_r`` (identity on
        the non-horizontal rows, the solved algebraic rows elsewhere).
    active : ndarray of int, shape (k,)
        Indices of the non-horizontal directions, in increasing order.
    J : ndarray, shape (6, 6)
        Jacobian of Eq. discretemaster at the fixed point.
    """

    q: np.ndarray
    M: np.ndarray
    lift: np.ndarray
    active: np.ndarray
    J: np.ndarray


def fourier_operator(fp, q):
    """Build ``M(q)`` of Eq. linearh at the fixed point ``fp``.

    Parameters
    ----------
    fp : FixedPoint
        The fixed point (any point of the fixed set, any star orientation).
    q : array_like
        Wavenumbers (any real values).

    Returns
    -------
    FourierOperator

    Examples
    --------
    >>> from dfcn import fixed_point
    >>> op = fourier_operator(fixed_point("horizontal", 3.0), [0.5, 1.0])
    >>> op.M.shape, op.lift.shape, op.active
    ((2, 4, 4), (2, 6, 4), array([0, 1, 3, 4]))
    """
    if not isinstance(fp, FixedPoint):
        raise InputTypeError("fp must be a FixedPoint (see dfcn.fixed_point); "
                             f"got {_short(fp)}")
    star = fp.star
    q = real_array("q", q, ndim=1, at_least_1d=True,
                   allowed="(1-D, |q| <= 1e100)")
    if np.any(np.abs(q) > 1e100):
        raise ValueError("q must satisfy |q| <= 1e100 (1-D); got max |q| = "
                         f"{float(np.max(np.abs(q)))!r}")
    J = boltzmann_jacobian(fp.P)
    active = np.flatnonzero(star.vz != 0)
    lateral = np.flatnonzero(star.vz == 0)
    k = active.size
    iq = 1j * q[:, None, None]
    # S is diagonal: only the diagonal blocks depend on q.
    Arr = J[np.ix_(active, active)] - iq * np.diag(star.vx[active])
    cinv = (1.0 / star.vz[active])[None, :, None]
    lift = np.zeros((q.size, 6, k), dtype=complex)
    lift[:, active, np.arange(k)] = 1.0
    if lateral.size:
        All = J[np.ix_(lateral, lateral)] - iq * np.diag(star.vx[lateral])
        Alr = J[np.ix_(lateral, active)]
        Arl = J[np.ix_(active, lateral)]
        X = -np.linalg.solve(All, np.broadcast_to(Alr, (q.size,) + Alr.shape))
        Arr = Arr + np.einsum("il,qlj->qij", Arl, X)   # Q_l = X Q_r
        lift[:, lateral, :] = X
    return FourierOperator(q=q, M=cinv * Arr, lift=lift, active=active, J=J)
