"""The linear theory of the n-fold star (appendix; Eqs. nfold, matrixm, fgeneral).

With fusion neglected, the force densities ``F_j`` on the directions
``theta_j = 2 pi j / n`` (``theta = 0`` is ``+z``, downward) of a slab under a
horizontally uniform load obey (Eq. nfold without ``d_x``)

    c_j dF_j/dz = -F_j + sum_k w_k (F_{j-k} + F_{j+k}) / (2 cos(k theta)),

``c_j = cos(j theta)``, indices modulo ``n``.  The paper's case is a single
splitting angle ``theta = 2 pi / n`` (``k = 1``, ``w_1 = 1``); several
splitting multiples ``k`` with equal weights ``w_k`` (used in the last
subsection of the appendix) are allowed too.  ``n`` must not be a multiple of
4 (no horizontal direction, all ``c_j != 0``).

In matrix form ``dF/dz = M F`` with ``M = diag(1/c_j) A`` and ``A`` the
symmetric circulant ``-1 + (shift terms)``.

The paper's Eq. matrixm and its generalised eigenvector are checked
against Eq. nfold here (two slips of the paper are corrected: the
sign of the diagonal of M and the constant b of E1), and the critical
depths are tabulated: see ``docs/nfold.md``.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq

from ._checks import _short, real_array, real_scalar

__all__ = ["NFoldStar", "nfold_star", "NFoldSymmetricBlock",
           "nfold_symmetric_block",
           "NFoldModes", "nfold_modes", "NFoldSlab", "nfold_slab",
           "nfold_critical_depth", "nfold_negativity_depth",
           "NFoldUnstableMode", "nfold_most_unstable_mode"]


# --------------------------------------------------------------------------
# The star and the matrix M (Eq. matrixm)
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class NFoldStar:
    """The n-fold star and its linear slab operator (Eq. matrixm).

    Attributes
    ----------
    n : int
        Number of directions.
    splittings : tuple of int
        Splitting multiples ``k``: a chain splits symmetrically into the
        directions ``j +- k`` (angle ``k 2 pi / n``), each ``k`` equally
        likely.  ``(1,)`` is the paper's model.
    theta, c, s : ndarray, shape (n,)
        ``theta_j = 2 pi j / n``, ``c_j = cos theta_j``, ``s_j = sin theta_j``
        (exact zeros where they vanish).
    A : ndarray, shape (n, n)
        Right-hand side of Eq. nfold: ``-F_j + sum_k w_k (F_{j-k} +
        F_{j+k}) / (2 cos(k theta))`` is ``(A F)_j``; ``A`` is a symmetric
        circulant.
    M : ndarray, shape (n, n)
        ``M = diag(1/c_j) A`` of Eq. matrixm, with diagonal ``-1/c_j``.
    C2, X2 : ndarray, shape (n,)
        The left null vectors ``c_j^2`` and ``c_j s_j`` (Eqs. c2m, s2m):
        ``sigma_zz = C2 . F`` and ``sigma_xz = X2 . F``.
    top, bottom : tuple of int
        Directions entering at the top (``c_j > 0``, downward) and at the
        bottom (``c_j < 0``).
    physical : bool
        Whether every splitting angle is below 90 degrees (false only for
        ``n = 3``), so that the children's intensities are positive.
    """

    n: int
    splittings: tuple
    theta: np.ndarray = field(repr=False)
    c: np.ndarray = field(repr=False)
    s: np.ndarray = field(repr=False)
    A: np.ndarray = field(repr=False)
    M: np.ndarray = field(repr=False)
    C2: np.ndarray = field(repr=False)
    X2: np.ndarray = field(repr=False)
    top: tuple = field(repr=False)
    bottom: tuple = field(repr=False)
    physical: bool = True

    def stress(self, F):
        """``(sigma_zz, sigma_xx, sigma_xz)`` of force densities ``F`` (axis 0).

        Eq. stresstensor for the discrete star: ``sum_j (c_j^2, s_j^2,
        c_j s_j) F_j``.
        """
        F = np.asarray(F, dtype=float)
        w = np.stack([self.C2, self.s ** 2, self.X2])
        return tuple(np.tensordot(w, F, axes=(1, 0)))


def _check_n(n):
    if isinstance(n, (bool, np.bool_)) or not isinstance(n, numbers.Integral):
        raise ValueError(f"n must be an integer >= 3 that is not a multiple "
                         f"of 4; got {n!r}")
    n = int(n)
    if n < 3 or n % 4 == 0:
        raise ValueError(f"n must be an integer >= 3 that is not a multiple "
                         f"of 4 (no horizontal directions); got n = {n}")
    return n


def _check_splittings(n, splittings):
    if isinstance(splittings, numbers.Integral):
        ks = (splittings,)
    else:
        try:
            ks = tuple(splittings)
        except TypeError:
            raise ValueError(f"splittings must be an integer k or a sequence "
                             f"of integers; got {_short(splittings)}") from None
    if not ks:
        raise ValueError("splittings must hold at least one multiple k")
    out = []
    for k in ks:
        if isinstance(k, (bool, np.bool_)) or not isinstance(k, numbers.Integral):
            raise ValueError(f"splittings must be integers k with 1 <= k < n/4 "
                             f"(angles k 2 pi/n below 90 degrees); got {_short(k)}")
        k = int(k)
        # k = 1 is always allowed (n = 3 is the unphysical limit case).
        if k < 1 or (k > 1 and 4 * k >= n):
            raise ValueError(f"splittings must be integers k with 1 <= k < "
                             f"n/4 = {n / 4:g} (splitting angle k 2 pi/n "
                             f"below 90 degrees); got k = {k}")
        out.append(k)
    if len(set(out)) != len(out):
        raise ValueError(f"splittings must not repeat a multiple; got {ks!r}")
    return tuple(sorted(out))


def _trig(n):
    j = np.arange(n)
    theta = 2 * np.pi * j / n
    c, s = np.cos(theta), np.sin(theta)
    # Exact values where cos / sin vanish or are +-1 (n = 2 mod 4 has j = n/2).
    s[np.abs(s) < 1e-15] = 0.0
    return theta, c, s


def nfold_star(n, *, splittings=1):
    """The n-fold star and the matrix ``M`` of Eq. matrixm.

    Parameters
    ----------
    n : int
        Number of directions, ``n >= 3`` and not a multiple of 4.
    splittings : int or sequence of int, keyword-only
        Splitting multiples ``k`` (angle ``2 pi k / n`` between the incoming
        and each outgoing chain), equally likely; each must satisfy
        ``k < n/4``.  Default ``1``: the paper's Eq. nfold.

    Returns
    -------
    NFoldStar

    Notes
    -----
    A chain of intensity ``f`` splitting symmetrically at angle ``alpha``
    produces two chains of intensity ``f / (2 cos alpha)`` (force balance),
    hence the factor ``1 / (2 c_1)`` of Eq. nfold.  The paper prints the
    diagonal of ``M`` as ``+1/c_j``; the equation gives ``-1/c_j``, which is
    what is returned (only then are ``C2`` and ``X2`` left null vectors).

    Examples
    --------
    >>> nfold_star(6)
    NFoldStar(n=6, splittings=(1,), physical=True)
    """
    n = _check_n(n)
    ks = _check_splittings(n, splittings)
    theta, c, s = _trig(n)
    j = np.arange(n)
    A = -np.eye(n)
    for k in ks:
        g = 1.0 / (2.0 * np.cos(2 * np.pi * k / n) * len(ks))
        A[j, (j + k) % n] += g
        A[j, (j - k) % n] += g
    M = A / c[:, None]
    for arr in (theta, c, s, A, M):
        arr.flags.writeable = False
    C2, X2 = c * c, c * s
    C2.flags.writeable = False
    X2.flags.writeable = False
    return NFoldStar(n=n, splittings=ks, theta=theta, c=c, s=s, A=A, M=M,
                     C2=C2, X2=X2,
                     top=tuple(int(i) for i in np.flatnonzero(c > 0)),
                     bottom=tuple(int(i) for i in np.flatnonzero(c < 0)),
                     physical=bool(np.cos(2 * np.pi * max(ks) / n) > 0))


def _as_nfold(star, splittings=1):
    return star if isinstance(star, NFoldStar) else nfold_star(
        star, splittings=splittings)


# --------------------------------------------------------------------------
# Jordan structure at zero and the exponential modes (Eq. fgeneral)
# --------------------------------------------------------------------------

def _jordan_partner(star, v):
    """``E`` with ``M E = v`` (``A E = c v``), minimal norm, or ``None``."""
    rhs = star.c * v
    E = np.linalg.lstsq(star.A, rhs, rcond=None)[0]
    if np.max(np.abs(star.A @ E - rhs)) > 1e-10 * max(1.0, np.max(np.abs(rhs))):
        return None
    return E


@dataclass(frozen=True)
class NFoldModes:
    """A basis of solutions of ``dF/dz = M F`` (Eq. fgeneral, full space).

    Attributes
    ----------
    star : NFoldStar
    null : ndarray, shape (n, 2)
        The zero-eigenvalue eigenvectors ``C`` (``F_j = c_j``) and ``S``
        (``F_j = s_j``).
    partners : ndarray, shape (n, r)
        Their generalised eigenvectors, ``M partners[:, i] = null[:, i]``
        (``r = 2`` for ``n >= 5``: ``E1`` and its antisymmetric twin; ``r = 0``
        for ``n = 3``, where the zero eigenvalue is semisimple).
    eigenvalues : ndarray, shape (n - 2 - r,)
        The nonzero eigenvalues ``lambda_k`` of ``M``, ascending (real for all
        tested ``n``; complex ones would be handled the same way).
    vectors : ndarray, shape (n, n - 2 - r)
        Their eigenvectors, unit norm.
    """

    star: NFoldStar
    null: np.ndarray = field(repr=False)
    partners: np.ndarray = field(repr=False)
    eigenvalues: np.ndarray
    vectors: np.ndarray = field(repr=False)

    def basis(self, z, depth):
        """Values of the ``n`` basis solutions at depths ``z``.

        Polynomial solutions ``C``, ``S``, ``E + z C``, ``E' + z S``, then
        ``exp(lambda_k (z - z_k)) E_k`` with ``z_k = 0`` for decaying modes
        (``Re lambda_k < 0``) and ``z_k = depth`` for growing ones, so that no
        exponential exceeds 1 on ``[0, depth]``.

        Returns
        -------
        ndarray, shape (n, n, nz)
            ``[direction, basis function, depth]``.
        """
        z = np.atleast_1d(np.asarray(z, dtype=float))
        lam = self.eigenvalues
        ref = np.where(lam.real > 0, depth, 0.0)
        poly = [np.repeat(self.null[:, :, None], z.size, axis=2)]
        r = self.partners.shape[1]
        if r:
            poly.append(self.partners[:, :, None]
                        + self.null[:, :r, None] * z[None, None, :])
        ex = np.exp(lam[:, None] * (z[None, :] - ref[:, None]))
        expo = self.vectors[:, :, None] * ex[None, :, :]
        return np.concatenate([p.astype(complex) for p in poly] + [expo], axis=1)


def nfold_modes(star, *, splittings=1):
    """Eigen-decomposition of ``M`` adapted to its Jordan block at zero.

    Parameters
    ----------
    star : int or NFoldStar
        ``n`` or a star from :func:`nfold_star`.
    splittings : int or sequence of int, keyword-only
        As in :func:`nfold_star` (ignored when ``star`` is an NFoldStar).

    Returns
    -------
    NFoldModes

    Notes
    -----
    ``A`` is a symmetric circulant whose eigenvalues ``-1 + sum_k w_k
    cos(2 pi k l/n) / cos(2 pi k/n)`` vanish exactly for ``l = +-1``, so
    ``ker M = span{C, S}``.  The generalised eigenvectors solve ``A E = c C``
    and ``A E = c S``; they exist iff the right-hand sides are orthogonal to
    ``ker A``, true for ``n >= 5``.  The remaining ``n - 4`` eigenvalues are
    simple and nonzero; their eigenvectors are taken from ``numpy.linalg.eig``
    after discarding the four eigenvalues closest to zero.

    Examples
    --------
    >>> m = nfold_modes(6)
    >>> m.star.n, m.eigenvalues.shape
    (6, (2,))
    """
    star = _as_nfold(star, splittings)
    null = np.stack([star.c, star.s], axis=1)
    parts = [_jordan_partner(star, null[:, i]) for i in range(2)]
    if any(p is None for p in parts):
        parts = []
    partners = np.stack(parts, axis=1) if parts else np.zeros((star.n, 0))
    lam, vec = np.linalg.eig(star.M)
    keep = np.argsort(np.abs(lam))[2 + len(parts):]
    lam, vec = lam[keep], vec[:, keep]
    order = np.lexsort((lam.imag, lam.real))
    lam, vec = lam[order], vec[:, order]
    if np.all(np.abs(lam.imag) <= 1e-12 * (1 + np.abs(lam.real))):
        lam, vec = lam.real, vec.real
    vec = vec / np.linalg.norm(vec, axis=0)
    return NFoldModes(star=star, null=null, partners=partners,
                      eigenvalues=lam, vectors=vec)


# --------------------------------------------------------------------------
# The symmetric block (j -> n - j)
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class NFoldSymmetricBlock:
    """The block ``M_s`` of ``M`` on states with ``F_j = F_{n-j}``.

    Components are ``F_0 .. F_{m-1}``, ``m = n // 2 + 1``.

    Attributes
    ----------
    star : NFoldStar
    Ms : ndarray, shape (m, m)
        ``dF_s/dz = Ms F_s``.
    expand : ndarray, shape (n, m)
        ``F = expand @ F_s``.
    eigenvalues : ndarray, shape (m,)
        All eigenvalues of ``Ms``, ascending; two of them are (numerically)
        zero for ``n >= 5``.
    nonzero : ndarray
        The nonzero eigenvalues.
    C : ndarray, shape (m,)
        ``c_j``: ``Ms C = 0``.
    E1 : ndarray, shape (m,) or None
        Generalised eigenvector, ``Ms E1 = C`` (minimal-norm solution in the
        full space), ``None`` for ``n = 3``.
    E1_closed_form : ndarray, shape (m,) or None
        ``b - a c_j^2`` with ``a = c1/(c1 - c2)``, ``b = a (1 + c1)``
        (single splitting only; the paper prints ``b = a (1 - c1)``, which
        does not satisfy ``Ms E1 = C``).  Differs from ``E1`` by a multiple
        of ``C``.
    """

    star: NFoldStar
    Ms: np.ndarray = field(repr=False)
    expand: np.ndarray = field(repr=False)
    eigenvalues: np.ndarray
    nonzero: np.ndarray
    C: np.ndarray
    E1: object
    E1_closed_form: object

    @property
    def paired(self):
        """Whether the nonzero eigenvalues come in ``+-lambda`` pairs."""
        lam = np.sort(self.nonzero)
        return bool(np.allclose(lam, -lam[::-1], rtol=1e-9, atol=1e-9))


def nfold_symmetric_block(star, *, splittings=1):
    """The symmetric block ``M_s``, its zero modes ``C``, ``E1`` (appendix).

    Parameters
    ----------
    star : int or NFoldStar
    splittings : int or sequence of int, keyword-only
        As in :func:`nfold_star`.

    Returns
    -------
    NFoldSymmetricBlock

    Notes
    -----
    For even ``n`` the map ``z -> -z``, ``F_j -> F_{n/2 - j}`` is a symmetry
    (``c_{n/2-j} = -c_j``), so the nonzero eigenvalues are paired
    ``+-lambda``.  For odd ``n`` there is no such symmetry and no pairing
    (``NFoldSymmetricBlock.paired`` is False).

    Examples
    --------
    >>> b = nfold_symmetric_block(6)
    >>> b.eigenvalues.real.round(6)[:2]
    array([-3.,  3.])
    """
    star = _as_nfold(star, splittings)
    n = star.n
    m = n // 2 + 1
    j = np.arange(n)
    expand = np.zeros((n, m))
    expand[j, np.minimum(j, n - j)] = 1.0
    Ms = star.M[:m] @ expand
    ev = np.linalg.eigvals(Ms)
    ev = np.sort(ev.real) if np.allclose(ev.imag, 0, atol=1e-10) else ev
    # Zero eigenvalues: two (a Jordan block) for n >= 5, one for n = 3.
    nonzero = ev[np.sort(np.argsort(np.abs(ev))[2 if n >= 5 else 1:])]
    C = star.c[:m].copy()
    E = _jordan_partner(star, star.c)
    E1 = None if E is None else E[:m]
    closed = None
    if E is not None and star.splittings == (1,):
        c1, c2 = np.cos(2 * np.pi / n), np.cos(4 * np.pi / n)
        a = c1 / (c1 - c2)
        closed = a * (1 + c1) - a * star.C2[:m]
    return NFoldSymmetricBlock(star=star, Ms=Ms, expand=expand,
                               eigenvalues=ev, nonzero=nonzero, C=C, E1=E1,
                               E1_closed_form=closed)


# --------------------------------------------------------------------------
# The horizontally uniform slab: a two-point boundary-value problem
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class NFoldSlab:
    """Solution ``F(z)`` of the linear slab ``0 <= z <= depth``.

    Attributes
    ----------
    star : NFoldStar
    depth : float
    top : ndarray
        ``F_j(0)`` for the directions ``star.top`` (entering at the top).
    bottom : ndarray
        ``F_j(depth)`` for ``star.bottom`` (entering at the bottom).
    modes : NFoldModes
    amplitudes : ndarray, shape (n,)
        Coefficients of ``modes.basis(z, depth)`` (Eq. fgeneral with the
        exponentials scaled: ``a_k e^{lambda_k (z - z_k)}``).
    """

    star: NFoldStar
    depth: float
    top: np.ndarray
    bottom: np.ndarray
    modes: NFoldModes = field(repr=False)
    amplitudes: np.ndarray = field(repr=False)

    def __call__(self, z):
        """Force densities at depths ``z`` (array), shape ``(n, nz)``."""
        z = real_array("z", z, at_least_1d=True)
        if np.any(z < 0) or np.any(z > self.depth):
            raise ValueError(f"z must lie in [0, depth] = [0, {self.depth:g}]")
        F = np.einsum("jbz,b->jz", self.modes.basis(z, self.depth),
                      self.amplitudes)
        return F.real

    @property
    def sigma_zz(self):
        """``C2 . F``, the same at every depth (Eq. c2m)."""
        return float(self.star.C2 @ self(0.0)[:, 0])

    @property
    def sigma_xz(self):
        """``X2 . F``, the same at every depth (Eq. s2m)."""
        return float(self.star.X2 @ self(0.0)[:, 0])


def _boundary_matrices(modes, depths):
    """Scaled boundary matrices ``B(d)`` for an array of depths, (nd, n, n).

    Rows: the basis of :meth:`NFoldModes.basis` at ``z = 0`` for the top
    directions and at ``z = d`` for the bottom ones.
    """
    star = modes.star
    d = np.atleast_1d(np.asarray(depths, dtype=float))[:, None]
    top, bot = list(star.top), list(star.bottom)
    r = modes.partners.shape[1]
    lam = modes.eigenvalues[None, :]
    grow = lam.real > 0
    # exp(lambda (z - z_ref)): <= 1 in modulus on both faces.
    e_top = np.where(grow, np.exp(-np.where(grow, lam, 0) * d), 1.0)
    e_bot = np.where(grow, 1.0, np.exp(np.where(grow, 0, lam) * d))
    nd = d.shape[0]
    B = np.empty((nd, star.n, star.n), dtype=complex)
    k = len(top)
    B[:, :k, :2] = modes.null[top]
    B[:, k:, :2] = modes.null[bot]
    B[:, :k, 2:2 + r] = modes.partners[top]
    B[:, k:, 2:2 + r] = (modes.partners[bot][None]
                         + d[:, :, None] * modes.null[bot, :r][None])
    B[:, :k, 2 + r:] = modes.vectors[top][None] * e_top[:, None, :]
    B[:, k:, 2 + r:] = modes.vectors[bot][None] * e_bot[:, None, :]
    return B


def _solve_slab(modes, depth, top, bottom):
    B = _boundary_matrices(modes, depth)[0]
    # Equilibrate the columns first: the secular column grows like d, which
    # alone would make B look singular in deep slabs.
    norm = np.linalg.norm(B, axis=0)
    Bs = B / norm
    sv = np.linalg.svd(Bs, compute_uv=False)
    if sv[-1] <= 1e-13 * sv[0]:
        raise ValueError(f"depth = {depth!r} is a critical depth of the "
                         f"n = {modes.star.n} linear slab: the two-point "
                         "problem has no solution there")
    a = np.linalg.solve(Bs, np.concatenate([top, bottom]).astype(complex))
    a = a / norm
    return NFoldSlab(star=modes.star, depth=depth, top=top, bottom=bottom,
                     modes=modes, amplitudes=a)


def _load(star, name, value, faces):
    if value is None:
        return np.zeros(len(faces))
    arr = real_array(name, value, at_least_1d=True, low=0.0, ndim=1,
                     allowed=">= 0 (force densities)")
    if arr.size != len(faces):
        raise ValueError(f"{name} must hold {len(faces)} force densities, one "
                         f"per direction j in {faces}; got {arr.size}")
    return arr


def nfold_slab(star, depth, top, bottom=None, *, splittings=1):
    """Solve the horizontally uniform linear slab (appendix, Eq. fgeneral).

    Parameters
    ----------
    star : int or NFoldStar
        ``n`` or a star from :func:`nfold_star`.
    depth : float
        Slab thickness ``d`` in ``(0, 1e15]`` splitting lengths.
    top : array_like
        ``F_j(0) >= 0`` for the downward directions ``star.top`` (``c_j > 0``,
        in increasing ``j``).
    bottom : array_like, optional
        ``F_j(d) >= 0`` for the upward directions ``star.bottom``; default 0.
    splittings : int or sequence of int, keyword-only
        As in :func:`nfold_star`.

    Returns
    -------
    NFoldSlab

    Raises
    ------
    ValueError
        For bad input, and when ``depth`` is (numerically) a critical depth
        at which the two-point problem has no solution.

    Notes
    -----
    The solution is a combination of the ``n`` basis functions of
    :meth:`NFoldModes.basis`; growing exponentials are referred to the
    bottom and decaying ones to the top, so all exponentials are at most 1
    and arbitrarily deep slabs neither overflow nor lose the modes that
    matter near either face.  The ``n`` boundary conditions (entering
    densities at each face) fix the ``n`` amplitudes.

    Examples
    --------
    >>> s = nfold_slab(6, 0.5, [1.0, 0.0, 0.0])
    >>> s(np.array([0.0, 0.5])).shape
    (6, 2)
    """
    star = _as_nfold(star, splittings)
    depth = real_scalar("depth", depth, low=0.0, high=1e15, low_open=True,
                        allowed="in (0, 1e15] (slab thickness in splitting "
                                "lengths)")
    top = _load(star, "top", top, star.top)
    bottom = _load(star, "bottom", bottom, star.bottom)
    return _solve_slab(nfold_modes(star), depth, top, bottom)


#: Largest number of points of a depth scan (work and memory bounded).
_SCAN_MAX = 1_000_000
#: Largest slab thickness scanned (splitting lengths).
_DEPTH_MAX = 1e6


def _scan_range(max_depth, step):
    """Checked ``max_depth`` and ``step`` of a depth scan."""
    max_depth = real_scalar("max_depth", max_depth, low=0.0, high=_DEPTH_MAX,
                            low_open=True,
                            allowed=f"in (0, {_DEPTH_MAX:g}] (splitting "
                                    "lengths)")
    step = real_scalar("step", step, low=0.0, low_open=True,
                       allowed=">= max_depth / 1e6 and > 0")
    if max_depth / step > _SCAN_MAX:
        raise ValueError(f"step must be >= max_depth / {_SCAN_MAX:g} = "
                         f"{max_depth / _SCAN_MAX:g} (at most {_SCAN_MAX:g} "
                         f"scan points); got step = {step!r}")
    return max_depth, step


def _scan(max_depth, step, size):
    """The depths ``step, 2 step, ...`` up to ``max_depth`` (as
    ``np.arange(step, max_depth + step / 2, step)``, and ``max_depth``
    itself if that is empty), in chunks of about ``size``."""
    n = math.ceil((max_depth + step / 2 - step) / step)
    if n <= 0:
        yield np.array([max_depth])
        return
    for chunk in np.array_split(np.arange(n), max(1, n // size)):
        yield step + chunk * step


def nfold_critical_depth(star, *, splittings=1, max_depth=50.0, step=0.01):
    """The smallest slab thickness at which the linear slab problem is singular.

    Parameters
    ----------
    star : int or NFoldStar
    splittings : int or sequence of int, keyword-only
    max_depth : float, keyword-only
        Search range ``(0, max_depth]``.
    step : float, keyword-only
        Scan step for bracketing sign changes of the boundary determinant.

    Returns
    -------
    float
        The first root of ``det B(d)`` (``B`` the scaled boundary matrix of
        :func:`nfold_slab`), or ``inf`` if there is none in the range.  As
        ``d`` approaches it the slab solution diverges for any load: the
        "persistence length" beyond which the linear theory fails.

    Examples
    --------
    >>> round(nfold_critical_depth(6), 10)
    1.1563651472
    """
    star = _as_nfold(star, splittings)
    max_depth, step = _scan_range(max_depth, step)
    modes = nfold_modes(star)

    def det(d):
        # Real up to rounding: the basis is real or closed under conjugation.
        return np.linalg.det(_boundary_matrices(modes, d)).real

    prev = None
    for chunk in _scan(max_depth, step, 256):
        d = chunk if prev is None else np.concatenate([[prev[0]], chunk])
        vals = det(d) if prev is None else np.concatenate([[prev[1]], det(chunk)])
        idx = np.flatnonzero(np.sign(vals[1:]) != np.sign(vals[:-1]))
        if idx.size:
            i = idx[0]
            return brentq(lambda x: det(x)[0], d[i], d[i + 1], xtol=1e-15,
                          rtol=4 * np.finfo(float).eps)
        prev = (d[-1], vals[-1])
    return float("inf")


def _has_negative(modes, depth, top, bottom, nz=257):
    try:
        sol = _solve_slab(modes, depth, top, bottom)
    except ValueError:
        return True  # at the pole of the solution: diverged
    F = sol(np.linspace(0.0, depth, nz))
    return bool(F.min() < -1e-12 * np.max(np.abs(F)))


def nfold_negativity_depth(star, top, bottom=None, *, splittings=1,
                           max_depth=50.0, step=0.05, xtol=1e-12):
    """Smallest slab thickness at which some force density is negative.

    Parameters
    ----------
    star : int or NFoldStar
    top, bottom : array_like
        Entering force densities as in :func:`nfold_slab` (``bottom``
        defaults to 0); not all zero.
    splittings : int or sequence of int, keyword-only
    max_depth : float, keyword-only
        Search range.
    step : float, keyword-only
        Scan step in ``d`` before bisection.
    xtol : float, keyword-only
        Absolute tolerance of the bisection.

    Returns
    -------
    float
        ``d*`` such that the slab of thickness ``d`` has ``F_j(z) >= 0``
        everywhere for ``d < d*`` and some ``F_j(z) < 0`` for ``d`` just above
        (sampled on 257 depths per slab); ``inf`` if none below ``max_depth``;
        ``0`` if negative densities appear at once (the unphysical ``n = 3``
        with a vertical load).

    Notes
    -----
    For ``d`` below the first critical depth (:func:`nfold_critical_depth`)
    the slab solution is the convergent sum over generations of splittings
    of nonnegative terms, hence nonnegative; at the critical depth the
    branching becomes self-sustaining, the sum diverges and just beyond it
    the solution is its negative continuation (the paper's ``1/(1 - r)``
    analogy).  So ``d*`` equals the critical depth for *every* nonnegative
    load; this function finds it independently, by bisection on the sign of
    the solution.

    Examples
    --------
    >>> round(nfold_negativity_depth(6, [1.0, 0.0, 0.0]), 8)
    1.15636515
    """
    star = _as_nfold(star, splittings)
    top = _load(star, "top", top, star.top)
    bottom = _load(star, "bottom", bottom, star.bottom)
    if not (np.any(top > 0) or np.any(bottom > 0)):
        raise ValueError("top and bottom loads must not all vanish (the "
                         "zero solution is never negative)")
    max_depth, step = _scan_range(max_depth, step)
    xtol = real_scalar("xtol", xtol, low=0.0, low_open=True)
    modes = nfold_modes(star)
    if _has_negative(modes, xtol, top, bottom):
        return 0.0
    lo = xtol
    hi = None
    for d in (d for chunk in _scan(max_depth, step, 256) for d in chunk):
        if _has_negative(modes, d, top, bottom):
            hi = d
            break
        lo = d
    if hi is None:
        return float("inf")
    while hi - lo > max(xtol, 2.0 * np.spacing(hi)):   # ends at adjacent floats
        mid = 0.5 * (lo + hi)
        if _has_negative(modes, mid, top, bottom):
            hi = mid
        else:
            lo = mid
    return float(0.5 * (lo + hi))


# --------------------------------------------------------------------------
# Anisotropy of the instability (last subsection of the appendix)
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class NFoldUnstableMode:
    """The most strongly growing ``q = 0`` mode of ``M``.

    Attributes
    ----------
    star : NFoldStar
    eigenvalue : float
        The largest eigenvalue (growth rate in ``z``).
    vector : ndarray, shape (n,)
        Its eigenvector, scaled so that its largest-modulus entry is +1.
    peak : float
        ``theta`` (radians, in ``(-pi, pi]``) of that largest entry.
    """

    star: NFoldStar
    eigenvalue: float
    vector: np.ndarray = field(repr=False)
    peak: float


def nfold_most_unstable_mode(n, *, max_angle=np.pi / 3):
    """Most unstable ``q = 0`` mode with all splitting angles up to ``max_angle``.

    Parameters
    ----------
    n : int
        Number of directions (not a multiple of 4, ``n >= 5``).
    max_angle : float, keyword-only
        Symmetric splittings at every angle ``k 2 pi / n <= max_angle``
        (``< pi/2``) are equally likely; default ``pi/3`` as in the paper.

    Returns
    -------
    NFoldUnstableMode

    Notes
    -----
    Reproduces the last subsection of the appendix: the eigenvector peaks at
    the direction closest to the horizontal, ``|peak| -> pi/2`` as ``n``
    grows, and the eigenvalue grows (roughly like ``1/min_j |c_j|``, i.e.
    ``~ n / (2 pi)`` for ``n = 2 mod 4``): the rows of ``M`` are divided by
    ``c_j``, so near-horizontal directions dominate the spectrum.

    Examples
    --------
    >>> u = nfold_most_unstable_mode(6)
    >>> round(u.eigenvalue, 12), round(u.peak, 12)
    (3.0, 2.094395102393)
    """
    n = _check_n(n)
    max_angle = real_scalar("max_angle", max_angle, low=0.0, high=np.pi / 2,
                            low_open=True, high_open=True,
                            allowed="in (0, pi/2) radians")
    K = int(np.floor(max_angle * n / (2 * np.pi) * (1 + 1e-12)))
    if K < 1 or n < 5:
        raise ValueError(f"max_angle must be at least 2 pi / n = "
                         f"{2 * np.pi / n:g} and n >= 5; got max_angle = "
                         f"{max_angle:g}, n = {n}")
    K = min(K, (n - 1) // 4)
    modes = nfold_modes(n, splittings=tuple(range(1, K + 1)))
    i = int(np.argmax(modes.eigenvalues.real))
    v = np.real_if_close(modes.vectors[:, i])
    jp = int(np.argmax(np.abs(v)))
    v = v / v[jp]
    peak = float(np.angle(np.exp(1j * modes.star.theta[jp])))
    return NFoldUnstableMode(star=modes.star,
                             eigenvalue=float(modes.eigenvalues[i].real),
                             vector=v, peak=peak)
