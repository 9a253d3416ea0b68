"""Decaying modes of the linearised icosahedral equation (engine).

For an in-plane wavevector ``q = (qx, qy)`` perturbations
``Q_n(z) exp(i q . r)`` of a fixed point obey ``dQ/dz = M(q) Q`` with
``M = diag(1/s_z) (J - i diag(n . q))`` (Eq. linearh in 3D).  The
semi-infinite response keeps the ten modes with ``Re kappa < 0`` (as many as
directions entering at the top) and fits them to the entering densities.

At ``q = 0`` the decaying subspace is the six-dimensional kernel
``X = P w`` (``w`` the conserved charges) plus the four fast decaying
eigenvectors of ``M(0)``: the limit of the decaying subspace from every
direction of ``q`` when all six slow branches decay, which is checked
(:func:`slow_operators`).
"""

from __future__ import annotations

import numpy as np

from .icosa import IcosaFixedPoint, icosa_boltzmann_jacobian, icosa_star

_N = 20
_M = 10          # decaying modes (= directions entering at the top)


def operators(fp):
    """``M0 = diag(1/s_z) J`` and the real diagonals ``ex, ey`` with
    ``M(q) = M0 - i diag(qx ex + qy ey)``."""
    st = icosa_star()
    J = icosa_boltzmann_jacobian(fp.P)
    return J / st.sz[:, None], st.vectors[:, 0] / st.sz, st.vectors[:, 1] / st.sz


def symmetry_permutations(fp, tol=1e-12):
    """Permutations of the directions under the star's ``D3`` symmetries
    that also leave ``fp`` invariant.

    Returns
    -------
    dict
        ``{name: perm}`` for the mirror ``y -> -y`` (``"my"``) and the
        rotations by ``+-120`` degrees about ``z`` (``"r120"``, ``"r240"``)
        that fix ``fp.P``; ``perm[n]`` is the index of the image of
        direction ``n``.
    """
    v = icosa_star().vectors
    c, s = np.cos(2 * np.pi / 3), np.sin(2 * np.pi / 3)
    R = {"my": np.diag([1.0, -1.0, 1.0]),
         "r120": np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]),
         "r240": np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])}
    out = {}
    for name, rot in R.items():
        w = v @ rot.T
        d = np.abs(w[:, None, :] - v[None]).max(axis=-1)
        perm = d.argmin(axis=1)
        if np.all(d[np.arange(_N), perm] < 1e-12) and np.allclose(
                fp.log_P[perm], fp.log_P, rtol=0.0,
                atol=tol * (1.0 + np.abs(fp.log_P).max())):
            out[name] = perm
    return out


def decaying_modes(fp_ops, qx, qy):
    """The ten decaying eigenpairs of ``M(q)`` at stacked nonzero ``q``.

    Parameters
    ----------
    fp_ops : tuple
        :func:`operators` of the fixed point.
    qx, qy : ndarray, shape (nq,)

    Returns
    -------
    kappa : ndarray, shape (nq, 10), complex
    V : ndarray, shape (nq, 20, 10), complex

    Raises
    ------
    ValueError
        If some ``q`` does not have exactly ten eigenvalues with
        ``Re kappa < 0`` separated from the others.
    """
    M0, ex, ey = fp_ops
    nq = qx.size
    M = np.broadcast_to(M0, (nq, _N, _N)).astype(complex)
    idx = np.arange(_N)
    M[:, idx, idx] -= 1j * (qx[:, None] * ex + qy[:, None] * ey)
    w, V = np.linalg.eig(M)
    order = np.argsort(w.real, axis=1)
    w = np.take_along_axis(w, order, axis=1)
    V = np.take_along_axis(V, order[:, None, :], axis=2)
    # The slow decaying rates are ~ D q^2 (small near q = 0, far above the
    # rounding eps ||M|| on any grid the node budget allows); the growing
    # ones stay O(1) away from zero.
    gap = 1e-12 * np.abs(w).max(axis=1)
    fail = (w[:, _M - 1].real >= 0) | (w[:, _M].real <= gap)
    if np.any(fail):
        bad = np.flatnonzero(fail)[0]
        raise ValueError(
            "the fixed point has no decaying response: at q = "
            f"({qx[bad]:.6g}, {qy[bad]:.6g}) the linearised operator has "
            f"{int(np.sum(w[bad].real < 0))} eigenvalues with Re kappa < 0 "
            "(need exactly 10, one per direction entering at the top, "
            "separated from the growing ones)")
    return w[:, :_M], V[:, :, :_M]


