"""The deflated block form of ``det(J - i q S - kappa C)`` and the accurate roots.

Force balance gives two exact left null vectors of ``J`` (``vz``, ``vx``) and
the fixed set two right null vectors (``P vz``, ``P vx``).  In the bases
``L = [W; E]``, ``R = [U, F]`` the pencil of Eq. linearh is

    L (J - i q S - kappa C) R = [[a, b], [d, G]],
    a = -i q W S U - kappa W C U,   G = E J F - i q E S F - kappa E C F,

with the blocks that force balance makes vanish set exactly to zero, and
``f = det(L) det(R) det(G) det(a - b G^-1 d)``.  Here: the cached blocks of a
fixed point (:class:`_Deflation`, with the second-order low-q coefficients
``mu_j`` of Eq. kab), the accurate path :func:`_roots` (batched eig of
``M(q)``, the roots eig does not resolve polished by Aberth-Ehrlich
iteration on the structured ``f / f'``), and eigenvectors from the block
form or by inverse iteration.  See ``docs/spectrum.md`` for the derivation
and the accuracy measured.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.linalg import null_space

from .linear import fourier_operator
from .star import boltzmann_jacobian

from ._floats import EPS as _EPS  # noqa: E402
_MAXITER = 80
#: Eigenvectors from the block form for |q| below this fraction of the fast
#: scale (the slow pair is nearly degenerate there).
_VEC_CLUSTER = 1e-3
#: Relative shift of the inverse iteration off an accurate root.
_SHIFT = 1.0 + 2.0 ** -44 * np.exp(0.628j)


@dataclass(frozen=True)
class _Deflation:
    """Constant blocks of ``L (J - i q S - kappa C) R`` (module docstring)."""

    sig: np.ndarray      # W S U (2x2; diagonal unless at p = 1)
    gam: np.ndarray      # W C U
    wsf: np.ndarray      # W S F (2x4)
    wcf: np.ndarray
    esu: np.ndarray      # E S U (4x2)
    ecu: np.ndarray
    ejf: np.ndarray      # E J F (4x4)
    esf: np.ndarray
    ecf: np.ndarray
    U: np.ndarray        # right basis columns (6x2), (6x4)
    F: np.ndarray
    lam0: np.ndarray     # i c_j (2,), or None at the isotropic point
    mu: np.ndarray       # second-order coefficients (2,), or None
    q_cluster: float     # smallest singular value of E J F: the fast scale
    symmetric: bool      # fixed point invariant under x -> -x
    mirror_basis: np.ndarray   # V with V^-1 M V real (reduced space)
    J: np.ndarray        # the Jacobian itself (6x6)


def _is_mirror_symmetric(fp):
    star = fp.star
    if not star.symmetric:
        return False
    P = fp.P
    return bool((np.abs(P[list(star.mirror)] - P) <= 8 * _EPS * P).all())


@lru_cache(maxsize=256)
def _deflation_cached(star, P_bytes, logP_bytes, symmetric):
    P = np.frombuffer(P_bytes)
    dP = np.expm1(np.frombuffer(logP_bytes))
    vz, vx = star.vz, star.vx
    J = boltzmann_jacobian(P)
    W = np.stack([vz, vx])                       # exact left null rows
    U = np.stack([P * vz, P * vx], axis=1)       # right null columns
    # Odd third moments of P: the constant part of P sums to exactly zero
    # (v_{n+3} = -v_n), so sum over P - 1 to keep relative accuracy at p ~ 1.
    Wd = W * dP
    sig = (Wd * vx) @ np.stack([vz, vx], axis=1)
    gam = (Wd * vz) @ np.stack([vz, vx], axis=1)
    lam0 = None
    if np.any(gam != 0) and abs(np.linalg.det(gam)) > 0:
        s = np.linalg.solve(gam, sig)
        ev, R2 = np.linalg.eig(s)
        cond = np.linalg.cond(R2)
        if np.isfinite(cond) and cond < 1e8 and ev[0] != ev[1]:
            if np.all(np.isreal(ev)):
                ev, R2 = ev.real, R2.real
            Lt = np.linalg.inv(gam @ R2)       # l^T: l^T gam R2 = I
            W = Lt @ W
            U = U @ R2
            sig = np.diag(ev).astype(R2.dtype)
            gam = np.eye(2, dtype=R2.dtype)
            lam0 = -1j * ev
    E = null_space(np.stack([star.vz, star.vx])).T      # 4x6, orthonormal
    F = null_space(np.stack([P * vz, P * vx])).astype(U.dtype)   # 6x4
    Sd, Cd = np.diag(vx), np.diag(vz)
    active = np.flatnonzero(vz != 0)
    k = active.size
    V = np.eye(k, dtype=complex)
    if symmetric:
        # Columns e_a + e_Ra, i (e_a - e_Ra): conj(V) = R V, V^-1 M V real.
        pos = {int(a): i for i, a in enumerate(active)}
        cols, done = [], set()
        for a in active:
            b = star.mirror[int(a)]
            if a in done:
                continue
            ea, eb = np.zeros(k), np.zeros(k)
            ea[pos[int(a)]] = 1.0
            eb[pos[b]] = 1.0
            if b == a:
                cols.append(ea.astype(complex))
            else:
                cols.append((ea + eb) / np.sqrt(2))
                cols.append(1j * (ea - eb) / np.sqrt(2))
            done.update({int(a), b})
        V = np.stack(cols, axis=1)
    wsf, wcf, esu, ecu, ejf = (W @ Sd @ F, W @ Cd @ F, E @ Sd @ U,
                               E @ Cd @ U, E @ J @ F)
    mu = None
    if lam0 is not None:
        # Second order (docs/spectrum.md, "Low-q theory"):
        # mu_j = -l_j Y(i c_j) r_j / l_j W C U r_j with Y = (b/q) (E J F)^-1 (d/q) at kappa = i c_j q.
        b = -1j * wsf - lam0[:, None] * wcf                  # rows j
        d = -1j * esu - lam0[None, :] * ecu                  # columns j
        Y = np.einsum("ji,ij->j", b, np.linalg.solve(ejf, d))
        mu = -Y / np.diag(gam)
    return _Deflation(sig=sig, gam=gam, wsf=wsf, wcf=wcf, esu=esu, ecu=ecu,
                      ejf=ejf, esf=E @ Sd @ F, ecf=E @ Cd @ F, U=U, F=F,
                      lam0=lam0, mu=mu,
                      q_cluster=float(np.linalg.svd(ejf,
                                                    compute_uv=False)[-1]),
                      symmetric=symmetric, mirror_basis=V, J=J)


def _cache_key(fp):
    """Arguments of the per-fixed-point caches: ``(star, P, log P, sym)``.

    For a mirror-symmetric fixed point the densities are symmetrised exactly,
    so that conjugate pairs of roots come out exactly conjugate.
    """
    sym = _is_mirror_symmetric(fp)
    P, logP = fp.P, fp.log_P
    if sym:
        mir = list(fp.star.mirror)
        P = 0.5 * (P + P[mir])
        logP = 0.5 * (logP + logP[mir])
    return (fp.star, np.ascontiguousarray(P).tobytes(),
            np.ascontiguousarray(logP).tobytes(), sym)


def _deflation(fp):
    return _deflation_cached(*_cache_key(fp))


def _blocks(df, q, kappa):
    """The blocks a, b, d, G at (q, kappa) (broadcast batch shapes)."""
    iq = (1j * q)[..., None, None]
    kp = kappa[..., None, None]
    a = -iq * df.sig - kp * df.gam
    b = -iq * df.wsf - kp * df.wcf
    d = -iq * df.esu - kp * df.ecu
    G = df.ejf - iq * df.esf - kp * df.ecf
    return a, b, d, G


def _newton_step(df, q, kappa):
    """``f`` and ``f'`` of ``f = det(J - i q S - kappa C)``, block-structured.

    Returns ``det Z`` and ``det Z f'/f`` (their ratio is the Newton step;
    both are finite where ``Z`` is singular), ``Z`` and ``G^-1 d``.
    """
    a, b, d, G = _blocks(df, q, kappa)
    rhs = np.concatenate([d, np.broadcast_to(df.ecu, d.shape),
                          np.broadcast_to(df.ecf, G.shape)], axis=-1)
    Y = np.linalg.solve(G, rhs)
    Yd, Yc = Y[..., :2], Y[..., 4:]
    bY = b @ Y                            # [b Yd | b Yu | b Yc]
    Z = a - bY[..., :2]
    dZ = -df.gam + df.wcf @ Yd - bY[..., 4:] @ Yd + bY[..., 2:4]
    det = Z[..., 0, 0] * Z[..., 1, 1] - Z[..., 0, 1] * Z[..., 1, 0]
    tr_adj = (Z[..., 1, 1] * dZ[..., 0, 0] - Z[..., 0, 1] * dZ[..., 1, 0]
              - Z[..., 1, 0] * dZ[..., 0, 1] + Z[..., 0, 0] * dZ[..., 1, 1])
    trG = np.trace(Yc, axis1=-2, axis2=-1)
    denom = tr_adj - det * trG            # = det * f'/f
    return det, denom, Z, Yd


def _polish(df, q, kappa0, fixed):
    """Aberth-Ehrlich iteration on ``f`` for the rows ``q``.

    Only the free roots move; ``fixed`` ones (accurate plain eigenvalues, the
    neutral roots at q = 0) are held but still repel the others, which
    deflates them from ``f``; a converged root is a zero of ``f`` whatever
    the held values.  A row stops when its relative correction is at
    rounding level, or when it has stalled at its noise floor (near-double
    roots at the isotropic point).  Returns the roots and, per row, the
    relative size of the last correction (the rounding noise of the
    structured ``f / f'``).
    """
    kappa = kappa0.copy()
    nr, k = kappa.shape
    live = np.ones(nr, dtype=bool)
    best = np.full(nr, np.inf)
    stall = np.zeros(nr, dtype=int)
    last = np.zeros(nr)
    cols = np.arange(k)
    for _ in range(_MAXITER):
        r, c = np.nonzero(~fixed & live[:, None])
        if r.size == 0:
            break
        kr = kappa[r, c]
        det, denom, _, _ = _newton_step(df, q[r], kr)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            N = np.where(denom != 0, det / denom, 0.0)
            diff = kr[:, None] - kappa[r]
            other = cols[None, :] != c[:, None]
            rep = np.where(other, 1.0 / np.where(other, diff, 1.0), 0.0)
            w = N / (1.0 - N * rep.sum(axis=1))
        w = np.where(np.isfinite(w), w, 0.0)
        kappa[r, c] = kr - w
        rel = np.abs(w) / np.where(kr != w, np.abs(kr - w), 1.0)
        step = np.zeros(nr)
        np.maximum.at(step, r, rel)
        rows = np.flatnonzero(live)
        st = step[rows]
        last[rows] = st
        stall[rows] = np.where(st >= 0.5 * best[rows], stall[rows] + 1, 0)
        best[rows] = np.minimum(best[rows], st)
        done = (st <= 16 * _EPS) | ((stall[rows] >= 3) & (best[rows] < 1e-6))
        live[rows[done]] = False
    return kappa, last


def _symmetrise_pairs(kappa):
    """Make conjugate pairs exact (mirror-symmetric fixed points, q real)."""
    dist = np.abs(kappa[:, :, None] - np.conj(kappa)[:, None, :])
    partner = np.argmin(dist, axis=2)
    mate = np.take_along_axis(kappa, partner, axis=1)
    out = 0.5 * (kappa + np.conj(mate))
    own = partner == np.arange(kappa.shape[1])[None, :]
    return np.where(own, out.real + 0j, out)


def _sort_rows(kappa):
    """Sort each row by real part, ties by imaginary part (NumPy's order of
    complex numbers)."""
    return np.sort(kappa, axis=1)


def _eig_rows(fp, df, q, *, vectors):
    """Plain batched eig of M(q) (real form for mirror-symmetric points).

    Returns the eigenvalues, the reduced eigenvectors (or None), the
    operator and a per-row absolute error scale ``16 eps ||M||_F``.
    """
    op = fourier_operator(fp, q)
    M = op.M
    X = None
    if df.symmetric:
        V = df.mirror_basis
        Mr = (np.linalg.solve(V, M) @ V).real
        if vectors:
            w, X = np.linalg.eig(Mr)
            X = V @ X
        else:
            w = np.linalg.eigvals(Mr)
        w = w.astype(complex)
    elif vectors:
        w, X = np.linalg.eig(M)
    else:
        w = np.linalg.eigvals(M)
    err = 16 * _EPS * np.sqrt(np.sum(M.real ** 2 + M.imag ** 2, axis=(1, 2)))
    return w, X, op, err


def _roots(fp, q, *, need_vectors=False, polish=True):
    """All k roots for real q (rows), accurate; optionally eigenvectors.

    ``polish=False`` (needs the vectors): a row keeps its plain eigenvalues
    where the Bauer-Fike bound ``b = 16 eps ||M|| cond(X)`` (``X`` the
    eigenvectors, columns of unit norm, ``cond`` in the Frobenius norm) is
    below ``1e3 * 16 eps ||M||`` and below ``|Re kappa| / 4`` for every
    root (so the count of decaying roots is exact); the other rows
    (near-double roots, the isotropic cluster, an unresolved sign) are
    polished as with ``polish=True``.
    """
    df = _deflation(fp)
    qa = np.abs(q)
    w, X, op, err = _eig_rows(fp, df, qa, vectors=need_vectors)
    # Roots that plain eig does not resolve to full relative accuracy (the
    # slow pair, the isotropic cluster) are polished, the others are held.
    # The block form pays where a slow cluster exists (q below the fast
    # scale of J); at larger q its blocks cancel and plain eig is better.
    e = err[:, None]
    need = (e > 1e-13 * np.abs(w)) | (e > 1e-8 * np.abs(w.real))
    if not polish:
        cond = _cond_frobenius(X / np.linalg.norm(X, axis=1, keepdims=True))
        bound = e * cond[:, None]
        lean = (cond <= 1e3) & (bound <= 0.25 * np.abs(w.real)).all(axis=1)
        need &= ~lean[:, None]
    need &= (qa <= df.q_cluster)[:, None]
    zero = qa == 0
    need[zero] = True
    rows = np.flatnonzero(need.any(axis=1))
    polished = np.zeros(q.shape, dtype=bool)
    if rows.size:
        qb, wb = qa[rows], w[rows]
        fixed = ~need[rows]
        zb = zero[rows]
        if np.any(zb):
            # q = 0: the neutral roots (2, or 4 at the isotropic point) are
            # exact zeros; they stay fixed and deflate the others.
            n0 = min(2 if df.lam0 is not None else 4, wb.shape[1])
            idx = np.argsort(np.abs(wb[zb]), axis=1)[:, :n0]
            wz, fz = wb[zb], fixed[zb]
            np.put_along_axis(wz, idx, 0.0, axis=1)
            np.put_along_axis(fz, idx, True, axis=1)
            wb[zb], fixed[zb] = wz, fz
        wb, seeded = _seed_slow(df, qb, wb, fixed)
        fixed &= ~seeded
        wb = _separate(wb, fixed, qb)
        wb, noise = _polish(df, qb, wb, fixed)
        scale = (err[rows][:, None] / np.where(w[rows] != 0,
                                               np.abs(w[rows]), 1.0))
        plain_rel = np.where(fixed, 0.0, scale).max(axis=1)
        # Keep a polished row unless it failed to converge (its noise is an
        # honest estimate; the plain bound ignores the eigenvalue condition),
        # or, if it stalled, unless its last correction is not smaller than
        # the Newton correction of the plain roots themselves (near-double
        # roots close to the isotropic point: plain eig is ~sqrt(eps) off
        # there, the stalled Aberth iterate far closer).
        keep = (noise <= np.maximum(1e-8, plain_rel)) | zb
        if not keep.all():
            st = np.flatnonzero(~keep)
            qq = np.broadcast_to(qb[st, None], wb[st].shape)
            plain = w[rows[st]]
            with np.errstate(all="ignore"):
                det, denom, _, _ = _newton_step(df, qq, plain)
                corr = np.abs(det / denom) / np.abs(plain)
            corr = np.where(fixed[st] | ~np.isfinite(corr), 0.0, corr)
            keep[st] = noise[st] < corr.max(axis=1)
        w = w.copy()
        w[rows[keep]] = wb[keep]
        polished[rows[keep]] = True
    if df.symmetric:
        w = _symmetrise_pairs(w)
    vec = None
    if need_vectors:
        vec = op.lift @ X
        if np.any(polished):
            vec[polished] = _structured_vectors(df, qa[polished],
                                                w[polished])
        vec = _normalise(vec)
    neg = q < 0
    if np.any(neg):
        w = np.where(neg[:, None], np.conj(w), w)
        if vec is not None:
            vec = np.where(neg[:, None, None], np.conj(vec), vec)
    return (w, vec) if need_vectors else w


def _cond_frobenius(X):
    """``||X||_F ||X^-1||_F`` per row (>= the 2-norm condition number;
    ``inf`` where ``X`` is numerically singular)."""
    with np.errstate(all="ignore"):
        try:
            inv = np.linalg.inv(X)
        except np.linalg.LinAlgError:
            return np.full(X.shape[0], np.inf)
        c = (np.linalg.norm(X, axis=(1, 2))
             * np.linalg.norm(inv, axis=(1, 2)))
    return np.where(np.isfinite(c), c, np.inf)


def _seed_slow(df, q, kappa, fixed):
    """Replace the plain slow pair by ``i c_j q + mu_j q^2`` where valid.

    Plain eig resolves the slow pair only to ``eps ||M||`` absolutely; where
    the low-q series is accurate to better than 1e-3 its values are far
    better starting points.
    """
    seeded = np.zeros(kappa.shape, dtype=bool)
    if df.lam0 is None:
        return kappa, seeded
    kappa = kappa.copy()
    ok = (np.abs(q)[:, None] * np.abs(df.mu)[None, :]
          < 1e-3 * np.abs(df.lam0)[None, :]).all(axis=1) & (q != 0)
    if not np.any(ok):
        return kappa, seeded
    pred = df.lam0[None, :] * q[ok, None] + df.mu[None, :] * q[ok, None] ** 2
    rows = kappa[ok]
    taken = np.zeros(rows.shape, dtype=bool)
    for j in range(2):
        dist = np.where(taken, np.inf, np.abs(rows - pred[:, j:j + 1]))
        i = np.argmin(dist, axis=1)
        np.put_along_axis(rows, i[:, None], pred[:, j:j + 1], axis=1)
        np.put_along_axis(taken, i[:, None], True, axis=1)
    kappa[ok] = rows
    seeded[ok] = taken
    return kappa, seeded


def _separate(kappa, fixed, q):
    """Spread the starting values off the real axis and apart.

    Aberth iteration from real starting values of a conjugate-symmetric
    problem cannot leave the real axis, and coincident values do not
    separate; a relative nudge of 1e-6 with distinct phases costs one or two
    iterations.
    """
    k = kappa.shape[1]
    phase = np.exp(1j * (1.0 + 2.399963 * np.arange(k)))[None, :]
    nudged = kappa * (1 + 1e-6 * phase) + 1e-6 * np.abs(q)[:, None] * phase
    return np.where(fixed, kappa, nudged)


def _structured_vectors(df, q, kappa):
    """Eigenvectors from the block form: v = U z1 + F z2, z2 = -G^-1 d z1."""
    qq = np.broadcast_to(q[:, None], kappa.shape)
    _, _, Z, Yd = _newton_step(df, qq, kappa)
    # Null vector of the 2x2 Z from its larger row.
    r0 = np.abs(Z[..., 0, 0]) + np.abs(Z[..., 0, 1])
    r1 = np.abs(Z[..., 1, 0]) + np.abs(Z[..., 1, 1])
    use0 = (r0 >= r1)[..., None]
    z_a = np.stack([Z[..., 0, 1], -Z[..., 0, 0]], axis=-1)
    z_b = np.stack([Z[..., 1, 1], -Z[..., 1, 0]], axis=-1)
    z1 = np.where(use0, z_a, z_b)
    zero = np.all(z1 == 0, axis=-1, keepdims=True)
    z1 = np.where(zero, np.array([1.0, 0.0]), z1)
    z2 = -np.einsum("...ij,...j->...i", Yd, z1)
    v = np.einsum("ni,...i->...n", df.U, z1) + np.einsum("ni,...i->...n",
                                                         df.F, z2)
    return np.moveaxis(v, -1, -2)          # (nr, 6, k)


def _normalise(vec):
    """Columns of unit 2-norm with the largest component real > 0."""
    a2 = vec.real * vec.real + vec.imag * vec.imag
    big = np.argmax(a2, axis=1)[:, None, :]
    ph = np.take_along_axis(vec, big, axis=1)
    # conj(ph) / (|ph| ||v||): one complex factor per column
    scale = np.sqrt(np.take_along_axis(a2, big, axis=1)
                    * a2.sum(axis=1, keepdims=True))
    return vec * (np.conj(ph) / scale)


#: Right-hand side of the inverse iteration: generic (no symmetry of the
#: star can make it orthogonal to a left eigenvector).
_PROBE = (1.0 + np.arange(6) / 7.0) * np.exp(2.399963j * np.arange(6))


def _null_vectors(df, fp, q, kappa):
    """Unit eigenvectors (nq, 6, m) of Eq. linearh for accurate roots.

    Far below the fast scale (``|q| <= 1e-3 q_cluster``, where the slow
    pair is nearly degenerate) from the block form
    (:func:`_structured_vectors`, accurate for the slow cluster); the
    others by one step of inverse iteration on the full pencil,
    ``(J - i q S - sigma C) v = b`` (a batched LU solve), with the shift
    ``sigma`` moved off the accurate root ``kappa`` by a relative 6e-14 in a
    generic direction: at a real root of a mirror-symmetric point the LU
    would otherwise meet exactly zero pivots.  The vector is then accurate
    to ``~ 6e-14 |kappa| / gap`` (``gap`` the distance to the nearest other
    root; at most ~3e-10 in the tests, where the accurate path gives
    1e-15): ample for the response at ``rtol >= 1e-8``.  An exactly
    singular LU all the same falls back to batched eig.
    """
    qa = np.abs(q)
    # kappa(-q) = conj(kappa(q)): solve at |q|, conjugate back.
    neg = q < 0
    kap = np.where(neg[:, None], np.conj(kappa), kappa)
    vec = np.empty((q.size, 6, kappa.shape[1]), dtype=complex)
    low = qa <= _VEC_CLUSTER * df.q_cluster
    if low.any():
        vec[low] = _structured_vectors(df, qa[low], kap[low])
    high = np.flatnonzero(~low)
    if high.size:
        J, star = df.J, fp.star
        # A shift off kappa by a relative 6e-14 in a generic direction: the
        # vector moves by ~6e-14 |kappa| / gap, and no symmetry makes a
        # pivot exactly zero (with 9e-16 some still were: the fallback then
        # costs an accurate eig).
        sigma = kap[high] * _SHIFT
        diag = ((-1j * qa[high, None, None]) * star.vx
                - sigma[:, :, None] * star.vz)
        A = np.empty(diag.shape + (6,), dtype=complex)
        A[...] = J
        d = np.arange(6)
        A[..., d, d] += diag
        try:
            x = np.linalg.solve(
                A, np.broadcast_to(_PROBE, diag.shape)[..., None])
        except np.linalg.LinAlgError:
            return _eig_vectors(fp, q, kappa)
        vec[high] = np.moveaxis(x[..., 0], -1, -2)
    vec = _normalise(vec)
    return np.where(neg[:, None, None], np.conj(vec), vec)


def _eig_vectors(fp, q, kappa):
    """Eigenvectors for ``kappa`` from batched eig (the fallback)."""
    w, vec = _roots(fp, q, need_vectors=True, polish=True)
    pick = np.argmin(np.abs(w[:, :, None] - kappa[:, None, :]), axis=1)
    return np.take_along_axis(vec, pick[:, None, :], axis=2)


@dataclass(frozen=True, eq=False)
class LowQ:
    """Low-q form ``kappa_pm ~ +-i c_pm q - D_pm q^2`` of the slow pair.

    Unpacks and indexes as the pair ``(D, c)``: ``D, c = low_q(star, p)``.

    Attributes
    ----------
    D, c : float
        Means of the two branches, ``(D_plus + D_minus)/2`` and ``(c_plus +
        c_minus)/2``; equal to each branch for the symmetric stars (Eq. hab,
        Eq. vab).  ``D < 0`` means the slow pair grows with depth (``p < 1``).
    D_plus, c_plus : float
        The branch with ``Im kappa ~ +c_plus q`` (``q > 0``): the mode
        ``exp(i q (x + c_plus z))``, a peak moving toward ``-x`` with depth.
    D_minus, c_minus : float
        The branch with ``Im kappa ~ -c_minus q``: a peak moving toward
        ``+x``.  ``c_plus, c_minus > 0`` for the fixed points of the paper.
    mu : ndarray, shape (2,), complex
        Exact second-order coefficients, ``kappa = i c q + mu q^2 +
        O(q^3)``, order (plus, minus); ``D = -Re mu``.  ``Im mu`` vanishes
        for the unsheared fixed points.
    """

    D: float
    c: float
    D_plus: float
    c_plus: float
    D_minus: float
    c_minus: float
    mu: np.ndarray

    @property
    def q_AB(self):
        """Crossover ``c / |D|`` out of region A (Fig. hhspectrum): where the
        diffusive term ``D q^2`` equals the propagating one ``c q``."""
        return self.c / abs(self.D)

    def __iter__(self):
        return iter((self.D, self.c))

    def __len__(self):
        return 2

    def __getitem__(self, index):
        return (self.D, self.c)[index]


def low_q_of(fp):
    """:func:`dfcn.low_q` of a checked fixed point (second-order perturbation
    theory of the deflated problem, ``docs/spectrum.md``)."""
    df = _deflation(fp)
    if df.lam0 is None:
        raise ValueError(
            "p = 1 (anisotropy 0) is the isotropic fixed point: D is "
            "infinite there and the slow roots are kappa = -|q| + O(q^2), so "
            "the low-q form -D q^2 + i c q does not exist; use p != 1")
    mu = df.mu
    c = df.lam0.imag
    plus = int(np.argmax(c))
    minus = 1 - plus
    mu = mu[[plus, minus]]
    c_plus, c_minus = float(c[plus]), float(-c[minus])
    D_plus, D_minus = float(-mu[0].real), float(-mu[1].real)
    return LowQ(D=0.5 * (D_plus + D_minus), c=0.5 * (c_plus + c_minus),
                D_plus=D_plus, c_plus=c_plus, D_minus=D_minus,
                c_minus=c_minus, mu=mu)
