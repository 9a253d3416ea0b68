"""The bivariate characteristic polynomial ``f(s, kappa)``, ``s = i q``.

``det(L) det(R) f = det B(s, kappa)`` with ``B = L (J - s S - kappa C) R``
the deflated block form (:mod:`dfcn._deflation`), linear in ``(s, kappa)``.
Its coefficients ``A[a, b]`` of ``s^a kappa^b`` (total degree 6) depend
only on the fixed point: they are computed once per fixed point by a
row-by-row Laplace expansion of ``det B`` over its 720 permutation terms
(:func:`_det_terms`), so that every coefficient is a plain sum of products
of the blocks (the force-balance zeros of degree 0 and 1 exact, the
``O((p - 1)^2)`` quadratic part at full relative accuracy), with the sums of
the moduli of the terms kept as a rounding scale.  :func:`_monic` evaluates
the monic coefficients in ``kappa`` at given ``q``.
"""

from __future__ import annotations

import itertools
from functools import lru_cache

import numpy as np
from scipy.linalg import null_space

from ._deflation import _cache_key
from .star import boltzmann_jacobian

_IPOW = 1j ** np.arange(7)


def _laplace_plan(n=6):
    """Steps of the row-by-row Laplace expansion of an ``n x n``
    determinant (see :func:`_det_terms`): for each row ``i``, the
    transitions from the sets of ``i`` used columns to those of ``i + 1``,
    as ``(src, sign, col)``: the source set (its index in the previous
    step's list), ``(-1)^(number of its columns > col)`` (the inversions
    the new entry adds) and the new column, grouped by destination set
    (``i + 1`` transitions each, destinations in the order of
    ``itertools.combinations``)."""
    sets = [()]
    plan = []
    for i in range(n):
        index = {S: t for t, S in enumerate(sets)}
        sets = list(itertools.combinations(range(n), i + 1))
        src, sign, col = [], [], []
        for D in sets:
            for j in D:
                S = tuple(k for k in D if k != j)
                src.append(index[S])
                sign.append(-1.0 if sum(k > j for k in S) % 2 else 1.0)
                col.append(j)
        plan.append((np.array(src), np.array(sign), np.array(col)))
    return tuple(plan)


_LAPLACE = _laplace_plan()


def _det_terms(B0, Bs, Bk):
    """``det(B0 + s Bs + kappa Bk)`` (6 x 6) as coefficients ``[a, b]`` of
    ``s^a kappa^b`` (7, 7), and the sums of the moduli of its 720
    permutation terms (each a product of six linear polynomials), stacked
    (2, 7, 7).

    Every coefficient is a plain sum of products (no cancellation against
    the O(1) blocks where force balance and the small moments make a
    coefficient small): the expansion goes row by row, and the partial
    products of the permutations that have used the same set of columns
    are summed before the next row multiplies them (192 products of
    polynomials, instead of 720 times 6).  The products and sums are formed
    in ``np.longdouble`` and rounded once at the end: where that is the
    x87 extended format (x86-64; 11 more bits) the coefficients are the
    exact sums of the blocks' terms to ``~ 1e-19`` of the moduli row, and
    the roots come out 2-4 times closer to mpmath (at p = 2, 3: 2e-15 -
    5e-15) than from the same expansion in double, where a regrouping
    moves roots near the collisions of large pairs by ~1e-14.  Where it is
    IEEE quad (aarch64 Linux, in software) the sums are closer still and
    slower; where ``longdouble`` is double this is that expansion,
    rounding ``~ 6 eps`` of the moduli row.
    """
    # (signed, moduli), sets of used columns, powers of s, powers of kappa
    V = np.zeros((2, 1, 7, 7), dtype=np.longdouble)
    V[:, 0, 0, 0] = 1.0
    for i, (src, sign, col) in enumerate(_LAPLACE):
        c = np.stack([B[i, col] for B in (B0, Bs, Bk)]).astype(np.longdouble)
        c = np.stack([c * sign, np.abs(c)], axis=1)[..., None, None]
        W = V[:, src]
        new = W * c[0]
        new[:, :, 1:, :] += W[:, :, :-1, :] * c[1]
        new[:, :, :, 1:] += W[:, :, :, :-1] * c[2]
        V = new.reshape(2, -1, i + 1, 7, 7).sum(axis=2)
    return V[:, 0].astype(float)


