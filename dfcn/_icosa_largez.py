"""Large-depth form of the 3D icosahedral response (engine).

At large depth only ``|q| ~ z^-1/2`` matter; there the ten decaying modes
are the four fast ones (gone like ``exp(-8 z)`` and faster) and the six slow
branches ``kappa_k = c_k(a) q + d_k(a) q^2`` of :func:`icosa_low_q` acting
on the charges ``phi0`` of ``Q(0) = X phi0 + fast``.  With ``B1(a) = A
diag(c) A^-1`` (``c_k = i gamma_k``) and ``d_k = (A^-1 B2 A)_kk``
(:func:`._icosa_modes.slow_operators`), in polar coordinates
``q = q (cos a, sin a)``:

    p(r, z) ~ (2 pi)^-2 int_0^2pi da sum_k U_k(a) F(u_k, beta_k),
    U_k = X A_k (A^-1 phi0)_k,  u_k = r . e_a + gamma_k z,
    beta_k = w^2 / 4 - d_k z,
    F(u, beta) = int_0^inf q exp(i q u - beta q^2) dq
               = (1 + i sqrt(pi) t w(t)) / (2 beta),  t = u / (2 sqrt(beta)),

``w`` the Faddeeva function (the load's exact transform ``exp(-q^2 w^2/4)``
is kept in ``beta``; it is ``o(1)`` of ``-d z`` as ``z -> inf``).  The azimuthal integral is the periodic
trapezoid rule (spectrally accurate), over half the circle using
``integrand(a + pi) = conj(integrand(a))``; its error is estimated by the
sum on every other node.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import wofz

from . import _icosa_modes as modes

_MAX_AZ = 1 << 15


def slow_data(fp, azimuths):
    """``gamma`` (na, 6), ``d`` (na, 6) and the mode matrices
    ``(X A)`` (na, 20, 6), ``A^-1`` (na, 6, 6) at the azimuths."""
    X, _, B1, B2 = modes.slow_operators(fp, azimuths)
    c, A = np.linalg.eig(B1)
    Ai = np.linalg.inv(A)
    d = np.einsum("akl,alm,amk->ak", Ai, B2, A)
    return c.imag, d, np.einsum("nl,alk->ank", X, A), Ai


def _kernel(u, beta):
    """``int_0^inf q exp(i q u - beta q^2) dq`` (Re beta > 0)."""
    sb = np.sqrt(beta)
    t = u / (2 * sb)
    return (1 + 1j * math.sqrt(math.pi) * t * wofz(t)) / (2 * beta)


def _sum(fp, W, phi0, width, x, y, z, na):
    """Trapezoid sums with ``na`` and ``na/2`` nodes: (nrow, ny, nx) each.

    The nodes are offset by half a step: two slow branches cross at
    ``a = pi/2`` (and its images), where the eigenvectors of ``B1`` are not
    defined; off it they are analytic and so is the integrand."""
    a = (np.arange(na // 2) + 0.5) * (2 * np.pi / na)
    gamma, d, XA, Ai = slow_data(fp, a)
    U = np.einsum("rn,ank,ak->akr", W, XA, Ai @ phi0)         # (na/2, 6, nrow)
    beta = width * width / 4 - d * z
    out = np.zeros((2, W.shape[0], y.size, x.size))
    per = max(1, 2_000_000 // (6 * x.size * y.size))
    for s in range(0, a.size, per):
        sl = slice(s, s + per)
        u = (np.cos(a[sl])[:, None, None] * x[None, None, :]
             + np.sin(a[sl])[:, None, None] * y[None, :, None])   # (b, ny, nx)
        K = _kernel(u[:, None] + (gamma[sl] * z)[:, :, None, None],
                    beta[sl][:, :, None, None])                   # (b, 6, ny, nx)
        term = np.einsum("bkr,bkyx->bryx", U[sl], K).real
        even = (np.arange(a.size)[sl] % 2 == 0)
        out[0] += term.sum(axis=0)
        out[1] += 2 * term[even].sum(axis=0)
    return out * (2 * (2 * np.pi / na) / (4 * np.pi ** 2))


def large_depth(fp, W, phi0, width, x, y, z, rtol):
    """The large-depth fields (nrow, nz, ny, nx) and the azimuthal
    quadrature error (absolute, of row 0) per depth."""
    _, d, _, _ = slow_data(fp, (np.arange(36) + 0.5) * (np.pi / 36))
    D_min = float((-d.real).min())
    rmax = float(np.hypot(np.abs(x).max(), np.abs(y).max()))
    out = np.empty((W.shape[0], z.size, y.size, x.size))
    err = np.empty(z.size)
    for iz, zz in enumerate(z):
        na = 4 * math.ceil((64 + 8 * rmax / math.sqrt(D_min * zz)) / 4)
        while True:
            f, f2 = _sum(fp, W, phi0, width, x, y, zz, na)
            e = float(np.abs(f[0] - f2[0]).max())
            if e <= 0.1 * rtol * np.abs(f[0]).max() or na >= _MAX_AZ:
                break
            na *= 2
        out[:, iz], err[iz] = f, e
    return out, err
