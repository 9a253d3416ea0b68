"""The linearised spectrum kappa(q) about a fixed point (Secs. 4, 5.1).

A Fourier mode ``Q(z) exp(i q x)`` of a perturbation of a uniform fixed point
obeys ``C dQ/dz = (J - i q S) Q`` (Eq. linearh, see :mod:`dfcn.linear`), so
its depth dependence is ``exp(kappa z)`` with ``kappa`` a root of

    f(kappa) = det(J - i q S - kappa C) = 0,        C = diag(vz), S = diag(vx),

a polynomial of degree ``k`` = number of non-horizontal directions (4 for the
horizontal star, 6 otherwise).  ``spectrum`` returns the ``k`` roots, i.e.
the eigenvalues of the reduced ``M(q)``; ``decaying_modes`` the ``m =
len(star.top)`` roots with negative real part and their eigenvectors;
``low_q`` the exact coefficients of ``kappa ~ i c q - D q^2`` (Eq. kab).

Method
------
Force balance gives two exact left null vectors of ``J`` (``vz`` and ``vx``:
``sum_n v_n R_n(P) = 0`` for every ``P``) and the fixed set two right null
vectors (``P vz``, ``P vx``).  In the basis ``L = [W; E]``, ``R = [U, F]``
(``W`` the left null rows, ``U`` the right null columns, ``E``, ``F``
orthonormal complements) the matrix ``L (J - i q S - kappa C) R`` is

    [[ a, b ],        a = -i q W S U - kappa W C U          (2 x 2)
     [ d, G ]]        b = -i q W S F - kappa W C F
                      d = -i q E S U - kappa E C U
                      G = E J F - i q E S F - kappa E C F   (regular)

with the blocks that force balance makes vanish set to exactly zero: no
rounding error of ``J`` can then lift the two slow roots off ``O(q)``.
``f = det(L) det(R) det(G) det(a - b G^-1 d)``, and its logarithmic
derivative is evaluated from this block form, so that every block keeps its
own relative accuracy.  ``W`` and ``U`` are rotated so that ``W S U`` and
``W C U`` are diagonal; then the leading term of ``a`` is
``diag(i c_j q - kappa)`` with ``c_j`` real and the real part ``-D q^2`` of
a slow root is not swamped by the rounding of ``i c q``.  The odd moments in
``W S U`` and ``W C U``, which vanish at the isotropic point, are summed over
``P_n - 1 = expm1(ln P_n)``.

The roots are first computed by a batched ``numpy.linalg.eig`` of ``M(q)``
(of a real similar matrix when the fixed point is mirror symmetric, which
also makes conjugate pairs exact).  Roots that plain eig cannot resolve to
full relative accuracy (absolute error ``~ eps ||M||`` against a small modulus
or real part: the slow pair, the ``O(q)``/``O(p - 1)`` cluster near the
isotropic point), for ``q`` below the fast scale ``sigma_min(E J F)``, are
polished by Aberth-Ehrlich iteration on ``f`` with the structured
logarithmic derivative; the accurate roots are held and deflate the others.
The slow pair is seeded with the low-q series ``i c_j q + mu_j q^2`` where
that is accurate.  All of it is batched over ``q`` (no Python loop over
wavenumbers).

Accuracy (tests, against 40-digit mpmath): relative error of every root
below 1e-11 for ``p`` in ``[1 + 1e-6, 1e3]``, ``q`` in ``[1e-8, 1e3]``, all
orientations and general fixed points; the real part ``-D q^2`` of the slow
pair keeps ~1e-11 relative accuracy down to ``q = 1e-10`` (plain eig loses
its sign there for ``p >~ 1e3``).  The worst case,
``p = 1 + 1e-6`` at ``q ~ 1e-3`` (a near-double root), is ~2e-12, the
inherent conditioning: changing ``p`` by one ulp moves those roots by 6e-13.

Speed: the batched LAPACK eig dominates; ``spectrum`` costs 1 - 2 times a
batched ``eigvals`` and about the same as a Python loop of ``eig`` (which at
``q = 1e-8`` is wrong in the 8th digit of the slow pair and in the sign of its
real part for ``p >~ 1e3``).

Low-q theory (``low_q``)
-------------------------
With ``kappa = q lambda``: ``det(a - b G^-1 d) / q^2 = 0`` reads
``det(-i W S U - lambda W C U - q Y(lambda)) = 0``.  At ``q = 0`` the two
slow roots are ``lambda_j = i c_j`` from the 2 x 2 pencil ``(-i W S U,
W C U)``; first order in ``q`` gives ``mu_j = -l_j Y(i c_j) r_j / (l_j W C U
r_j)`` and ``kappa_j = i c_j q + mu_j q^2 + O(q^3)``, so ``D_j = -Re mu_j``.
This reproduces Eq. hab and Eq. vab to rounding and gives ``c^2 = nu2``
(Sec. 5.1) for every symmetric fixed point.  For a rotated star the two
branches differ (``c_+ != c_-``, ``D_+ != D_-``).

Findings (computed, not quoted)
-------------------------------
* Vertical star, large ``p``: from Eq. vab itself ``c -> (3/(4p))^(1/2)``
  and ``D -> (3/8)/p``; the paper's prose has them swapped ("c ~ (3/8)/p,
  D ~ (4p/3)^(-1/2)").  E.g. ``p = 1e4``: ``c = 8.66015e-3`` vs
  ``(3/(4p))^(1/2) = 8.66025e-3`` (the prose's ``(3/8)/p = 3.75e-5``), and
  ``D = 3.74981e-5`` vs ``(3/8)/p = 3.75e-5`` (the prose's ``(4p/3)^(-1/2)
  = 8.66e-3``).  Eliminating ``p`` gives ``D ~ c^2 / 2`` (``c ~ (2D)^(1/2)``),
  not "c ~ D^2/2".  Near the isotropic point, ``p = 1 + eps``, the paper is
  right: ``c ~ 3^(-1/2) (1 - 2 eps^2 / 9)``, ``D ~ 1/(3 eps)`` and
  ``c ~ 3^(-1/2) (1 - (2/81) D^-2)``.
* ``p -> 1``: ``W C U`` and ``W S U`` vanish like ``p - 1/p``, so ``D``
  diverges.  At ``p = 1`` exactly the zero root of ``M(0)`` is fourfold
  (horizontal star: ``M(0)`` is nilpotent) and the low-q form does not
  exist: the four small roots are ``kappa = +-|q| + O(q^2)`` (``-|q| +- (2/9)
  i q^2`` horizontal, ``-|q| +- (2/9) q^2`` vertical), i.e. region B reaches
  ``q = 0`` and ``low_q`` raises.  There are still ``m`` decaying roots for
  every ``q != 0``.
* ``p < 1`` (upward chains dominant): ``P(1/p)`` is ``P(p)`` rotated by
  ``pi`` (``P_n P_{n+3} = 1``), so ``kappa(1/p, q) = -conj(kappa(p, q))``.
  ``low_q`` returns the signed ``D < 0``: the
  slow pair grows with depth.  The number of decaying roots is nevertheless
  still ``m`` for every ``q != 0`` (the fast roots change sign instead), so
  ``decaying_modes`` returns them: a semi-infinite response then decays
  exponentially, with no diffusive peaks.
* The count of decaying roots differs from ``m`` only at ``q = 0`` (two
  neutral roots), where ``decaying_modes`` raises.
* Regions of Fig. hhspectrum (horizontal star): A, ``Re kappa ~ -D q^2`` for
  ``q << q_AB = c / D`` (``LowQ.q_AB``; ``1.0e-3`` at ``p = 1.001``, ``2.2``
  at ``p = 3``); B, at ``p = 1.001`` the isotropic linear law ``Re kappa ~
  -q`` for ``0.03 <~ q <~ 1``; C, a plateau for ``q >~ 30`` at ``Re kappa ->
  -3.463`` (``p = 1.001``; ``-2 sqrt(3)`` at ``p = 1``), ``-2.694``
  (``p = 3``).
* Fig. hvspectrum / hvcontour (vertical, ``p = 2``): the uppermost decaying
  real branch has its broad local maximum at ``q = 2.52`` (``Re kappa =
  -0.8066``), just after the slow complex pair splits into two real roots at
  ``q ~ 1.95``; the paper's "near q = 2.5" is right for ``p = 2``.  At
  ``p = 1.1`` there is no such peak (only a tiny one at ``q ~ 0.64``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import numpy as np
from scipy.linalg import null_space

from ._checks import real_array
from .fixed import FixedPoint, fixed_point
from .linear import fourier_operator
from .star import as_star, boltzmann_jacobian

__all__ = ["spectrum", "low_q", "LowQ", "decaying_modes", "DecayingModes"]

_EPS = np.finfo(float).eps
_MAXITER = 80


class DecayingModes(NamedTuple):
    """Decaying eigenmodes of Eq. linearh.

    Attributes
    ----------
    q : ndarray, shape (nq,)
    kappa : ndarray, shape (nq, m), complex
        The ``m = len(star.top)`` roots with negative real part, sorted by
        real part (ties by imaginary part).
    vectors : ndarray, shape (nq, 6, m), complex
        Their full six-component eigenvectors (horizontal directions
        included), unit 2-norm, largest component real and positive; column
        ``j`` belongs to ``kappa[:, j]``.
    """

    q: np.ndarray
    kappa: np.ndarray
    vectors: np.ndarray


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


@dataclass(frozen=True)
class _Deflation:
    """Constant blocks of ``L (J - i q S - kappa C) R`` (see module Notes)."""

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


def _check_fp(fp):
    if not isinstance(fp, FixedPoint):
        raise ValueError("fp must be a FixedPoint (see dfcn.fixed_point); "
                         f"got {type(fp).__name__}")
    return fp


def _resolve(star, p, anisotropy, tilt):
    star = as_star(star)
    if p is None and anisotropy is None:
        raise ValueError("give p (> 0) or anisotropy (>= 0, with optional "
                         "tilt)")
    return fixed_point(star, p, anisotropy=anisotropy, tilt=tilt)


def _is_mirror_symmetric(fp):
    star = fp.star
    if not star.symmetric:
        return False
    return bool(np.allclose(fp.P[list(star.mirror)], fp.P, rtol=8 * _EPS,
                            atol=0.0))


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
        # Second order (module Notes): mu_j = -l_j Y(i c_j) r_j / l_j W C U r_j
        # with Y = (b/q) (E J F)^-1 (d/q) at kappa = i c_j q.
        b = -1j * wsf - lam0[:, None] * wcf                  # rows j
        d = -1j * esu - lam0[None, :] * ecu                  # columns j
        Y = np.einsum("ji,ij->j", b, np.linalg.solve(ejf, d))
        mu = -Y / np.diag(gam)
    return _Deflation(sig=sig, gam=gam, wsf=wsf, wcf=wcf, esu=esu, ecu=ecu,
                      ejf=ejf, esf=E @ Sd @ F, ecf=E @ Cd @ F, U=U, F=F,
                      lam0=lam0, mu=mu,
                      q_cluster=float(np.linalg.svd(ejf,
                                                    compute_uv=False)[-1]),
                      symmetric=symmetric, mirror_basis=V)


def _deflation(fp):
    sym = _is_mirror_symmetric(fp)
    P = fp.P
    logP = fp.log_P
    if sym:
        mir = list(fp.star.mirror)
        P = 0.5 * (P + P[mir])
        logP = 0.5 * (logP + logP[mir])
    return _deflation_cached(fp.star, np.ascontiguousarray(P).tobytes(),
                             np.ascontiguousarray(logP).tobytes(), sym)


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
    Yd, Yu, Yc = Y[..., :2], Y[..., 2:4], Y[..., 4:]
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
    """Sort each row by real part, ties by imaginary part."""
    order = np.lexsort((kappa.imag, kappa.real), axis=-1)
    return np.take_along_axis(kappa, order, axis=1)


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


def _roots(fp, q, *, need_vectors=False):
    """All k roots for real q (rows), accurate; optionally eigenvectors."""
    df = _deflation(fp)
    qa = np.abs(q)
    w, X, op, err = _eig_rows(fp, df, qa, vectors=need_vectors)
    # Roots that plain eig does not resolve to full relative accuracy (the
    # slow pair, the isotropic cluster) are polished, the others are held.
    # The block form pays where a slow cluster exists (q below the fast
    # scale of J); at larger q its blocks cancel and plain eig is better.
    e = err[:, None]
    need = (e > 1e-13 * np.abs(w)) | (e > 1e-8 * np.abs(w.real))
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
        # honest estimate; the plain bound ignores the eigenvalue condition).
        keep = (noise <= np.maximum(1e-8, plain_rel)) | zb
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
    n = np.linalg.norm(vec, axis=1, keepdims=True)
    vec = vec / n
    big = np.argmax(np.abs(vec), axis=1)[:, None, :]
    ph = np.take_along_axis(vec, big, axis=1)
    return vec * (np.abs(ph) / ph)


def _q_array(q):
    return real_array("q", np.atleast_1d(q), ndim=1,
                      allowed="(finite real wavenumbers)")


def spectrum(star, p=None, q=None, *, anisotropy=None, tilt=None):
    """Eigenvalues ``kappa(q)`` of the linearised Fourier-mode system.

    Parameters
    ----------
    star : Star or str or float
        The star (anything :class:`dfcn.Star` accepts).
    p : float, optional
        ``P1`` of the unsheared fixed point (see :func:`dfcn.fixed_point`).
    q : array_like
        Real wavenumbers, any sign (1-D or scalar).
    anisotropy, tilt : float, optional
        A general fixed point ``P_n = exp(A cos(theta_n - alpha))`` instead
        of ``p``.

    Returns
    -------
    ndarray, shape (len(q), k), complex
        The ``k`` roots of ``det(J - i q S - kappa C) = 0`` (Eq. linearh;
        ``k = 4`` horizontal star, 6 otherwise), each row sorted by real part,
        ties by imaginary part.  ``kappa(-q) = conj(kappa(q))``.

    Notes
    -----
    Every root has relative error below 1e-11 (typically 1e-15) for ``q``
    from 1e-8 to 1e3 and ``p`` from ``1 + 1e-6`` to 1e3, any orientation
    (tested against mpmath); the real part ``-D q^2`` of the slow pair keeps
    its relative accuracy as ``q -> 0`` (see the module Notes).  At ``q = 0``
    two roots (four at ``p = 1``) are exactly 0.
    """
    if q is None:
        raise ValueError("q (array of real wavenumbers) is required")
    fp = _resolve(star, p, anisotropy, tilt)
    q = _q_array(q)
    return _sort_rows(_roots(fp, q))


def decaying_modes(fp, q):
    """The ``m = len(top)`` decaying modes of Eq. linearh at wavenumbers ``q``.

    Parameters
    ----------
    fp : FixedPoint
        The fixed point (any orientation, any point of the fixed set).
    q : array_like
        Nonzero real wavenumbers (1-D or scalar).

    Returns
    -------
    DecayingModes
        ``kappa`` (nq, m) sorted by real part (ties by imaginary part) and
        the full six-component eigenvectors (nq, 6, m).

    Raises
    ------
    ValueError
        If some ``q`` is 0 (two neutral modes: force balance) or the number
        of roots with negative real part is not ``m`` (the semi-infinite
        problem with data on the ``m`` entering directions would then be
        ill-posed).  For every fixed point of the model this count is ``m``
        at every ``q != 0``, also for ``p <= 1``.
    """
    fp = _check_fp(fp)
    q = _q_array(q)
    if np.any(q == 0):
        raise ValueError("q must be nonzero: at q = 0 two modes are neutral "
                         "(kappa = 0, force balance), so no mode set decays")
    m = len(fp.star.top)
    w, vec = _roots(fp, q, need_vectors=True)
    neg = w.real < 0
    count = neg.sum(axis=1)
    if np.any(count != m):
        i = int(np.flatnonzero(count != m)[0])
        raise ValueError(
            f"expected {m} decaying modes (one per top-entering direction) "
            f"but found {int(count[i])} at q = {q[i]!r}: the semi-infinite "
            "problem is not well posed there")
    # Keep the decaying roots, sorted by (Re, Im).
    key_re = np.where(neg, w.real, np.inf)
    order = np.lexsort((w.imag, key_re), axis=-1)[:, :m]
    kappa = np.take_along_axis(w, order, axis=1)
    vectors = np.take_along_axis(vec, order[:, None, :], axis=2)
    return DecayingModes(q=q, kappa=kappa, vectors=vectors)


def low_q(star, p=None, *, anisotropy=None, tilt=None):
    """Exact low-q coefficients ``kappa ~ i c q - D q^2`` (Eq. kab).

    Parameters
    ----------
    star : Star or str or float
    p : float, optional
        ``P1`` of the unsheared fixed point; ``p != 1``.
    anisotropy, tilt : float, optional
        A general fixed point instead (``anisotropy > 0``).

    Returns
    -------
    LowQ
        Unpacks as ``(D, c)``; the branch values ``D_plus, c_plus, D_minus,
        c_minus`` and the complex second-order coefficients ``mu`` as
        attributes.  Horizontal star: ``D = 4 / (sqrt(3) (p^2 - p^-2))``,
        ``c = 1/sqrt(3)`` (Eq. hab); vertical: Eq. vab.  ``D < 0`` for
        ``p < 1`` (growing slow pair).

    Raises
    ------
    ValueError
        At the isotropic point ``p = 1`` (``anisotropy = 0``): there ``D`` is
        infinite and the slow roots are ``kappa = -|q| + O(q^2)`` (linear
        dispersion down to ``q = 0``); the form of Eq. kab does not exist.

    Notes
    -----
    Second-order perturbation theory of the deflated problem (module
    Notes): ``i c_j`` are the roots of the 2 x 2 pencil ``(-i W S U, W C U)``
    on the null space of ``J``, ``mu_j = -l_j Y r_j / (l_j W C U r_j)`` with
    ``Y = (-i W S F - i c_j W C F) (E J F)^-1 (-i E S U - i c_j E C U)``.
    No fitting is involved.
    """
    fp = _resolve(star, p, anisotropy, tilt)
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