def zero_mode(fp, fp_ops):
    """Exact ``q = 0`` decaying basis: kernel ``X = P w`` and the four fast
    decaying eigenvectors of ``M(0)``.

    Returns
    -------
    kappa0 : ndarray, shape (10,), complex
        Zeros (the six neutral modes), then the fast rates.
    V0 : ndarray, shape (20, 10), complex
    """
    M0 = fp_ops[0]
    X = fp.P[:, None] * icosa_star().charges
    w, v = np.linalg.eig(M0)
    scale = max(1.0, np.abs(w).max())
    fast = np.flatnonzero(w.real < -1e-7 * scale)
    if fast.size != _M - 6:
        raise ValueError(
            "the fixed point has no decaying response: M(0) has "
            f"{fast.size} fast decaying modes (need 4 besides the six "
            "neutral ones)")
    V0 = np.concatenate([X.astype(complex), v[:, fast]], axis=1)
    kappa0 = np.concatenate([np.zeros(6), w[fast]]).astype(complex)
    return kappa0, V0


def slow_operators(fp, azimuth):
    """Degenerate perturbation theory of the six neutral modes at ``q = 0``.

    For the wavevector ``q (cos a, sin a)`` the slow branches are the
    eigenvalues of ``q B1(a) + q^2 B2(a) + O(q^3)`` acting on the charges
    ``phi`` of ``Q = X phi`` (``X = P w``, ``Y = (s_z w)^T``, ``Pi = X (Y
    X)^-1 Y``, ``G = (M0 + Pi)^-1 - Pi``):

        B1 = (Y X)^-1 Y M1 X,    B2 = -(Y X)^-1 Y M1 G M1 X,

    ``M1(a) = -i diag(n . e_a / s_z)`` (see :func:`dfcn.icosa.icosa_low_q`).

    Parameters
    ----------
    fp : IcosaFixedPoint
    azimuth : array_like, shape (na,)

    Returns
    -------
    X : ndarray, shape (20, 6)
    YX : ndarray, shape (6, 6)
    B1, B2 : ndarray, shape (na, 6, 6), complex

    Raises
    ------
    ValueError
        Where ``Y X`` is numerically singular (the zero eigenvalue of
        ``M(0)`` defective: the isotropic point ``p = 1`` and its
        neighbourhood, lines such as ``beta = 0``).
    """
    if not isinstance(fp, IcosaFixedPoint):
        raise ValueError("fp must be an IcosaFixedPoint (see icosa_fixed_point)")
    st = icosa_star()
    M0, ex, ey = operators(fp)
    W = st.charges
    X = fp.P[:, None] * W
    Y = (st.sz[:, None] * W).T
    YX = Y @ X
    sv = np.linalg.svd(YX, compute_uv=False)
    if sv[-1] < 1e-8 * np.linalg.norm(Y) * np.linalg.norm(X):
        raise ValueError(
            "fp must be a fixed point where the zero eigenvalue of M(0) is "
            "semisimple; at this one it is defective or numerically too "
            f"close to it (cond(Y X) = {sv[0] / sv[-1]:.3g}): the isotropic "
            "point p = 1 (and p within ~1e-8 of it), lines such as beta = 0, "
            "and very anisotropic points where two slow branches coalesce")
    Pi = X @ np.linalg.solve(YX, Y)
    G = np.linalg.inv(M0 + Pi) - Pi
    a = np.atleast_1d(np.asarray(azimuth, dtype=float))
    m1 = -1j * (np.cos(a)[:, None] * ex + np.sin(a)[:, None] * ey)  # (na, 20)
    YM1X = np.einsum("kn,an,nl->akl", Y, m1, X)
    B1 = np.linalg.solve(YX, YM1X)
    M1GM1 = m1[:, :, None] * G[None] * m1[:, None, :]
    B2 = -np.linalg.solve(YX, np.einsum("kn,anm,ml->akl", Y, M1GM1, X))
    return X, YX, B1, B2
