"""The linearised spectrum kappa(q) about a fixed point (Secs. 4, 5.1).

A Fourier mode ``Q(z) exp(i q x)`` of a perturbation of a uniform fixed point
obeys ``C dQ/dz = (J - i q S) Q`` (Eq. linearh, :mod:`dfcn.linear`), so its
depth dependence is ``exp(kappa z)`` with ``kappa`` a root of

    f(kappa) = det(J - i q S - kappa C) = 0,        C = diag(vz), S = diag(vx),

a polynomial of degree ``k`` = number of non-horizontal directions (4 for the
horizontal star, 6 otherwise).  :func:`spectrum` returns the ``k`` roots,
:func:`decaying_modes` the ``m = len(star.top)`` roots with negative real part
and their eigenvectors, :func:`low_q` the exact coefficients of ``kappa ~ i c
q - D q^2`` (Eq. kab, Eq. hab, Eq. vab).

Method
------
Force balance gives two exact left and two exact right null vectors of the
Jacobian ``J``; in bases built on them the pencil has exact zero blocks, so
rounding cannot lift the two slow roots off ``O(q)``
(:mod:`dfcn._deflation`).  Many wavenumbers are solved on the bivariate
characteristic polynomial ``f(i q, kappa)``, whose coefficients are computed
once per fixed point from that block form (:mod:`dfcn._charpoly`), by
continuation in ``q`` with Newton's method and a rounding bound on every root
(:mod:`dfcn._polyroots`); rows that fail a check, ``q = 0`` and ``|q| >
1e15`` take the accurate path: batched eig of ``M(q)`` with the roots it does
not resolve polished by Aberth-Ehrlich iteration on the structured ``f/f'``.
The low-q coefficients come from second-order perturbation theory of the
deflated problem, not from fitting.  ``docs/spectrum.md`` has the
derivation, the checks of every row, and the paper's statements checked
against the computation.

Accuracy
--------
Against 40-digit mpmath (tests): relative error of every root below 1e-11
for ``p`` in ``[1 + 1e-6, 1e3]``, ``q`` in ``[1e-8, 1e3]``, every orientation
and general fixed points; the real part ``-D q^2`` of the slow pair keeps
its relative accuracy down to ``q = 1e-10``.  For ``|q| >> 1`` the roots
that stay ``O(1)`` carry an absolute error ``~ eps |q|``.  Fixed points with
``max P / min P > 1e16`` are refused (:func:`check_conditioning`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import numpy as np
from numpy.lib.mixins import NDArrayOperatorsMixin

from ._charpoly import _bivariate_cached, _monic
from ._checks import InputTypeError, flag, real_array
from ._deflation import (LowQ, _cache_key, _deflation, _deflation_cached,
                         _null_vectors, _roots, _seed_slow, _sort_rows,
                         _symmetrise_pairs, low_q_of)
from ._fixedset import FixedPoint
from ._polyroots import _continuation, _polished, _quartic
from ._resolve import check_conditioning, resolve_fixed_point

__all__ = ["spectrum", "Spectrum", "low_q", "LowQ", "decaying_modes",
           "DecayingModes", "check_conditioning"]

#: Up to this many wavenumbers, quartics (k = 4) are solved directly.
_DIRECT_MAX = 1500
#: Larger |q| go to the accurate path (the q^6 range of the polynomial).
_Q_FAST = 1e15
#: The |q| accepted by decaying_modes.
_MODES_Q = (1e-20, 1e15)
#: decaying_modes(polish=False): from this many q, sextics use the polynomial.
_LEAN_POLY_MIN = 512
#: decaying_modes(polish=False): a root closer than this times (1 + |q|) to
#: another takes the accurate path for its vectors.
_VEC_GAP = 1e-4
#: Wavenumbers solved per call of the engines (memory stays bounded).
_CHUNK = 1 << 17
#: Largest |q| accepted (the eigenvalues grow like q).
_Q_MAX = 1e100


def _as_array(obj):
    return obj.kappa if isinstance(obj, Spectrum) else obj


@dataclass(frozen=True, eq=False)
class Spectrum(NDArrayOperatorsMixin):
    """The roots ``kappa(q)`` of Eq. linearh at the wavenumbers ``q``.

    Behaves as the array ``kappa`` where an array is expected
    (``np.asarray(s)``, ``s[i]``, ``s.shape``, ``s.real``, ``s.sum(...)``,
    arithmetic and ufuncs).

    Attributes
    ----------
    q : ndarray, shape (nq,)
        The wavenumbers, as given.
    kappa : ndarray, shape (nq, k), complex
        The ``k`` roots of each row, sorted by real part, ties by imaginary
        part.
    fixed_point : FixedPoint
        The fixed point linearised about.
    """

    q: np.ndarray
    kappa: np.ndarray
    fixed_point: FixedPoint

    def __array__(self, dtype=None, copy=None):
        if dtype is None and not copy:
            return self.kappa
        return np.array(self.kappa, dtype=dtype, copy=True)

    def __array_ufunc__(self, ufunc, method, *inputs, **kwargs):
        inputs = tuple(_as_array(x) for x in inputs)
        if "out" in kwargs:
            kwargs["out"] = tuple(_as_array(x) for x in kwargs["out"])
        return getattr(ufunc, method)(*inputs, **kwargs)

    def __getitem__(self, index):
        return self.kappa[index]

    def __len__(self):
        return len(self.kappa)

    def __iter__(self):
        return iter(self.kappa)

    def __getattr__(self, name):
        # The array's own attributes (shape, real, sum, conj, ...) are
        # kappa's; only called for names the dataclass does not have.
        if not name.startswith("_") and name in _ARRAY_ATTRIBUTES:
            return getattr(self.kappa, name)
        raise AttributeError(f"'Spectrum' object has no attribute {name!r}")


_ARRAY_ATTRIBUTES = frozenset(dir(np.ndarray))


@dataclass(frozen=True, eq=False)
class DecayingModes:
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

def _check_fp(fp):
    if not isinstance(fp, FixedPoint):
        raise InputTypeError("fp must be a FixedPoint (see "
                             f"dfcn.fixed_point); got {type(fp).__name__}")
    return check_conditioning(fp)


def _resolve(star, p, anisotropy, tilt):
    return resolve_fixed_point(star, p, anisotropy=anisotropy, tilt=tilt,
                               linear=True)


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
        z, perm = _continuation(partial(_monic, A, Aabs),
                                partial(_roots, fp), qa[order])
        out[order[perm]] = z.T
    neg = q < 0
    if np.any(neg):
        out[neg] = np.conj(out[neg])
    return out


def _q_array(q):
    q = real_array("q", q, allowed="(finite real wavenumbers, |q| <= 1e100)")
    if q.ndim == 0:
        q = q.reshape(1)
    if q.ndim != 1:
        raise ValueError("q must be a scalar or a 1-dimensional array of "
                         f"real wavenumbers; got shape {q.shape}")
    if np.any(np.abs(q) > _Q_MAX):
        raise ValueError("q must satisfy |q| <= 1e100 (the eigenvalues grow "
                         f"like q); got max |q| = {float(np.abs(q).max())!r}")
    return q


def _chunks(n):
    """Slices of at most ``_CHUNK`` consecutive indices covering ``n``."""
    return [slice(i, min(i + _CHUNK, n)) for i in range(0, n, _CHUNK)]


def spectrum(star, p=None, q=None, *, anisotropy=None, tilt=None):
    """Eigenvalues ``kappa(q)`` of the linearised Fourier-mode system.

    Parameters
    ----------
    star : Star or str or float
        The star (anything :class:`dfcn.Star` accepts).
    p : float, optional
        ``P1`` of the unsheared fixed point (see :func:`dfcn.fixed_point`).
    q : array_like
        Real wavenumbers, any sign, ``|q| <= 1e100`` (1-D or scalar).
        Any number of them: they are solved in blocks of 131072, so memory
        stays bounded and the time grows linearly.
    anisotropy, tilt : float, optional
        A general fixed point ``P_n = exp(A cos(theta_n - alpha))`` instead
        of ``p``.

    Returns
    -------
    Spectrum
        ``kappa`` (len(q), k), the ``k`` roots of ``det(J - i q S - kappa
        C) = 0`` (Eq. linearh; ``k = 4`` horizontal star, 6 otherwise), each
        row sorted by real part, ties by imaginary part;
        ``kappa(-q) = conj(kappa(q))``.  Behaves as that array.

    Notes
    -----
    Accuracy as in the module docstring.  At ``q = 0`` two roots (four at
    ``p = 1``) are exactly 0.

    Examples
    --------
    >>> s = spectrum("horizontal", 3.0, [0.5, -0.5])
    >>> s.shape
    (2, 4)
    >>> s.kappa[0].round(6)            # the slow pair first, then two growing
    array([-0.06127 -0.28067j, -0.06127 +0.28067j,  2.495101+0.j     ,
            5.18834 +0.j     ])
    >>> bool(np.all(s.kappa[1] == np.sort(np.conj(s.kappa[0]))))
    True
    """
    if q is None:
        raise ValueError("q (array of real wavenumbers) is required")
    fp = _resolve(star, p, anisotropy, tilt)
    q = _q_array(q)
    if q.size <= _CHUNK:
        kappa = _sort_rows(_roots_fast(fp, q))
    else:
        key = _cache_key(fp)
        order = np.argsort(np.abs(q), kind="stable")
        kappa = np.empty((q.size, int(np.count_nonzero(fp.star.vz))),
                         dtype=complex)
        for sl in _chunks(q.size):
            idx = order[sl]
            kappa[idx] = _sort_rows(_roots_fast(fp, q[idx], key))
    return Spectrum(q=q, kappa=kappa, fixed_point=fp)


def decaying_modes(fp, q, *, polish=True):
    """The ``m = len(top)`` decaying modes of Eq. linearh at wavenumbers ``q``.

    Parameters
    ----------
    fp : FixedPoint
        The fixed point (any orientation, any point of the fixed set).
    q : array_like
        Real wavenumbers, 1e-20 <= |q| <= 1e15 (1-D or scalar).
    polish : bool, default True
        ``True``: the accurate path (module docstring): batched eig of ``M(q)``,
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

    Examples
    --------
    >>> from dfcn import fixed_point
    >>> dm = decaying_modes(fixed_point("vertical", 2.0), [0.5, 1.0])
    >>> dm.kappa.shape, dm.vectors.shape, bool((dm.kappa.real < 0).all())
    ((2, 3), (2, 6, 3), True)
    """
    fp = _check_fp(fp)
    q = _q_array(q)
    polish = flag("polish", polish)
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
    if q.size <= _CHUNK:
        kappa, vectors = _modes(fp, q, m, polish)
    else:
        order = np.argsort(np.abs(q), kind="stable")
        kappa = np.empty((q.size, m), dtype=complex)
        vectors = np.empty((q.size, 6, m), dtype=complex)
        for sl in _chunks(q.size):
            idx = order[sl]
            kappa[idx], vectors[idx] = _modes(fp, q[idx], m, polish)
    return DecayingModes(q=q, kappa=kappa, vectors=vectors)


def _modes(fp, q, m, polish):
    """``kappa`` (nq, m) and ``vectors`` (nq, 6, m) of :func:`decaying_modes`
    for checked arguments."""
    k = int(np.count_nonzero(fp.star.vz))
    if polish or not (k == 4 or q.size >= _LEAN_POLY_MIN):
        # (Short batches of sextics: batched eig is cheaper than the
        # polynomial's continuation.)
        w, vec = _roots(fp, q, need_vectors=True, polish=bool(polish))
        kappa, order = _decaying(w, q, m)
        vectors = np.take_along_axis(vec, order[:, None, :], axis=2)
        return kappa, vectors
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
    return kappa, vectors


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
    Second-order perturbation theory of the deflated problem
    (``docs/spectrum.md``, "Low-q theory"): ``i c_j`` are the roots of the 2 x 2 pencil ``(-i W S U, W C U)``
    on the null space of ``J``, ``mu_j = -l_j Y r_j / (l_j W C U r_j)`` with
    ``Y = (-i W S F - i c_j W C F) (E J F)^-1 (-i E S U - i c_j E C U)``.
    No fitting is involved.

    Examples
    --------
    >>> D, c = low_q("horizontal", 3.0)        # Eq. hab
    >>> bool(np.isclose(D, 4 / (np.sqrt(3) * (9 - 1 / 9)))), round(c, 12)
    (True, 0.57735026919)
    """
    return low_q_of(_resolve(star, p, anisotropy, tilt))
