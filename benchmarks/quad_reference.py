"""An independent double-precision reference of the response (Eq. responseform).

The decaying modes come from the generalised eigenproblem
``(J - i q S) v = kappa C v`` (scipy.linalg.eig, the infinite eigenvalues of
the singular ``C`` dropped; not dfcn.linear or dfcn.spectrum), integrated by
QUADPACK-style adaptive Gauss-Kronrod (scipy.integrate.quad_vec, tolerance
1e-12) on panels graded geometrically from ``q_low`` to the load's cut-off,
and an 8-point Gauss rule on ``[0, q_low]``.  It holds down to the isotropic
point ``p = 1``.  One definition serves the tests
(``tests/test_response_isotropic.py``) and the benchmark
(``benchmarks/bench_isotropic.py``).
"""

import math

import numpy as np
import scipy.linalg as sla
from scipy.integrate import quad_vec

from dfcn.response import slow_branches
from dfcn.star import boltzmann_jacobian

__all__ = ["q_low", "response_quadrature"]


def q_low(p, star):
    """Upper end of the first (plain Gauss) panel: ``min(1e-4, 1e-3 c / D)``,
    far below the scale ``c / D`` where the slow pair changes shape."""
    if p == 1.0:
        return 1e-4
    c, D = slow_branches(star, p)
    return min(1e-4, 1e-3 * float(np.abs(c).min() / D.max()))


def response_quadrature(fp, load, x, z, q_low):
    """(sigma_zz, sigma_xx, sigma_xz) at the points ``x`` (shape (3, nx)) and
    depth ``z``, by adaptive quadrature of Eq. responseform over
    ``q in [0, q_max]``."""
    star = fp.star
    J = boltzmann_jacobian(fp.P)
    C = np.diag(star.vz)
    S = np.diag(star.vx)
    top = list(star.top)
    a = load.top_amplitudes(star)
    w = load.width
    wts = np.stack([star.vz ** 2, star.vx ** 2, star.vx * star.vz])
    x = np.atleast_1d(np.asarray(x, dtype=float))

    def stresses(q):
        k, V = sla.eig(J - 1j * q * S, C)
        fin = np.isfinite(k)
        k, V = k[fin], V[:, fin]
        sel = np.argsort(k.real)[:len(top)]
        g = a * w * math.sqrt(math.pi) * math.exp(-(q * w) ** 2 / 4)
        c = np.linalg.solve(V[top][:, sel], g)
        Q = V[:, sel] @ (np.exp(k[sel] * z) * c)
        return (np.exp(1j * q * x)[None] * (wts @ Q)[:, None]).real / np.pi

    # Beyond: the load's transform times the slowest large-q decay
    # exp(-2 z) (the large-q rate is >= 2 here) below 1e-15 of the peak.
    q_max = max(2 * math.sqrt(max(1.0, 36.0 - 2.0 * z)) / w,
                40.0 / max(z, 1e-3) + 4.0)
    q_max = min(q_max, 12.0 / w)
    # [0, q_low]: the integrand is analytic there (q_low << c / D), and a
    # plain 8-point Gauss rule keeps the nodes off q ~ 0, where the
    # near-degenerate slow roots make each solve noisy.
    t, wt = np.polynomial.legendre.leggauss(8)
    out = sum(wi * q_low / 2 * stresses(q_low / 2 * (ti + 1))
              for ti, wi in zip(t, wt))
    edges = np.geomspace(q_low, q_max, 40)
    for lo, hi in zip(edges[:-1], edges[1:]):
        out += quad_vec(stresses, lo, hi, epsabs=1e-14, epsrel=1e-12)[0]
    return out
