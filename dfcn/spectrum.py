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

Accurate path (``_roots``; used by ``decaying_modes``, and by ``spectrum``
for the rows the fast path does not trust).  The roots are computed by a
batched ``numpy.linalg.eig`` of ``M(q)``
(of a real similar matrix when the fixed point is mirror symmetric, which
also makes conjugate pairs exact).  Roots that plain eig cannot resolve to
full relative accuracy (absolute error ``~ eps ||M||`` against a small modulus
or real part: the slow pair, the ``O(q)``/``O(p - 1)`` cluster near the
isotropic point), for ``q`` below the fast scale ``sigma_min(E J F)``, are
polished by Aberth-Ehrlich iteration on ``f`` with the structured
logarithmic derivative; the accurate roots are held and deflate the others.
(``decaying_modes(..., polish=False)`` polishes only the rows whose plain
roots fail a Bauer-Fike bound, see there.)
The slow pair is seeded with the low-q series ``i c_j q + mu_j q^2`` where
that is accurate.  All of it is batched over ``q`` (no Python loop over
wavenumbers).

Fast path (``spectrum``). With ``s = i q``, ``f = sum_ab A_ab s^a kappa^b`` is
a real polynomial of total degree 6 whose coefficients depend only on the fixed
point. They are computed once (cached) from the block form: ``det(L) det(R) f =
det B(s, kappa)`` with ``B = L (J - s S - kappa C) R`` linear in ``(s,
kappa)``, expanded over its 720 permutation terms (row by row, the partial
products that share a set of used columns summed before the next row: 192
polynomial products, ``_det_terms``), so that every coefficient is
a plain sum of products of the blocks: the force balance zeros (no terms of
degree 0 and 1) are exact and the ``O((p - 1)^2)`` quadratic part keeps full
relative accuracy (its pencil gives ``c`` of Eq. hab / Eq. vab to 1e-12 at ``p
= 1 + 1e-6``); the sums of the moduli of the terms are kept as a rounding
scale. For mirror symmetric points the odd powers of ``s`` vanish, the monic
``kappa`` coefficients are real, conjugate pairs stay exact through Newton, and
in every case the parity of ``s`` keeps the real part ``-D q^2`` of the slow
pair at full relative accuracy as ``q -> 0``. The sorted ``|q|`` are solved in
levels: anchors (every 256th point, or every 2^a-th where the grid is coarse,
so that an anchor interval spans at most half of ``max(q, 1)``; all points
for up to 128 wavenumbers) by the companion matrices and Newton; each
finer level (stride / 16 at most) is seeded by the cubic Hermite interpolant of the
roots and slopes (``kappa' = -f_q / f_kappa``) of the two coarser points
around it, their rows matched by nearest prediction (where that is
ambiguous, a first-order Taylor step from the nearer one), and polished by
Newton, vectorised Horner on ``(k, n)`` blocks of 8192 roots (so that the
temporaries stay in cache; complex divisions as ``p conj(d) / |d|^2``). The
Hermite seeds are good to 1e-16 .. 1e-10 (median, per block of the
benchmark's grids) on the finest level, so that one Newton step usually
(86% of the columns) both polishes and proves them: a step whose relative
correction ``r^(1/2)`` is below ``(eps / (4 k (k - 1)))^(1/2)`` (1.4e-9 for
``k = 6``) leaves an error below 1/8 of the root's rounding bound ``b``
(Newton leaves ``C r``, ``C = |kappa f''/(2 f')| <= k (k - 1) b / (2 eps)``
since ``|f''| <= k (k - 1) sum_j |e_j| |kappa|^(j - 2)``; tested against
mpmath at the threshold itself). Short batches of
quartics (the horizontal star, up to 1500 wavenumbers) skip the levels:
Ferrari's formulas seed Newton directly, the slow pair from the low-q series
where that is more accurate. A row is trusted only if Newton converged (that
one-step test, or the quadratic estimate ``r_n^(3/2) / r_(n-1)`` of the
remaining error below eps, or a residual within 8 times the rounding bound of
its evaluation), the product of its roots is ``(-1)^k e_0`` (no root found twice) and the
rounding bound ``eps sum_j |terms_j| |kappa|^j / (|kappa| |f_kappa|)`` of every
root is below 3e-13 (a first-order bound: the largest true errors seen
are 1.3 times it; at 1e-12 the fast path would be 1.3e-12 off mpmath for
the vertical star at ``p = 12 .. 15``, ``q ~ 0.1 .. 0.3``, 5% faster); the
others (collisions of two real roots, near-double roots, close pairs of
large roots, where the polynomial is worse conditioned than ``M``) go to the
accurate path (all of them in one call at the end, after a retry by the
companion matrices; a failed point is not used as a seed), as do ``q = 0``
and ``|q| > 1e15``; if more than half of the anchors fail, all rows do. Of
1e4 wavenumbers (``q`` in ``[0.01, 10]`` or ``[1e-8, 1e3]``) fewer than 0.6%
fall back for ``p <= 30`` (horizontal) and ``p <= 3`` (vertical); the
horizontal star at ``p >~ 100`` (nearly degenerate pairs of fast roots,
relative separation ``~ 1/P``) and the vertical one at ``p >~ 10`` mostly,
or entirely, fall back, and then cost what the accurate path costs.

Accuracy (tests, against 40-digit mpmath): relative error of every root
below 1e-11 for ``p`` in ``[1 + 1e-6, 1e3]``, ``q`` in ``[1e-8, 1e3]``, all
orientations and general fixed points; the real part ``-D q^2`` of the slow
pair keeps ~1e-11 relative accuracy down to ``q = 1e-10`` (plain eig loses
its sign there for ``p >~ 1e3``).  The worst case,
``p = 1 + 1e-6`` at ``q ~ 1e-3`` (a near-double root), is ~2e-12, the
inherent conditioning: changing ``p`` by one ulp moves those roots by 6e-13.
Closer to the isotropic point the four small roots form a near-quadruple
cluster (within ``~1e-10 q`` of ``+-q`` at ``p = 1 + 1e-9``): there they come
out to ~1e-6 relative (``p - 1 = 1e-9``; ~2e-7 at ``1e-8``, 4e-11 at
``1e-7``), where Aberth's iteration stalls; plain eig is ~1e-2 off.
For ``|q| >> 1`` the roots grow like ``q`` and those that stay ``O(1)``
carry an absolute error ``~ eps q`` (relative 5e-7 at ``q = 1e10`` and
2e-5 at ``1e12`` for a tilted vertical point): the accuracy above is for
``|q| <= 1e3``, and ``decaying_modes`` refuses ``|q| > 1e15``.
The fast path agrees with the accurate path to 1e-12 (typically 1e-14) on
dense grids (``p`` from 0.5 to 1e3, rotated star, tilted fixed point);
near the isotropic point they differ by up to 1.3e-12 (horizontal star,
``p = 1.001``, ``q ~ 0.17``) and there the fast path is the one within
1e-14 of mpmath: plain eig of ``M`` is 1.3e-12 off.

Speed: the accurate path costs 1 - 2 times a batched LAPACK ``eigvals``,
about the same as a Python loop of ``eigvals`` (which at ``q = 1e-8`` is
wrong in the 8th digit of the slow pair and in the sign of its real part
for ``p >~ 1e3``).  The fast path costs about 0.4 - 0.9 microseconds per
wavenumber: for the benchmark's 1e4 wavenumbers (horizontal ``p = 3``,
vertical ``p = 2``) it is 21 - 23 times faster than the loop, for 1e5
36 - 39 times, for 100 about 3 times (``benchmarks/out/report.md``).  Of
that time about 40% is the one Newton step per root on the finest level,
which now only verifies (and rounds off) the Hermite seeds and is the floor
of this scheme; the polynomial's coefficients at every ``q``, the seeds, the
checks of :func:`_trusted`, the anchors and the fallbacks take 5 - 10% each,
mostly NumPy's per-call overhead on blocks of 8192 roots and its allocation
of their temporaries.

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

import itertools
import math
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
    J: np.ndarray        # the Jacobian itself (6x6)


#: ln(max P / min P) allowed for the linearisation.  Beyond a density ratio
#: of 1e16 double precision no longer resolves the slow branch of the
#: horizontal star (its D ~ p^-2 is lost: relative error ~ eps p), so the
#: linear theory refuses such fixed points instead of returning noise.
MAX_LOG_DENSITY_RATIO = float(np.log(1e16))


def check_conditioning(fp):
    """Raise ``ValueError`` if ``fp`` is too anisotropic for the linear theory.

    The spectrum, ``low_q``, the decaying modes and the response accept fixed
    points with ``max P / min P <= 1e16``: ``0.5e-8 <= p <= 1e8`` for the
    horizontal star, ``1e-4 <= p <= 1e4`` for the vertical one.
    """
    if np.ptp(fp.log_P) > MAX_LOG_DENSITY_RATIO * (1 + 1e-12):
        raise ValueError(
            f"p = {fp.p!r} is too anisotropic for the linear theory "
            f"(anisotropy A = {fp.anisotropy!r}): the density ratio max P / "
            "min P must stay <= 1e16 (1e-8 <= p <= 1e8 for the horizontal "
            "star, 1e-4 <= p <= 1e4 for the vertical one, "
            f"A <= {MAX_LOG_DENSITY_RATIO / 2:.4g})")
    return fp


def _check_fp(fp):
    if not isinstance(fp, FixedPoint):
        raise ValueError("fp must be a FixedPoint (see dfcn.fixed_point); "
                         f"got {type(fp).__name__}")
    return check_conditioning(fp)


def _resolve(star, p, anisotropy, tilt):
    star = as_star(star)
    if p is None and anisotropy is None:
        raise ValueError("give p (> 0) or anisotropy (>= 0, with optional "
                         "tilt)")
    return check_conditioning(
        fixed_point(star, p, anisotropy=anisotropy, tilt=tilt))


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


# --------------------------------------------------------------------------
# Fast path: the characteristic polynomial, continuation in q, Newton
# --------------------------------------------------------------------------

_IPOW = 1j ** np.arange(7)
_LEVEL0 = 256        # stride of the anchors (companion-matrix eig)
_LEVEL_RATIO = 16    # stride ratio of successive continuation levels
_ANCHOR_ALL = 128    # up to this many q, every point is an anchor
_SPAN = 0.5          # widest anchor interval, relative to max(q, 1)
_COND_MAX = 3e-13    # largest accepted rounding bound (relative) of a root
_BLOCK = 8192        # roots per block of the continuation (cache-sized)
_DIRECT_MAX = 1500   # up to this many q, quartics (k = 4) are solved directly
_OMEGA = complex(-0.5, 0.5 * 3 ** 0.5)   # cube root of unity
_Q_FAST = 1e15       # larger |q| go to the accurate path (q^6 range)
# decaying_modes: the |q| it accepts; from how many q sextics use the
# polynomial; where its vectors come from the block form (|q| below this
# fraction of the fast scale, or a root closer than _VEC_GAP (1 + |q|) to
# another: the accurate path); the relative inverse-iteration shift.
_MODES_Q = (1e-20, 1e15)
_LEAN_POLY_MIN = 512
_VEC_CLUSTER = 1e-3
_VEC_GAP = 1e-4
_SHIFT = 1.0 + 2.0 ** -44 * np.exp(0.628j)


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


def _horner(e, z, p=None, d=None):
    """``g(z)``, ``g'(z)`` of ``g = z^k + sum_j e_j z^j``; z (k, n).

    ``p`` and ``d`` are optional output buffers.
    """
    k = e.shape[0]
    p = np.add(z, e[k - 1], out=p)
    if k == 1:
        if d is None:
            return p, np.ones_like(z)
        d.fill(1.0)
        return p, d
    d = np.add(z, p, out=d)          # first step of d = d z + p, d = 1
    p *= z
    p += e[k - 2]
    for j in range(k - 3, -1, -1):
        d *= z
        d += p
        p *= z
        p += e[j]
    return p, d


def _workspace(k, n):
    """Buffers for :func:`_newton` (flat: see :func:`_views`)."""
    return tuple(np.empty(k * n, dtype=t) for t in (complex,) * 3
                 + (float,) * 5)


def _views(buffers, k, n):
    """Contiguous ``(k, n)`` views of the first ``k n`` elements of flat
    buffers (slices ``[:, :n]`` of 2-D ones would be strided, and NumPy's
    loops over strided 2-D operands are 10 - 20% slower)."""
    return tuple(b[:k * n].reshape(k, n) for b in buffers)


def _abs2(x, out, tmp):
    """``|x|^2`` into ``out`` (real arithmetic; ``tmp`` a real buffer)."""
    np.multiply(x.real, x.real, out=out)
    np.multiply(x.imag, x.imag, out=tmp)
    out += tmp
    return out


def _divide(p, d, out, d2, tmp):
    """``out = p / d`` as ``p conj(d) / |d|^2`` and ``d2 = |d|^2``.

    ``|d|^2`` is needed anyway (the rounding bound of :func:`_trusted`):
    with it, this costs what ``np.divide`` (Smith's algorithm) and a
    separate ``|d|^2`` cost together, and is within a few ulps of it for the
    moduli that occur here (``|d|^2`` stays far from overflow for ``|q| <= _Q_FAST``;
    non-finite results only flag a column as not converged).
    """
    _abs2(d, d2, tmp)
    np.conjugate(d, out=out)
    out *= p
    np.reciprocal(d2, out=tmp)
    out *= tmp
    return out


def _newton(e, z, *, blind=2, extra=3, work=None):
    """Newton iteration on all ``k`` roots of every column of ``z``.

    A root has converged once its squared relative correction
    ``r = |w / z|^2`` is below ``eps / (4 k (k - 1))``, or once the
    quadratic-convergence estimate ``r_n^(3/2) / r_(n-1)`` of its remaining
    error is below ``eps``; a column stops when all its roots have.  (The
    first test: Newton leaves a relative error ``C r``, ``C = |z g''/(2
    g')|``, to leading order in ``C r^(1/2)``, and ``|g''| <= k (k - 1) sum_j
    |e_j| |z|^(j-2)`` gives ``C <= k (k - 1) b / (2 eps)``, with ``b`` the
    root's rounding bound of :func:`_trusted` (its ``habs_j >= |e_j|``):
    what is left is below ``b / 8``; at an exact root the terms cancel and
    it is ``b / 16``, as measured.  The leading order holds while ``b`` is
    small: for the accepted ``b <= _COND_MAX``, ``C r^(1/2) < 1e-4``.)  The
    first ``blind`` steps are taken by every column (no bookkeeping), at
    most ``extra`` more by the others (a column still moving then is close
    to a multiple root, for the accurate path).  ``work``: optional flat
    buffers (three complex, five real, ``>= k n`` elements, from
    :func:`_workspace`).  Returns an
    :class:`_Iterate`: the roots (``z`` is overwritten), ``|g'|^2`` at the
    iterates before the last step, a flag per column, the last squared
    relative correction of every root and ``|z|^2``; when every column
    finishes at the same step, ``d2``, ``r`` and ``z2`` ARE the ``work``
    buffers (no copies): the next call with the same ``work`` overwrites
    them.
    """
    n = z.shape[1]
    ok = np.zeros(n, dtype=bool)
    # |g'|^2, |z|^2 and r of the result: the work buffers themselves when
    # every column finishes at once (the usual case), else copies.
    d2 = z2 = rlast = None
    eps2 = _EPS * _EPS
    k = z.shape[0]
    r_small = _EPS / (4.0 * max(k * (k - 1), 1))
    ids, za, ea = np.arange(n), z, e
    conv = np.zeros(z.shape, dtype=bool)
    if work is None:
        work = _workspace(*z.shape)
    p, d, w, r, prev, tmp, dd, den = _views(work, k, n)
    have_prev = False
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for it in range(blind + extra):
            _horner(ea, za, p, d)
            _divide(p, d, w, dd, tmp)
            za -= w
            if it < blind - 2:
                continue
            r, prev = prev, r
            have_prev = it > blind - 2 and it > 0
            # r = |w / z|^2 (z the new iterate)
            _abs2(w, r, tmp)
            r /= _abs2(za, den, tmp)
            if it < blind - 1:
                continue
            conv |= r <= r_small
            if have_prev:
                np.multiply(r, r, out=tmp)
                tmp *= r
                prev *= prev
                prev *= eps2
                conv |= (r <= 1e-14) & (tmp <= prev)
            done = conv.all(axis=0)
            if not done.any():
                continue
            # Store every active column (the unfinished ones are
            # overwritten when they finish; NaN ones never do).
            keep = ~done
            if za is z and not keep.any():
                d2, z2, rlast = dd, den, r
                ok[:] = True
                break
            if d2 is None:
                d2, z2 = np.zeros(z.shape), np.zeros(z.shape)
                rlast = np.full(z.shape, np.inf)
            if za is z:
                d2[:] = dd
                z2[:] = den
                rlast[:] = r
            else:
                z[:, ids] = za
                d2[:, ids] = dd
                z2[:, ids] = den
                rlast[:, ids] = r
            ok[ids[done]] = True
            if not keep.any():
                break
            if keep.sum() < 0.5 * keep.size:
                ids, za, ea, r, conv = (ids[keep], za[:, keep], ea[:, keep],
                                        r[:, keep], conv[:, keep])
                m = ids.size
                p, d, w = _views(work[:3], k, m)
                prev, tmp, dd, den = _views(work[4:], k, m)
        else:
            # Columns still moving: their last iterate, |g'|^2 and
            # correction (for the rounding-level test of _trusted).
            if d2 is None:
                d2, z2, rlast = dd, den, r
            else:
                if za is not z:
                    z[:, ids] = za
                d2[:, ids] = dd
                z2[:, ids] = den
                rlast[:, ids] = r
    return _Iterate(z, d2, ok, rlast, z2)


class _Iterate(NamedTuple):
    """Result of :func:`_newton` (arrays (k, n) but ``ok``)."""

    z: np.ndarray           # the roots
    d2: np.ndarray          # |g'|^2 at the iterate before the last step
    ok: np.ndarray          # (n,) converged columns
    r: np.ndarray           # last squared relative corrections
    z2: np.ndarray          # |z|^2 of the roots


def _trusted(e, habs, it):
    """Columns whose roots are the full set (Vieta's product), and
    of those, the ones whose rounding bound ``b = eps sum_j habs_j |z|^j /
    (|z| |g'(z)|)`` (``habs_j >= |e_j|`` the sums of the moduli of the terms
    of ``e_j``, from :func:`_monic`) is below ``_COND_MAX`` for every root;
    and the converged
    columns: Newton's own flag, or, from ``r`` (the last squared relative
    corrections), every correction within ``8 b``: Newton has reached the
    rounding level of the evaluation (seeds already accurate to rounding,
    whose corrections are noise and cannot shrink quadratically).  ``it``:
    the :class:`_Iterate` of :func:`_newton`."""
    z, d2, r = it.z, it.d2, it.r
    k = z.shape[0]
    # (Non-finite iterates of columns that diverged just fail the tests.)
    with np.errstate(over="ignore", invalid="ignore"):
        az = np.sqrt(it.z2)
        prod = z[0].copy()
        for j in range(1, k):
            prod *= z[j]
        prod -= (-1) ** k * e[0]
        e0 = e[0]
        good = (prod.real * prod.real + prod.imag * prod.imag
                <= 1e-20 * (e0.real * e0.real + e0.imag * e0.imag))
        h = habs[k] * az
        for j in range(k - 1, 0, -1):
            h += habs[j]
            h *= az
        h += habs[0]
        h *= _EPS
        h *= h                                   # (eps sum |e_j| |z|^j)^2
        den = it.z2 * d2
        cond_ok = (h <= (_COND_MAX * _COND_MAX) * den).all(axis=0)
        conv = it.ok.copy()
        bad = np.flatnonzero(~conv)
        if bad.size:
            conv[bad] = (r[:, bad] * den[:, bad] <= 64.0 * h[:, bad]).all(axis=0)
    return good, good & cond_ok, conv


def _root_slope(e, de, z):
    """``d kappa / d q = -g_q / g_kappa`` at the roots ``z`` (k, n)."""
    k = z.shape[0]
    _, d = _horner(e, z)
    gq = de[k - 1] + np.zeros_like(z)
    for j in range(k - 2, -1, -1):
        gq *= z
        gq += de[j]
    return -gq / d


def _anchors(e, habs):
    """Roots (k, m) from the companion matrices of ``g``, Newton-polished,
    and the columns that pass the checks of :func:`_trusted`."""
    k, m = e.shape
    comp = np.zeros((m, k, k), dtype=complex)
    comp[:, 0, :] = -e[::-1].T
    comp[:, np.arange(1, k), np.arange(k - 1)] = 1.0
    if np.all(e.imag == 0):
        # Real coefficients (mirror-symmetric fixed point): exact
        # conjugate pairs and exactly real roots, kept by Newton.
        z = np.linalg.eigvals(comp.real).T.astype(complex)
    else:
        z = np.linalg.eigvals(comp).T
    return _polished(e, habs, z, blind=0, extra=8)


def _polished(e, habs, z, *, blind, extra, work=None):
    """:func:`_newton` from ``z``, then the checks of :func:`_trusted`: the
    roots, the columns usable as seeds (converged, no root found twice) and
    those accepted (also within ``_COND_MAX``)."""
    it = _newton(e, z, blind=blind, extra=extra, work=work)
    good, trusted, ok = _trusted(e, habs, it)
    return it.z, ok & good, ok & trusted


def _hermite(za, ma, zb, mb, h):
    """Cubic Hermite coefficients ``(c0, c1, c2, c3)`` (4, k, m) of the roots
    on parent intervals of widths ``h`` (m), in ``t = (q - q_a) / h``, from
    the roots ``za, zb`` and slopes ``ma, mb`` (k, m) at both ends; and a
    flag per interval: the rows of ``zb`` could be matched to those of
    ``za`` (each ``za + ma h`` has one ``zb`` root 4 times nearer than any
    other, and no two share it).
    """
    k = za.shape[0]
    pred = za + ma * h
    # Nearest and second-nearest zb of each prediction (a loop over the k
    # candidates: NumPy's reductions over short axes are slow).
    best = np.full(za.shape, np.inf)
    second = np.full(za.shape, np.inf)
    col = np.zeros(za.shape, dtype=np.intp)
    diff = np.empty_like(pred)
    d2, tmp = np.empty(za.shape), np.empty(za.shape)
    for j in range(k):
        np.subtract(pred, zb[j], out=diff)
        _abs2(diff, d2, tmp)
        col = np.where(d2 < best, j, col)
        np.minimum(second, np.maximum(best, d2, out=tmp), out=second)
        np.minimum(best, d2, out=best)
    valid = (16.0 * best <= second).all(axis=0)
    # ... and no zb taken twice.
    valid &= np.bitwise_or.reduce(np.left_shift(1, col), axis=0) == (1 << k) - 1
    zb = np.take_along_axis(zb, col, axis=0)
    mb = np.take_along_axis(mb, col, axis=0) * h
    ma = ma * h
    dz = zb - za
    coef = np.empty((4,) + za.shape, dtype=complex)
    coef[0] = za
    coef[1] = ma
    coef[2] = 3.0 * dz - 2.0 * ma - mb
    coef[3] = ma + mb - 2.0 * dz
    return coef, valid


def _strides(qs):
    """Strides of the continuation levels for the sorted ``qs > 0``.

    Up to ``_ANCHOR_ALL`` points all are anchors.  Otherwise the anchors'
    stride is the largest power of two up to ``_LEVEL0`` (and
    ``n / 16``) whose intervals are narrow on the scale of the roots,
    ``q_(i+s) - q_i <= _SPAN max(q_i, 1)`` (they grow like ``q`` above
    ``q ~ 1`` and vary on an O(1) scale below); the finer levels divide it
    by at most ``_LEVEL_RATIO`` each, the finest level by the most.
    """
    n = qs.size
    if n <= _ANCHOR_ALL:
        return [1]                  # all anchors (cheaper than few, far)
    s = 1 << max(0, int(math.log2(max(1, min(_LEVEL0, n // 16)))))
    while s > 1:
        lo = qs[:-1:s]
        hi = qs[np.minimum(np.arange(s, n - 1 + s, s), n - 1)]
        if np.all(hi - lo <= _SPAN * np.maximum(lo, 1.0)):
            break
        s //= 2
    a = s.bit_length() - 1                       # s = 2^a
    levels = -(-a // (_LEVEL_RATIO.bit_length() - 1))   # ratios <= 16
    return [1 << (a - (a * i) // levels) for i in range(levels + 1)] \
        if levels else [1]


def _continuation(fp, A, Aabs, qs):
    """Roots (k, n) at ``qs[perm]`` (``qs > 0`` sorted) by levels of
    continuation; returns them and ``perm`` (scattered once by the caller).

    Level 0 (every ``stride``-th point and the last; the strides from
    :func:`_strides`) comes from :func:`_anchors`; each finer level is seeded by the cubic
    Hermite interpolant (:func:`_hermite`) between its two neighbours on
    the coarser levels, or where their roots cannot be matched (or one of
    them failed) by ``kappa + kappa' dq`` from the nearer usable one, and
    polished by :func:`_newton`, in blocks of whole parent intervals of
    about ``_BLOCK`` roots so that the temporaries stay in cache.  A column
    that fails is tried once more by the Taylor step (from the nearer
    neighbour after a Hermite seed, else from the other one).  Points that
    still fail :func:`_trusted` are recomputed at the end, by the companion
    matrices and then the accurate path :func:`_roots`, all in one call
    each.  The points are stored level after level, so that every level is
    a contiguous slice.
    """
    k = A.shape[1] - 1
    n = qs.size
    strides = _strides(qs)
    lev = np.full(n, len(strides) - 1)
    for lv in range(len(strides) - 1, -1, -1):
        lev[::strides[lv]] = lv
    lev[n - 1] = 0
    perm = np.argsort(lev, kind="stable")      # level-major -> sorted
    where = np.empty(n, dtype=int)
    where[perm] = np.arange(n)                 # sorted -> level-major
    off = np.searchsorted(lev[perm], np.arange(len(strides) + 1))
    ql = qs[perm]
    z = np.empty((k, n), dtype=complex)
    dk = np.empty((k, n), dtype=complex)
    usable = np.empty(n, dtype=bool)
    accept = np.empty(n, dtype=bool)
    sl = slice(0, off[1])
    e, habs = _monic(A, Aabs, ql[sl])
    z[:, sl], usable[sl], accept[sl] = _anchors(e, habs)
    if np.count_nonzero(~accept[sl]) > 0.5 * off[1]:
        # The polynomial is worse conditioned than M almost everywhere
        # (close pairs of large roots, p >~ 1e2): use the accurate path.
        return _roots(fp, qs).T, np.arange(n)
    cols = max(64, _BLOCK // k)
    work = _workspace(k, min(cols, int(np.max(np.diff(off)))))
    anchored = np.zeros(n, dtype=bool)          # came from _anchors
    anchored[sl] = True

    def taylor(dst, src):
        """First-order Taylor seeds at the points ``dst`` from ``src``."""
        with np.errstate(all="ignore"):     # (non-finite: Newton fails it)
            return z[:, src] + dk[:, src] * (ql[dst] - ql[src])

    for lv in range(1, len(strides)):
        par_sl = slice(0, off[lv])
        e, de = _monic(A, Aabs, ql[par_sl], derivative=True)
        with np.errstate(all="ignore"):      # failed parents are not used
            dk[:, par_sl] = _root_slope(e, de, z[:, par_sl])
        ps = strides[lv - 1]
        # Parent intervals [j ps, min((j + 1) ps, n - 1)] (sorted indices).
        ends = np.arange(0, n, ps)
        ends = where[ends if ends[-1] == n - 1 else np.r_[ends, n - 1]]
        with np.errstate(all="ignore"):      # failed parents are not used
            coef, valid = _hermite(z[:, ends[:-1]], dk[:, ends[:-1]],
                                   z[:, ends[1:]], dk[:, ends[1:]],
                                   ql[ends[1:]] - ql[ends[:-1]])
        valid &= usable[ends[:-1]] & usable[ends[1:]]
        flat = coef.reshape(-1, coef.shape[2])
        per = ps // strides[lv] - 1             # children of a full interval
        step = per * max(1, cols // per)        # blocks of whole intervals
        for start in range(off[lv], off[lv + 1], step):
            sl = slice(start, min(start + step, off[lv + 1]))
            e, habs = _monic(A, Aabs, ql[sl])
            i = perm[sl]                                 # sorted indices
            j = i // ps                                  # parent interval
            lo, hi = ends[j], ends[j + 1]
            near_lo = ql[sl] - ql[lo] <= ql[hi] - ql[sl]
            first = (near_lo & usable[lo]) | ~usable[hi]
            par = np.where(first, lo, hi)
            alt = np.where(first, hi, lo)
            # Cubic Hermite seeds between the two parents (error ~ dq^4);
            # first-order Taylor from the nearer one where the parents'
            # roots could not be matched.
            herm = valid[j]
            # (t = 0 between equal parents: repeated wavenumbers)
            width = ql[hi] - ql[lo]
            t = np.divide(ql[sl] - ql[lo], width, out=np.zeros(width.shape),
                          where=width > 0)
            m = j.size // per
            if j.size == m * per and j[-1] - j[0] + 1 == m:
                # Whole intervals j[0] ... j[-1]: broadcast their
                # coefficients over their children, no gather.
                c = coef[:, :, j[0]:j[0] + m, None]
                t = t.reshape(m, per)
            else:
                c = flat.take(j, axis=1).reshape(coef.shape[:2] + j.shape)
            with np.errstate(all="ignore"):  # (non-finite: Newton fails it)
                seed = c[3] * t
                seed += c[2]
                seed *= t
                seed += c[1]
                seed *= t
                seed += c[0]
                seed = seed.reshape(k, -1)
            tay = np.flatnonzero(~herm)
            if tay.size:
                seed[:, tay] = taylor(tay + start, par[tay])
            z[:, sl], usable[sl], accept[sl] = _polished(
                e, habs, seed, blind=1, extra=4, work=work)
            # Second try: first-order Taylor from the nearer neighbour after
            # a Hermite seed, else from the other one (e.g. seeds on the
            # wrong side of a collision of two real roots).
            src = np.where(herm, par, alt)
            retry = np.flatnonzero(~usable[sl] & usable[src])
            if retry.size:
                r = retry + start
                z[:, r], usable[r], accept[r] = _polished(
                    e[:, retry], habs[:, retry], taylor(r, src[retry]),
                    blind=1, extra=4, work=work)
    redo = np.flatnonzero(~accept & ~anchored)
    if redo.size:
        # Companion matrices first (near a collision of two roots the
        # continuation's seeds may converge too slowly); what still fails
        # takes the accurate path.
        e, habs = _monic(A, Aabs, ql[redo])
        z[:, redo], _, accept[redo] = _anchors(e, habs)
    redo = np.flatnonzero(~accept)
    if redo.size:
        z[:, redo] = _roots(fp, ql[redo]).T
    return z, perm


def _sqrt_aligned(x, ref):
    """``sqrt(x)`` with the sign making ``Re(conj(ref) sqrt(x)) >= 0``, so
    that ``ref + sqrt(x)`` does not cancel."""
    r = np.sqrt(x)
    return np.where((ref.real * r.real + ref.imag * r.imag) < 0, -r, r)


def _quartic(e):
    """Roots (4, n) of ``z^4 + e_3 z^3 + e_2 z^2 + e_1 z + e_0`` (columns).

    Ferrari's method: with ``z = y - e_3/4`` the depressed quartic
    ``y^4 + a y^2 + b y + c`` is ``(y^2 + m)^2 - (s y - b/(2 s))^2`` for
    ``s^2 = 2 m - a`` and ``m`` a root of the resolvent cubic
    ``8 m^3 - 4 a m^2 - 8 c m + 4 a c - b^2`` (Cardano; the root with the
    largest ``|s|``), and each quadratic is solved without cancellation.
    Only starting values: :func:`_newton` polishes them and
    :func:`_trusted` checks the result (near multiple roots the formulas
    lose accuracy; non-finite values there just fail the checks).
    """
    e3, e2, e1, e0 = e[3], e[2], e[1], e[0]
    sh = 0.25 * e3
    sh2 = sh * sh
    a = e2 - 6.0 * sh2
    b = e1 - 2.0 * e2 * sh + 8.0 * sh2 * sh
    c = e0 - e1 * sh + e2 * sh2 - 3.0 * sh2 * sh2
    # Resolvent, monic: m^3 + A2 m^2 + A1 m + A0; m = t - A2 / 3.
    A2, A1, A0 = -0.5 * a, -c, 0.5 * a * c - 0.125 * b * b
    P = A1 - A2 * A2 / 3.0
    Q = (2.0 / 27.0) * A2 * A2 * A2 - A2 * A1 / 3.0 + A0
    hq = 0.5 * Q
    u = np.power(-hq - _sqrt_aligned(hq * hq + P * P * P / 27.0, hq),
                 1.0 / 3.0)
    small = u == 0
    u = np.where(small, 1.0, u)
    v = np.where(small, 0.0, -P / (3.0 * u))
    u = np.where(small, 0.0, u)
    best_s, best = None, None
    for w in (1.0, _OMEGA, _OMEGA.conjugate()):
        m = u * w + v / w - A2 / 3.0
        s2 = 2.0 * m - a
        s_abs = np.abs(s2)
        if best is None:
            best_s, best_m, best = s2, m, s_abs
        else:
            take = s_abs > best
            best_s = np.where(take, s2, best_s)
            best_m = np.where(take, m, best_m)
            best = np.maximum(best, s_abs)
    sq = np.sqrt(best_s)
    t = b / (2.0 * sq)
    z = np.empty((4,) + e3.shape, dtype=complex)
    for i, sgn in enumerate((1.0, -1.0)):
        # y^2 - sgn s y + (m + sgn t) = 0
        B = -sgn * sq
        C = best_m + sgn * t
        y1 = -0.5 * (B + _sqrt_aligned(B * B - 4.0 * C, B))
        y2 = C / y1
        z[2 * i] = y1 - sh
        z[2 * i + 1] = y2 - sh
    return z


def _roots_direct(fp, df, A, Aabs, q):
    """All 4 roots (4, n) at ``q > 0`` from :func:`_quartic`, Newton-polished
    (no continuation: cheaper for short batches); rows that fail
    :func:`_trusted` take the accurate path :func:`_roots`."""
    e, habs = _monic(A, Aabs, q)
    with np.errstate(all="ignore"):
        z = _quartic(e)
    # The slow pair ~ i c q is below the formulas' rounding for small q:
    # seed it with the low-q series where that is accurate.
    if df.lam0 is not None and (q.min() * np.abs(df.mu).max()
                                < 1e-3 * np.abs(df.lam0).min()):
        z = _seed_slow(df, q, z.T,
                       np.zeros((q.size, 4), dtype=bool))[0].T.copy()
    z, _, accept = _polished(e, habs, z, blind=2, extra=4)
    redo = np.flatnonzero(~accept)
    if redo.size:
        z[:, redo] = _roots(fp, q[redo]).T
    if df.symmetric:
        # Real coefficients: exact conjugate pairs (the formulas' complex
        # arithmetic leaves them a few ulps apart).
        z = _symmetrise_pairs(z.T).T
    return z


def _roots_fast(fp, q, key=None):
    """All ``k`` roots for real ``q`` (rows, unsorted) by continuation.

    The ``|q|`` are sorted; anchors (every ``_LEVEL0``-th, at least 16 of
    them) come from the companion matrices of the characteristic
    polynomial, Newton-polished; each finer level (stride / 16) is seeded by
    Hermite interpolation between its coarser neighbours (see
    :func:`_continuation`) and polished by Newton on the polynomial.  Rows that do
    not converge, whose roots fail Vieta's product (a root found twice), or
    whose rounding bound exceeds ``_COND_MAX`` (close pairs of large roots,
    near-double roots) are recomputed by the accurate path :func:`_roots`;
    so are ``q = 0`` and ``|q| > 1e15``.
    """
    key = _cache_key(fp) if key is None else key
    A, Aabs = _bivariate_cached(*key)
    k = A.shape[1] - 1
    qa = np.abs(q)
    out = np.empty((q.size, k), dtype=complex)
    direct = (qa == 0) | (qa > _Q_FAST)
    if np.any(direct):
        out[direct] = _roots(fp, qa[direct])
    pos = np.flatnonzero(~direct)
    if pos.size and k == 4 and pos.size <= _DIRECT_MAX:
        out[pos] = _roots_direct(fp, _deflation_cached(*key), A, Aabs,
                                 qa[pos]).T
    elif pos.size:
        order = pos[np.argsort(qa[pos], kind="stable")]
        z, perm = _continuation(fp, A, Aabs, qa[order])
        out[order[perm]] = z.T
    neg = q < 0
    if np.any(neg):
        out[neg] = np.conj(out[neg])
    return out


def _q_array(q):
    q = real_array("q", np.atleast_1d(q), ndim=1,
                   allowed="(finite real wavenumbers, |q| <= 1e100)")
    if np.any(np.abs(q) > 1e100):
        raise ValueError("q must satisfy |q| <= 1e100 (the eigenvalues grow "
                         f"like q); got max |q| = {np.abs(q).max()!r}")
    return q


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
    two roots (four at ``p = 1``) are exactly 0.  Many wavenumbers are
    solved by continuation in ``q`` on the characteristic polynomial, with
    every row checked and the untrusted ones recomputed by batched eig and
    structured Aberth polishing (module Notes, "Fast path").
    """
    if q is None:
        raise ValueError("q (array of real wavenumbers) is required")
    fp = _resolve(star, p, anisotropy, tilt)
    q = _q_array(q)
    return _sort_rows(_roots_fast(fp, q))


def decaying_modes(fp, q, *, polish=True):
    """The ``m = len(top)`` decaying modes of Eq. linearh at wavenumbers ``q``.

    Parameters
    ----------
    fp : FixedPoint
        The fixed point (any orientation, any point of the fixed set).
    q : array_like
        Real wavenumbers, 1e-20 <= |q| <= 1e15 (1-D or scalar).
    polish : bool, default True
        ``True``: the accurate path (module Notes): batched eig of ``M(q)``,
        every root not resolved to full relative accuracy polished by
        structured Aberth iteration, eigenvectors from eig (polished rows:
        from the block form).  ``False``: a lean path, enough wherever an
        absolute error ``~ eps ||M||`` in ``kappa`` is
        (:func:`dfcn.response` at ``rtol >= 1e-8``: the field carries a
        relative error ``~ z |d kappa|``).  For the horizontal star (a
        quartic), and for 512 or more wavenumbers, the roots come from the
        characteristic polynomial exactly as :func:`spectrum` finds them (to
        full relative accuracy; rows it does not trust take the accurate
        path), the eigenvectors from the block form far below the fast
        scale of ``J`` and otherwise from one step of inverse iteration on
        the pencil ``J - i q S - kappa C`` (accurate to ``~ eps ||J|| /
        gap``, as from a plain eigensolver).  Short batches of sextics use
        plain batched eig of ``M(q)`` where its Bauer-Fike bound
        guarantees an absolute error below ``1e3 * 16 eps ||M(q)||_F`` and
        resolves the sign of every real part, the accurate path elsewhere.
        Either way the count of decaying modes is exact.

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
    aq = np.abs(q)
    if np.any(aq < _MODES_Q[0]) or np.any(aq > _MODES_Q[1]):
        raise ValueError(
            f"q must satisfy {_MODES_Q[0]:g} <= |q| <= {_MODES_Q[1]:g} for "
            "the decaying modes (beyond, the real parts that decide which "
            "modes decay are below the rounding of the roots); got |q| in "
            f"[{aq.min():g}, {aq.max():g}]")
    m = len(fp.star.top)
    k = int(np.count_nonzero(fp.star.vz))
    if polish or not (k == 4 or q.size >= _LEAN_POLY_MIN):
        # (Short batches of sextics: batched eig is cheaper than the
        # polynomial's continuation.)
        w, vec = _roots(fp, q, need_vectors=True, polish=bool(polish))
        kappa, order = _decaying(w, q, m)
        vectors = np.take_along_axis(vec, order[:, None, :], axis=2)
        return DecayingModes(q=q, kappa=kappa, vectors=vectors)
    key = _cache_key(fp)
    w = _roots_fast(fp, q, key)
    kappa, _ = _decaying(w, q, m)
    # Distance of each decaying root to the nearest other root: rows with
    # near-double roots (the isotropic cluster) take the accurate path.
    dist = np.abs(w[:, :, None] - kappa[:, None, :])
    gap = np.partition(dist, 1, axis=1)[:, 1, :]
    close = (gap < _VEC_GAP * (1.0 + np.abs(q))[:, None]).any(axis=1)
    vectors = np.empty(kappa.shape[:1] + (6, m), dtype=complex)
    if close.any():
        wc, vc = _roots(fp, q[close], need_vectors=True, polish=True)
        kappa[close], order = _decaying(wc, q[close], m)
        vectors[close] = np.take_along_axis(vc, order[:, None, :], axis=2)
    far = ~close
    if far.any():
        vectors[far] = _null_vectors(_deflation_cached(*key), fp, q[far],
                                     kappa[far])
    return DecayingModes(q=q, kappa=kappa, vectors=vectors)


def _decaying(w, q, m):
    """The ``m`` roots with negative real part of each row, sorted by
    (Re, Im), and their column indices; ``ValueError`` if a row has not
    exactly ``m``."""
    neg = w.real < 0
    count = neg.sum(axis=1)
    if np.any(count != m):
        i = int(np.flatnonzero(count != m)[0])
        raise ValueError(
            f"expected {m} decaying modes (one per top-entering direction) "
            f"but found {int(count[i])} at q = {q[i]!r}: the semi-infinite "
            "problem is not well posed there")
    key_re = np.where(neg, w.real, np.inf)
    order = np.lexsort((w.imag, key_re), axis=-1)[:, :m]
    return np.take_along_axis(w, order, axis=1), order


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
    return _low_q(_resolve(star, p, anisotropy, tilt))


def _low_q(fp):
    """:func:`low_q` of a checked fixed point."""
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
