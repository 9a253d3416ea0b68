"""Trapezoid sums of Eq. responseform at many x: an exact chirp-z transform.

``Re sum_j a_j exp(i j h x_k)`` for uniformly spaced ``x_k`` by Bluestein's
convolution with the chirp phases ``t k^2`` formed exactly (double-double)
and reduced modulo ``2 pi`` before the exponential, so the sums are accurate
to ``~ eps log(n + m) sum |a|`` however large the grid
(``scipy.signal.czt`` loses ``~ eps theta (n + m)^2``); two real sums per
complex transform; the whole period by one FFT; direct sums for scattered
``x``.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from scipy import fft as sp_fft

from ._floats import two_product

from ._floats import EPS as _EPS  # noqa: E402


def _is_uniform(x):
    """Whether ``x_j = x_0 + j dx`` to rounding (then chirp-z sums apply)."""
    if x.size < 16:
        return False
    dx = (x[-1] - x[0]) / (x.size - 1)
    grid = x[0] + np.arange(x.size) * dx
    return bool(dx > 0 and np.all(np.abs(x - grid)
                                  <= 4 * _EPS * np.abs(x).max()))


# 2 pi = _C1 + _C2 + _C3 (Cody-Waite): _C1 has 20 fractional bits (23 in
# all), so n * _C1 is exact for |n| < 2^30 (phases up to 6e9 rad); _C2 is
# the exact rest of fl(2 pi) and _C3 = 2 pi - fl(2 pi).
_C1 = math.ldexp(math.floor(math.ldexp(2 * math.pi, 20)), -20)
_C2 = 2 * math.pi - _C1
_C3 = 2.4492935982947064e-16


def _chirp(t, k):
    """``exp(i t k^2)`` for integers ``k``, accurate to rounding for any size
    of the phase: ``t k^2`` is formed exactly as a double-double (Dekker) and
    reduced modulo ``2 pi`` before the exponential."""
    K = k.astype(float)
    K *= K                                           # exact below 2^53
    if K.size and K.max() < 2.0 ** 22 and abs(t) < 1e300:
        # t = t_hi + t_lo with t_hi on 31 bits: t_hi K is exact and the
        # rounding of t_lo K is 2^-31 of the phase times eps.
        e = math.frexp(t)[1]
        t_hi = math.ldexp(round(math.ldexp(t, 31 - e)), e - 31)
        p = t_hi * K
        err = (t - t_hi) * K
    else:
        p, err = two_product(t, K)
    nq = np.rint(p * (1 / (2 * math.pi)))
    r = ((p - nq * _C1) - nq * _C2) - nq * _C3 + err
    out = np.empty(r.shape, complex)
    np.cos(r, out=out.real)
    np.sin(r, out=out.imag)
    return out


def _czt_plan(theta, offset, n, m):
    """Chirps and kernel transform of :func:`_czt_real`; small plans are
    cached (the app evaluates many depths on the same ``x`` and steps)."""
    length = sp_fft.next_fast_len(m + 2 * n - 2, real=False)
    ncap = (length - m + 2) // 2        # every n up to ncap shares the plan
    if length <= 1 << 16:
        return _czt_plan_cached(theta, offset, ncap, m, length)
    return _czt_plan_build(theta, offset, ncap, m, length)


def _czt_plan_build(theta, offset, ncap, m, length):
    chirp = _chirp(theta / 2, np.arange(m + ncap - 1))
    # e^{i j offset}: the phase j * offset is the q x of the sum, formed
    # directly, so it carries only the rounding of x itself.
    e = np.exp(1j * offset * np.arange(ncap))
    # Halved for j != 0 (the two halves of Re F, see _czt_real).
    pre = chirp[:ncap] * e
    pre[1:] *= 0.5
    pre_neg = np.conj(e)
    pre_neg *= chirp[:ncap]
    pre_neg *= 0.5
    v = np.conj(chirp)
    kernel = np.zeros(length, complex)
    kernel[:m + ncap - 1] = v                        # lags 0 .. m + ncap - 2
    kernel[length - ncap + 1:] = v[ncap - 1:0:-1]    # lags -(ncap - 1) .. -1
    kernel = sp_fft.fft(kernel, overwrite_x=True)
    post = chirp[:m].copy()
    for arr in (pre, pre_neg, kernel, post):
        arr.flags.writeable = False
    return length, ncap, pre, pre_neg, kernel, post


_czt_plan_cached = lru_cache(maxsize=64)(_czt_plan_build)


def _czt_real(a, theta, offset, m):
    """``Re sum_j a_j exp(i j (offset + k theta))`` for ``k < m`` (last axis).

    Two real results per complex transform: ``Re F_a = sum_{|j| < n}
    at_j e^{i j t}`` with ``at_j = a_j / 2``, ``at_{-j} = conj(a_j) / 2``
    (``at_0 = Re a_0``) is real, so rows ``a, b`` are summed together as
    ``at + i bt`` and read off as the real and imaginary parts.  Bluestein:
    ``j k = (j^2 + k^2 - (k - j)^2) / 2`` turns the sum into a convolution,
    done by FFT; the chirps come from :func:`_chirp`, so the result is
    accurate to ``~ eps log(n + m) sum |a|`` however large the grid
    (``scipy.signal.czt`` loses ``~ eps theta (n + m)^2`` instead).
    """
    shape, n = a.shape[:-1], a.shape[-1]
    a = a.reshape(-1, n)
    r = a.shape[0]
    length, ncap, pre, pre_neg, kernel, post = _czt_plan(float(theta),
                                                         float(offset), n, m)
    if r % 2:
        a = np.concatenate([a, np.zeros((1, n), complex)])
    A, Bb = a[0::2], a[1::2]
    o = ncap - 1                                     # index of j = 0
    U = np.zeros((A.shape[0], length), complex)
    U[:, o] = (A[:, 0].real + 1j * Bb[:, 0].real) * pre[0]
    U[:, o + 1:o + n] = (A[:, 1:] + 1j * Bb[:, 1:]) * pre[1:n]
    U[:, o - n + 1:o] = ((np.conj(A[:, 1:]) + 1j * np.conj(Bb[:, 1:]))
                         * pre_neg[1:n])[:, ::-1]
    F = sp_fft.fft(U, axis=-1, overwrite_x=True)
    F *= kernel
    G = sp_fft.ifft(F, axis=-1, overwrite_x=True)[:, o:o + m] * post
    out = np.empty((2 * G.shape[0], m))
    out[0::2], out[1::2] = G.real, G.imag
    return out[:r].reshape(shape + (m,))


def _period_sum(a, N):
    """``Re sum_j a_j exp(2 pi i j k / N)`` for ``k < N`` (one period of the
    trapezoid sum, ``x_k = k L / N``): the nodes folded modulo ``N``, one
    inverse FFT."""
    n = a.shape[-1]
    if n > N:
        pad = -n % N
        a = np.concatenate([a, np.zeros(a.shape[:-1] + (pad,), complex)], axis=-1)
        a = a.reshape(a.shape[:-1] + (-1, N)).sum(axis=-2)
    return sp_fft.ifft(a, n=N, axis=-1).real * N


def _sum(a, h, x, uniform):
    """Re sum_j a_j exp(i j h x) along the last axis, evaluated at x.

    ``a`` has shape (..., n); returns (..., len(x)).  Uniform ``x``: one
    accurate packed chirp-z transform (:func:`_czt_real`); otherwise (and
    for the rare grids whose chirp phases exceed the exact reduction of
    :func:`_chirp`) a direct sum, in blocks of ``x``.
    """
    n = a.shape[-1]
    if uniform:
        dx = (x[-1] - x[0]) / (x.size - 1)
        # The chirp reduction is exact while t k^2 / 2 pi < 2^30 (_chirp).
        if h * dx / 2 * (2 * n + x.size) ** 2 < 2 * math.pi * 2.0 ** 29:
            return _czt_real(a, h * dx, h * x[0], x.size)
    out = np.empty(a.shape[:-1] + (x.size,))
    mb = max(1, 2_000_000 // max(n, 1))
    qn = h * np.arange(n)
    for j in range(0, x.size, mb):
        E = np.exp(1j * np.outer(qn, x[j:j + mb]))
        out[..., j:j + mb] = (a @ E).real
    return out
