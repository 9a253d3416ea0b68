"""Roots of many monic polynomials at once: Newton, checks, continuation.

Physics-free.  A batch is a ``(k, n)`` array ``e`` of monic coefficients
(column ``i``: ``z^k + sum_j e[j, i] z^j``) with ``habs`` (``(k + 1, n)``)
bounding the moduli of the terms each coefficient was summed from.
:func:`_newton` iterates on all ``k`` roots of every column (vectorised
Horner), :func:`_trusted` accepts a column only if no root was found twice
(Vieta's product) and every root's first-order rounding bound is below
``_COND_MAX``; :func:`_continuation` solves a sorted family of polynomials
(one per wavenumber) in levels, anchors from companion matrices and finer
levels seeded by cubic Hermite interpolation (:func:`_hermite`) of the
roots and slopes of their coarser neighbours; :func:`_quartic` gives
Ferrari's closed-form starting values for ``k = 4``.  Columns that no check
accepts are handed to a caller-supplied fallback.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ._floats import EPS as _EPS  # noqa: E402
_LEVEL0 = 256        # stride of the anchors (companion-matrix eig)

_LEVEL_RATIO = 16    # stride ratio of successive continuation levels

_ANCHOR_ALL = 128    # up to this many q, every point is an anchor

_SPAN = 0.5          # widest anchor interval, relative to max(q, 1)

_COND_MAX = 3e-13    # largest accepted rounding bound (relative) of a root

_BLOCK = 8192        # roots per block of the continuation (cache-sized)

_OMEGA = complex(-0.5, 0.5 * 3 ** 0.5)   # cube root of unity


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
    moduli that occur here (``|d|^2`` stays far from overflow for the coefficients of the callers;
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
    to a multiple root, for the fallback).  ``work``: optional flat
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
    of ``e_j``, given by the caller) is below ``_COND_MAX`` for every root;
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


def _continuation(coefficients, fallback, qs):
    """Roots (k, n) at ``qs[perm]`` (``qs > 0`` sorted) by levels of
    continuation; returns them and ``perm`` (scattered once by the caller).

    ``coefficients(q, derivative=False)`` returns the monic coefficients
    ``e`` (k, n) and their bound ``habs`` (k + 1, n) at the wavenumbers
    ``q``; with ``derivative=True``, ``e`` and ``d e / d q``.
    ``fallback(q)`` returns all ``k`` roots (n, k) by another method, for
    the points no check accepts.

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
    matrices and then ``fallback``, all in one call each.  The points are
    stored level after level, so that every level is a contiguous slice.
    """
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
    sl = slice(0, off[1])
    e, habs = coefficients(ql[sl])
    k = e.shape[0]
    z = np.empty((k, n), dtype=complex)
    dk = np.empty((k, n), dtype=complex)
    usable = np.empty(n, dtype=bool)
    accept = np.empty(n, dtype=bool)
    z[:, sl], usable[sl], accept[sl] = _anchors(e, habs)
    if np.count_nonzero(~accept[sl]) > 0.5 * off[1]:
        # The polynomial is worse conditioned than M almost everywhere
        # (close pairs of large roots): use the fallback for all.
        return fallback(qs).T, np.arange(n)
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
        e, de = coefficients(ql[par_sl], derivative=True)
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
            e, habs = coefficients(ql[sl])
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
        # takes the fallback.
        e, habs = coefficients(ql[redo])
        z[:, redo], _, accept[redo] = _anchors(e, habs)
    redo = np.flatnonzero(~accept)
    if redo.size:
        z[:, redo] = fallback(ql[redo]).T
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

