"""The 3D icosahedral star: tetrahedral splitting and fusion (Sec. 5.3).

The 20 directions to the faces of an icosahedron, ordered by decreasing
``s_z`` (``s_z = 1, sqrt5/3 (3), 1/3 (6), -1/3 (6), -sqrt5/3 (3), -1``), the
ten tetrahedra they contain, the 3D Boltzmann equation (every splitting and
fusion event on a tetrahedron, weight 1/2; scattering neglected), its fixed
set ``P_n = exp(f_n)`` with ``f`` odd and additive over every tetrahedron
(six-dimensional: the paper's line ``beta = 2`` is one member), the Poisson
ratios on the three-fold symmetric lines, and the linearised spectrum.

The derivation of the equation, the fixed set and its six conservation
laws, and where the paper's Poisson ratios double-count the
``s_z = sqrt5/3`` chains (``nu1`` runs from 1, not 2/3, to 0; ``nu2`` from
16/49, not 16/69) are in ``docs/icosa.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from itertools import combinations

import numpy as np
from scipy.special import exprel

from ._checks import InputTypeError, flag, real_array, real_scalar
from .fixed import PoissonRatios

__all__ = ["IcosaStar", "icosa_star", "icosa_boltzmann",
           "icosa_boltzmann_jacobian", "icosa_stress", "IcosaFixedPoint",
           "icosa_fixed_point", "icosa_poisson_ratios", "IcosaSpectrum",
           "icosa_spectrum", "IcosaLowQ", "icosa_low_q"]

_N = 20


@dataclass(frozen=True)
class IcosaStar:
    """The 20 directions of the icosahedral star and its ten tetrahedra.

    Attributes
    ----------
    vectors : ndarray, shape (20, 3)
        Unit vectors ``(x, y, z)``, ``z`` downward, ordered by decreasing
        ``s_z``.
    sz : ndarray, shape (20,)
        Vertical components (exact values ``+-1``, ``+-sqrt5/3``, ``+-1/3``).
    inverse : ndarray of int, shape (20,)
        ``vectors[inverse[n]] == -vectors[n]``.
    tetrahedra : ndarray of int, shape (10, 4)
        Index quadruples of the regular tetrahedra (sorted).
    top, bottom : tuple of int
        Directions entering at the top (``s_z > 0``) and the bottom.
    charges : ndarray, shape (20, 6)
        Orthonormal basis of ``W`` (odd functions summing to zero over every
        tetrahedron): columns 0-2 are ``n_x, n_y, n_z`` scaled to unit norm
        (force balance), columns 3-5 span the complement.  Every column is
        conserved, ``charges.T @ R(P) = 0``, and ``exp(charges @ c)`` is a
        fixed point for every ``c``.
    """

    vectors: np.ndarray = field(repr=False)
    sz: np.ndarray = field(repr=False)
    inverse: np.ndarray = field(repr=False)
    tetrahedra: np.ndarray = field(repr=False)
    top: tuple = field(repr=False)
    bottom: tuple = field(repr=False)
    charges: np.ndarray = field(repr=False)
    # Index tables for the Boltzmann equation (see _tables).
    _split: np.ndarray = field(repr=False)
    _fgain: np.ndarray = field(repr=False)
    _floss: np.ndarray = field(repr=False)


def _dodecahedron():
    phi = (1 + np.sqrt(5.0)) / 2
    v = [(a, b, c) for a in (1, -1) for b in (1, -1) for c in (1, -1)]
    for a in (1, -1):
        for b in (1, -1):
            base = (0.0, a / phi, b * phi)
            for r in range(3):
                v.append(base[-r:] + base[:-r] if r else base)
    return np.array(v, dtype=float) / np.sqrt(3.0)


def _snap(x):
    """Replace values within 1e-14 of 0, +-1/3, +-sqrt5/3, +-1 by them."""
    exact = np.array([0.0, 1 / 3, np.sqrt(5.0) / 3, 1.0])
    a = np.abs(x)
    k = np.argmin(np.abs(a[..., None] - exact), axis=-1)
    close = np.abs(a - exact[k]) < 1e-14
    return np.where(close, np.sign(x) * exact[k], x)


@lru_cache(maxsize=1)
def icosa_star():
    """The icosahedral star in the paper's orientation (Sec. 5.3).

    Returns
    -------
    IcosaStar
        Immutable; the same object on every call.

    Examples
    --------
    >>> st = icosa_star()
    >>> st.sz[:4].round(4)                       # s_z = 1, then the three sqrt5/3
    array([1.    , 0.7454, 0.7454, 0.7454])
    """
    v = _dodecahedron()
    ez = np.ones(3) / np.sqrt(3.0)
    sz = v @ ez
    # Azimuth: put the first s_z = sqrt5/3 vector in the x-z plane, x > 0.
    w = v[np.argmin(np.abs(sz - np.sqrt(5.0) / 3))]
    ex = w - (w @ ez) * ez
    ex /= np.linalg.norm(ex)
    ey = np.cross(ez, ex)
    R = np.stack([ex, ey, ez])
    vec = _snap(v @ R.T)
    az = np.arctan2(vec[:, 1], vec[:, 0])
    order = np.lexsort((np.round(az, 12), -np.round(vec[:, 2], 12)))
    vec = vec[order]
    dots = vec @ vec.T
    inverse = np.argmin(np.abs(dots + 1.0), axis=1)
    tets = [q for q in combinations(range(_N), 4)
            if all(abs(dots[i, j] + 1 / 3) < 1e-9 for i, j in combinations(q, 2))]
    tets = np.array(tets, dtype=int)
    split, fgain, floss = _tables(tets, inverse)
    charges = _charges(vec, tets, inverse)
    for arr in (vec, inverse, tets, split, fgain, floss, charges):
        arr.flags.writeable = False
    sz = vec[:, 2].copy()
    sz.flags.writeable = False
    return IcosaStar(vectors=vec, sz=sz, inverse=inverse, tetrahedra=tets,
                     top=tuple(int(i) for i in np.flatnonzero(sz > 0)),
                     bottom=tuple(int(i) for i in np.flatnonzero(sz < 0)),
                     charges=charges, _split=split, _fgain=fgain, _floss=floss)


def _charges(vec, tets, inverse):
    """Orthonormal basis of W, the linear functions first."""
    reps = [n for n in range(_N) if n < inverse[n]]
    odd = np.zeros((_N, len(reps)))
    odd[reps, np.arange(len(reps))] = 1.0
    odd[inverse[reps], np.arange(len(reps))] = -1.0
    incidence = np.zeros((len(tets), _N))
    incidence[np.repeat(np.arange(len(tets)), 4), tets.ravel()] = 1.0
    # Null space of the tetrahedral sums restricted to odd functions.
    _, sv, vt = np.linalg.svd(incidence @ odd)
    rank = int(np.sum(sv > 1e-10 * sv[0]))
    W = odd @ vt[rank:].T
    lin = vec / np.linalg.norm(vec, axis=0)
    rest = W - lin @ (lin.T @ W)
    u, sv, _ = np.linalg.svd(rest, full_matrices=False)
    comp = u[:, sv > 1e-10]
    if comp.shape[1] != 3:  # pragma: no cover - geometry
        raise RuntimeError("icosahedral star: expected a 6-dimensional W")
    return np.concatenate([lin, comp], axis=1)


def _tables(tets, inverse):
    """Index tables of the three kinds of terms.

    ``split[n]``: the six parents ``-d`` (``d`` in a tetrahedron with
    ``n``); ``fgain[n]``: the two triples ``T \\ {-n}``; ``floss[n]``: the two
    triples ``T \\ {n}`` (the possible co-fusing partners).
    """
    split = np.zeros((_N, 6), dtype=int)
    fgain = np.zeros((_N, 2, 3), dtype=int)
    floss = np.zeros((_N, 2, 3), dtype=int)
    for n in range(_N):
        own = [t for t in tets if n in t]
        opp = [t for t in tets if inverse[n] in t]
        if len(own) != 2 or len(opp) != 2:  # pragma: no cover - geometry
            raise RuntimeError("icosahedral star: every vector must lie in "
                               "exactly two tetrahedra")
        others = [[int(i) for i in t if i != n] for t in own]
        floss[n] = others
        split[n] = inverse[np.concatenate(others)]
        fgain[n] = [[int(i) for i in t if i != inverse[n]] for t in opp]
    return split, fgain, floss


def _check_P(P):
    P = real_array("P", P, allowed="(real chain densities, the direction "
                   "axis of length 20 first)")
    if P.shape[:1] != (_N,):
        raise ValueError(f"P must have the direction axis (length 20) first; "
                         f"got shape {P.shape}")
    return P


def icosa_boltzmann(P, *, fusion=True):
    """Right-hand side ``R_n`` of the icosahedral Boltzmann equation.

    Parameters
    ----------
    P : array_like, shape (20, ...)
        Chain densities, direction axis first (order of
        :func:`icosa_star`).
    fusion : bool, keyword-only
        Include the cubic fusion terms (``False``: the linear theory).

    Returns
    -------
    ndarray, shape (20, ...)
        ``R_n`` with ``n . grad P_n = R_n`` (see the module docstring).
        ``sum_n n R_n = 0`` identically.

    Examples
    --------
    >>> fp = icosa_fixed_point(2.0)
    >>> bool(np.abs(icosa_boltzmann(fp.P)).max() < 1e-12)   # a fixed point
    True
    """
    fusion = flag("fusion", fusion)
    P = _check_P(P)
    st = icosa_star()
    R = 0.5 * P[st._split].sum(axis=1) - P
    if fusion:
        g = P[st._fgain]                      # (20, 2, 3, ...)
        R = R + 0.5 * (g[:, :, 0] * g[:, :, 1] * g[:, :, 2]).sum(axis=1)
        a, b, c = (P[st._floss[:, :, k]] for k in range(3))
        R = R - 0.5 * P * (a * b + a * c + b * c).sum(axis=1)
    return R


def icosa_boltzmann_jacobian(P, *, fusion=True):
    """Jacobian ``dR_n/dP_m`` of :func:`icosa_boltzmann`, shape (20, 20, ...).

    Examples
    --------
    >>> icosa_boltzmann_jacobian(icosa_fixed_point(2.0).P).shape
    (20, 20)
    """
    fusion = flag("fusion", fusion)
    P = _check_P(P)
    st = icosa_star()
    J = np.zeros((_N, _N) + P.shape[1:])
    n = np.arange(_N)
    J[n, n] = -1.0
    np.add.at(J, (np.repeat(n, 6), st._split.ravel()), 0.5)
    if fusion:
        g = P[st._fgain]                      # (20, 2, 3, ...)
        for k in range(3):
            others = [i for i in range(3) if i != k]
            val = 0.5 * g[:, :, others[0]] * g[:, :, others[1]]   # (20, 2, ...)
            np.add.at(J, (np.repeat(n, 2), st._fgain[:, :, k].ravel()),
                      val.reshape((-1,) + P.shape[1:]))
        a, b, c = (P[st._floss[:, :, k]] for k in range(3))
        J[n, n] -= 0.5 * (a * b + a * c + b * c).sum(axis=1)
        for k, (x, y) in enumerate(((b, c), (a, c), (a, b))):
            val = -0.5 * P[:, None] * (x + y)                     # (20, 2, ...)
            np.add.at(J, (np.repeat(n, 2), st._floss[:, :, k].ravel()),
                      val.reshape((-1,) + P.shape[1:]))
    return J


def icosa_stress(P):
    """Stress tensor ``sigma_ab = sum_n n_a n_b P_n`` (Eq. stresstensor, f = 1).

    Parameters
    ----------
    P : array_like, shape (20, ...)

    Returns
    -------
    ndarray, shape (3, 3, ...)
        Components in the order ``(x, y, z)``.

    Examples
    --------
    >>> icosa_stress(icosa_fixed_point(2.0).P).round(3)[2, 2]   # sigma_zz
    np.float64(17.997)
    """
    P = _check_P(P)
    v = icosa_star().vectors
    return np.tensordot(v[:, :, None] * v[:, None, :], P, axes=(0, 0))


# --------------------------------------------------------------------------
# Fixed points and Poisson ratios
# --------------------------------------------------------------------------

_SQRT5 = np.sqrt(5.0)


@dataclass(frozen=True)
class IcosaFixedPoint:
    """A uniform fixed point ``P_n = exp(f_n)``, ``f`` in ``W``.

    Attributes
    ----------
    P : ndarray, shape (20,)
    log_P : ndarray, shape (20,)
        ``f``, odd and additive over the tetrahedra.
    p : float
        ``P_0^(1/3)`` (the paper's parameter; ``P_0`` is the ``s_z = 1``
        chain).
    stress : ndarray, shape (3, 3)
    """

    P: np.ndarray = field(repr=False)
    log_P: np.ndarray = field(repr=False)
    p: float
    stress: np.ndarray = field(repr=False)

    @property
    def residual(self):
        """``icosa_boltzmann(P)`` (zero up to rounding)."""
        return icosa_boltzmann(self.P)


def _line_exponents(beta):
    """Exponents ``e_n`` of ``P_n = p^{e_n}`` on the symmetric line ``beta``."""
    sz = icosa_star().sz
    e = 3.0 * sz
    mid = np.abs(np.abs(sz) - _SQRT5 / 3) < 1e-12
    e[mid] = np.sign(sz[mid]) * beta
    return e


def icosa_fixed_point(p=None, *, beta=_SQRT5, u=None, log_P=None):
    """A uniform fixed point of the icosahedral equation.

    Parameters
    ----------
    p : float, optional
        ``p > 0`` on the three-fold symmetric fixed line ``beta``:
        ``P = p^3, p^beta, p`` for ``s_z = 1, sqrt5/3, 1/3`` and
        ``P_{-n} = 1/P_n``.
    beta : float, keyword-only
        Exponent of the ``s_z = sqrt5/3`` chains (any real value gives a
        fixed line); ``sqrt5`` (default) is the log-linear line
        ``u = (0, 0, 3 ln p)``, ``2`` the paper's line.
    u : array_like, shape (3,), optional
        Log-linear member ``P_n = exp(u . n)``.
    log_P : array_like, shape (20,), optional
        Any ``f`` in ``W`` (see :attr:`IcosaStar.charges`);
        ``ValueError`` if it is not odd and additive.

    Give exactly one of ``p``, ``u`` and ``log_P``.

    Returns
    -------
    IcosaFixedPoint

    Examples
    --------
    >>> fp = icosa_fixed_point(2.0)
    >>> fp.P[:4].round(4)                        # p^3 for s_z = 1, p^beta next
    array([8.    , 4.7111, 4.7111, 4.7111])
    """
    given = [x is not None for x in (p, u, log_P)]
    if sum(given) != 1:
        raise ValueError("give exactly one of p (> 0), u (a 3-vector) or "
                         "log_P (20 values in the fixed set)")
    st = icosa_star()
    if p is not None:
        p = real_scalar("p", p, low=0.0, low_open=True,
                        allowed="> 0 (P = p^3 for the s_z = 1 chain)")
        beta = real_scalar("beta", beta)
        f = np.log(p) * _line_exponents(beta)
    elif u is not None:
        u = real_array("u", u, ndim=1)
        if u.shape != (3,):
            raise ValueError(f"u must be a 3-vector; got shape {u.shape}")
        f = st.vectors @ u
    else:
        f = real_array("log_P", log_P, ndim=1)
        if f.shape != (_N,):
            raise ValueError(f"log_P must hold 20 values; got shape {f.shape}")
        Wb = st.charges
        off = f - Wb @ (Wb.T @ f)
        if np.max(np.abs(off)) > 1e-9 * (1.0 + np.max(np.abs(f))):
            raise ValueError("log_P must lie in the fixed set W (odd, summing "
                             "to zero over every tetrahedron); its distance "
                             f"from W is {np.max(np.abs(off)):.3g}")
    if np.max(np.abs(f)) > 700.0:
        given = ("p and beta" if p is not None else
                 "u" if u is not None else "log_P")
        raise ValueError(f"{given} must keep the fixed point's densities "
                         "within e^-700 .. e^700 (|log P| <= 700); got "
                         f"max |log P| = {np.max(np.abs(f)):g}")
    P = np.exp(f)
    for arr in (P, f):
        arr.flags.writeable = False
    return IcosaFixedPoint(P=P, log_P=f, p=float(np.exp(f[0] / 3.0)),
                           stress=icosa_stress(P))


def icosa_poisson_ratios(p, *, beta=_SQRT5):
    """The two Poisson ratios on the symmetric fixed line ``beta`` (Sec. 5.3).

    Parameters
    ----------
    p : float
        ``p > 0`` (see :func:`icosa_fixed_point`).
    beta : float, keyword-only
        The line: ``sqrt5`` (log-linear, default) or ``2`` (the paper's).

    Returns
    -------
    PoissonRatios
        Unpacks as ``nu1, nu2``: ``nu1 = sigma_xx / sigma_zz`` and
        ``nu2 = d sigma_xx / d sigma_zz`` along the line (``sigma_yy = sigma_xx``).  Closed forms in the module
        docstring; at ``p = 1``: ``nu1 = 1`` and ``nu2 = (16 + 4 beta^2) /
        (58 + 10 beta^2)`` (1/3 for ``beta = sqrt5``, 16/49 for ``beta =
        2``), not the paper's 2/3 and 16/69.

    Notes
    -----
    ``dP_n / d ln p = e_n P_n``; contracted with the even weights ``n_x^2``,
    ``n_z^2`` the odd part ``e_n`` alone sums to zero, so ``e_n P_n / ln p``
    may be replaced by ``e_n^2 exprel(e_n ln p)``, finite at ``p = 1``.

    Examples
    --------
    >>> nu1, nu2 = icosa_poisson_ratios(2.0, beta=2.0)        # the paper's line
    >>> round(nu1, 6), round(nu2, 6)
    (0.562963, 0.242424)
    """
    fp = icosa_fixed_point(p, beta=beta)
    e = _line_exponents(real_scalar("beta", beta))
    v = icosa_star().vectors
    s = fp.stress
    nu1 = float(s[0, 0] / s[2, 2])
    t = e * e * exprel(e * np.log(fp.p))
    nu2 = float(np.dot(v[:, 0] ** 2, t) / np.dot(v[:, 2] ** 2, t))
    return PoissonRatios(nu1=nu1, nu2=nu2, fixed_point=fp)


# --------------------------------------------------------------------------
# Linearised Fourier operator (in-plane wavevector)
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class IcosaSpectrum:
    """Spectrum of the linearised icosahedral equation for ``q`` in the plane.

    Perturbations ``Q_n(z) exp(i q (x cos a + y sin a))`` of a fixed point
    obey ``s_z dQ/dz = (J - i q (n . e_a)) Q``, i.e. ``dQ/dz = M(q) Q`` with
    ``M = M0 + q M1``, ``M0 = diag(1/s_z) J``, ``M1 = -i diag(n . e_a / s_z)``
    (no direction is horizontal, so nothing is eliminated, unlike the
    horizontal 6-fold star).

    Attributes
    ----------
    q : ndarray, shape (nq,)
    azimuth : float
        Direction ``a`` of the wavevector in the ``x-y`` plane.
    M : ndarray, shape (nq, 20, 20), complex
        The operators ``M0 + q M1`` (a property, formed on access).
    kappa : ndarray, shape (nq, 20), complex
        Eigenvalues, sorted by real part.
    n_decaying : ndarray of int, shape (nq,)
        Number of eigenvalues with ``Re kappa < -1e-12 max |kappa|``.
    M0, M1 : ndarray, shape (20, 20), complex
        ``diag(1/s_z) J`` and ``-i diag(n . e_a / s_z)``.
    """

    q: np.ndarray
    azimuth: float
    kappa: np.ndarray = field(repr=False)
    n_decaying: np.ndarray
    M0: np.ndarray = field(repr=False)
    M1: np.ndarray = field(repr=False)

    @property
    def M(self):
        """``M0 + q M1`` (nq, 20, 20), formed on access."""
        return self.M0[None] + self.q[:, None, None] * self.M1[None]


#: Wavenumbers per batched eigensolve of icosa_spectrum (memory bounded).
_ICOSA_CHUNK = 4096
#: Largest |q| of icosa_spectrum: beyond, the O(1) real parts of the
#: eigenvalues (which decide n_decaying) are below the rounding of ~eps q.
_ICOSA_Q_MAX = 1e10


def _operators(fp, azimuth):
    if not isinstance(fp, IcosaFixedPoint):
        raise InputTypeError("fp must be an IcosaFixedPoint (see "
                             f"icosa_fixed_point); got {type(fp).__name__}")
    azimuth = real_scalar("azimuth", azimuth)
    st = icosa_star()
    J = icosa_boltzmann_jacobian(fp.P)
    e = st.vectors @ np.array([np.cos(azimuth), np.sin(azimuth), 0.0])
    return azimuth, J / st.sz[:, None], -1j * np.diag(e / st.sz)


def icosa_spectrum(fp, q, *, azimuth=0.0):
    """Linearised operator ``M(q)`` at a fixed point and its eigenvalues.

    Parameters
    ----------
    fp : IcosaFixedPoint
    q : array_like
        Real wavenumbers, ``|q| <= 1e10`` (scalar or 1-D; any number of
        them, solved in blocks of 4096).
    azimuth : float, keyword-only
        Direction of the wavevector in the horizontal plane (radians from
        ``+x``).

    Returns
    -------
    IcosaSpectrum

    Notes
    -----
    At ``q = 0`` the Jacobian has the six-dimensional kernel ``P_n w_n``
    (``w`` in ``W``: tangents of the fixed set) and the six left null vectors
    ``w`` (the conservation laws), so at least six eigenvalues of ``M(0)``
    vanish; at every fixed point tested the other 14 are real.  Generically
    the zero eigenvalue is semisimple and six branches grow linearly in
    ``q`` (:func:`icosa_low_q`); at ``p = 1`` it is a 12-fold defective
    eigenvalue.  For ``q != 0`` ten eigenvalues have ``Re kappa < 0`` at
    every fixed point tested, as many as there are directions entering at
    the top.

    Examples
    --------
    >>> sp = icosa_spectrum(icosa_fixed_point(2.0), [0.0, 1.0])
    >>> sp.kappa.shape, sp.n_decaying.tolist()
    ((2, 20), [4, 10])
    """
    azimuth, M0, M1 = _operators(fp, azimuth)
    q = real_array("q", q, allowed="(finite real wavenumbers, |q| <= 1e10)")
    q = q.reshape(1) if q.ndim == 0 else q
    if q.ndim != 1:
        raise ValueError("q must be a scalar or a 1-d array of real "
                         f"wavenumbers; got shape {q.shape}")
    if np.any(np.abs(q) > _ICOSA_Q_MAX):
        raise ValueError("q must satisfy |q| <= 1e10 (beyond, the real parts "
                         "that decide which modes decay are below the "
                         "rounding of the eigenvalues); got max |q| = "
                         f"{float(np.abs(q).max())!r}")
    kappa = np.empty((q.size, M0.shape[0]), dtype=complex)
    for i in range(0, q.size, _ICOSA_CHUNK):
        qc = q[i:i + _ICOSA_CHUNK]
        kappa[i:i + qc.size] = np.linalg.eigvals(
            M0[None] + qc[:, None, None] * M1[None])
    kappa = np.take_along_axis(kappa, np.argsort(kappa.real, axis=1), axis=1)
    tol = 1e-12 * np.max(np.abs(kappa), axis=1, keepdims=True)
    return IcosaSpectrum(q=q, azimuth=azimuth, kappa=kappa,
                         n_decaying=np.sum(kappa.real < -tol, axis=1),
                         M0=M0, M1=M1)


@dataclass(frozen=True, eq=False)
class IcosaLowQ:
    """Low-q form ``kappa_k(q) = c_k q + d_k q^2 + O(q^3)`` of six branches.

    Unpacks as the pair ``c, d = icosa_low_q(fp)``.

    Attributes
    ----------
    c : ndarray, shape (6,), complex
        Sorted by imaginary part; purely imaginary away from the isotropic
        point (propagation at slopes ``Im c``).
    d : ndarray, shape (6,), complex
        ``-Re d`` is the broadening ``D`` of each branch.
    """

    c: np.ndarray
    d: np.ndarray

    def __iter__(self):
        return iter((self.c, self.d))

    def __len__(self):
        return 2

    def __getitem__(self, index):
        return (self.c, self.d)[index]


def icosa_low_q(fp, *, azimuth=0.0):
    """Low-q expansion of the six branches of :func:`icosa_spectrum` through 0.

    Parameters
    ----------
    fp : IcosaFixedPoint
        A fixed point where ``Y X`` below is invertible.  It is singular (the
        zero eigenvalue is defective and the branches are not analytic in
        ``q``) at the isotropic point ``p = 1`` (12-fold zero eigenvalue) and
        on special lines such as ``beta = 0``.
    azimuth : float, keyword-only

    Returns
    -------
    IcosaLowQ

    Raises
    ------
    ValueError
        Where ``Y X`` is (numerically) singular.

    Notes
    -----
    Degenerate perturbation theory on the kernel.  With ``X = P w`` (right
    kernel), ``Y = (s_z w)^T`` (left kernel), the spectral projector
    ``Pi = X (Y X)^-1 Y`` and the group inverse ``G = (M0 + Pi)^-1 - Pi``:
    ``c`` are the eigenvalues of ``B1 = (Y X)^-1 Y M1 X`` and, for each
    (cluster of) eigenvalue(s), ``d`` those of ``B2 = -(Y X)^-1 Y M1 G M1 X``
    projected on its eigenvectors.

    Examples
    --------
    >>> c, d = icosa_low_q(icosa_fixed_point(2.0))   # six slow branches
    >>> np.shape(c), np.shape(d)
    ((6,), (6,))
    """
    _, M0, M1 = _operators(fp, azimuth)
    st = icosa_star()
    W = st.charges
    X = fp.P[:, None] * W
    Y = (st.sz[:, None] * W).T
    YX = Y @ X
    sv = np.linalg.svd(YX, compute_uv=False)
    if sv[-1] < 1e-8 * np.linalg.norm(Y) * np.linalg.norm(X):
        raise ValueError("fp must be a fixed point where the zero eigenvalue "
                         "of M(0) is semisimple; at this one it is defective "
                         "or numerically too close to it (cond(Y X) = "
                         f"{sv[0] / sv[-1]:.3g}): the isotropic point p = 1 "
                         "(and p within ~1e-8 of it), lines such as beta = 0, "
                         "and very anisotropic points where two slow branches "
                         "coalesce (p >~ 5e3 on the default line); kappa(q) "
                         "has no usable expansion c q + d q^2 there")
    Pi = X @ np.linalg.solve(YX, Y)
    G = np.linalg.inv(M0 + Pi) - Pi
    B1 = np.linalg.solve(YX, Y @ M1 @ X)
    B2 = -np.linalg.solve(YX, Y @ M1 @ G @ M1 @ X)
    c, a = np.linalg.eig(B1)
    if np.linalg.cond(a) > 1e8:  # pragma: no cover - not met on the fixed set
        raise ValueError("the first-order operator is not diagonalisable at "
                         "this fixed point; no expansion c q + d q^2")
    b = np.linalg.inv(a)
    order = np.lexsort((c.real, c.imag))
    c, a, b = c[order], a[:, order], b[order]
    d = np.empty(6, dtype=complex)
    scale = max(1.0, np.max(np.abs(c)))
    i = 0
    while i < 6:
        j = i + 1
        while j < 6 and abs(c[j] - c[i]) < 1e-8 * scale:
            j += 1
        block = b[i:j] @ B2 @ a[:, i:j]
        d[i:j] = np.linalg.eigvals(block) if j - i > 1 else block[0, 0]
        i = j
    return IcosaLowQ(c=c, d=d)