@lru_cache(maxsize=256)
def _bivariate_cached(star, P_bytes, logP_bytes, symmetric):
    """Coefficients ``A[a, b]`` of ``f = sum A[a, b] s^a kappa^b``,
    ``s = i q``, and the sums ``Aabs`` of the moduli of their terms."""
    P = np.frombuffer(P_bytes)
    dP = np.expm1(np.frombuffer(logP_bytes))
    vz, vx = star.vz, star.vx
    V = np.stack([vz, vx], axis=1)                   # (6, 2)
    W, U = V.T, P[:, None] * V
    E, F = null_space(W).T, null_space(U.T)
    L, R = np.vstack([W, E]), np.hstack([U, F])
    # B(s, kappa) = L (J - s S - kappa C) R = B0 + s Bs + kappa Bk with the
    # force-balance zeros exact and the odd moments W S U, W C U from P - 1.
    B0 = np.zeros((6, 6))
    B0[2:, 2:] = E @ boltzmann_jacobian(P) @ F
    Bs, Bk = -(L * vx) @ R, -(L * vz) @ R
    Bs[:2, :2] = -((W * (dP * vx)) @ V)
    Bk[:2, :2] = -((W * (dP * vz)) @ V)
    res = _det_terms(B0, Bs, Bk)
    norm = np.linalg.det(L) * np.linalg.det(R)
    kdeg = int(np.count_nonzero(vz))
    A = res[0, :, :kdeg + 1] / norm
    Aabs = res[1, :, :kdeg + 1] / abs(norm)
    A[np.add.outer(np.arange(7), np.arange(kdeg + 1)) > 6] = 0.0
    if symmetric:
        A[1::2] = 0.0        # f(kappa, -q) = f(kappa, q): even in s
    A.setflags(write=False)
    Aabs.setflags(write=False)
    return A, Aabs


def _bivariate(fp):
    return _bivariate_cached(*_cache_key(fp))


def _monic(A, Aabs, q, *, derivative=False):
    """Monic coefficients ``e_j(q)`` (k, n) and the bound (k+1, n) of the
    moduli of their terms; with ``derivative``, ``d e_j / d q`` instead."""
    k = A.shape[1] - 1
    Q = np.empty((7, q.size))
    Q[0] = 1.0
    for a in range(1, 7):
        np.multiply(Q[a - 1], q, out=Q[a])
    Ai = A.T * _IPOW                     # (k+1, 7): c_j = sum_a Ai q^a
    c = np.empty((k + 1, q.size), dtype=complex)
    c.real = np.ascontiguousarray(Ai.real) @ Q   # exact zeros keep the
    if Ai.imag.any():                            # parity in s = i q
        c.imag = np.ascontiguousarray(Ai.imag) @ Q
    else:                           # (mirror-symmetric: real coefficients)
        c.imag = 0.0
    # 1 / c_k once per column: complex division costs several
    # multiplications (a rounding more than c_j / c_k, well inside the
    # rounding bound of the roots).
    inv = 1.0 / c[k]
    e = c[:k] * inv
    if not derivative:
        return e, (Aabs.T @ Q) * np.sqrt(inv.real ** 2 + inv.imag ** 2)
    Ad = Ai[:, 1:] * np.arange(1, 7)
    dc = np.empty((k + 1, q.size), dtype=complex)
    dc.real = np.ascontiguousarray(Ad.real) @ Q[:6]
    dc.imag = np.ascontiguousarray(Ad.imag) @ Q[:6]
    return e, (dc[:k] - e * dc[k]) * inv

