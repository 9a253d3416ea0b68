"""The response close to and at the isotropic point (p -> 1, p = 1).

Independent reference: the decaying modes from the generalised eigenproblem
``(J - i q S) v = kappa C v`` (scipy.linalg.eig, infinite eigenvalues of the
singular ``C`` dropped; not dfcn.linear / dfcn.spectrum), integrated by
QUADPACK (scipy.integrate.quad, tolerance 1e-12) on panels graded
geometrically from ``1e-3 c / D`` (``1e-9`` at ``p = 1``) to the load's cut-off.
"""

import math

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import quad

from dfcn.fixed import fixed_point
from dfcn.response import (GaussianLoad, ResponseSolver, asymptotic_response,
                           response, slow_branches)
from dfcn.star import boltzmann_jacobian

HH = GaussianLoad.hhresponse()
V0 = GaussianLoad.vertical_p0()
V15 = GaussianLoad.vertical_p1p5()


def _quad_reference(fp, load, x, z, q_low):
    """(sigma_zz, sigma_xx, sigma_xz) at (x, z), by adaptive quadrature of
    Eq. responseform over q in [0, q_max] (module docstring)."""
    star = fp.star
    J = boltzmann_jacobian(fp.P)
    C = np.diag(star.vz)
    S = np.diag(star.vx)
    top = list(star.top)
    a = load.top_amplitudes(star)
    w = load.width
    wts = np.stack([star.vz ** 2, star.vx ** 2, star.vx * star.vz])

    def stresses(q):
        k, V = sla.eig(J - 1j * q * S, C)
        fin = np.isfinite(k)
        k, V = k[fin], V[:, fin]
        sel = np.argsort(k.real)[:len(top)]
        g = a * w * math.sqrt(math.pi) * math.exp(-(q * w) ** 2 / 4)
        c = np.linalg.solve(V[top][:, sel], g)
        Q = V[:, sel] @ (np.exp(k[sel] * z) * c)
        return (np.exp(1j * q * x) * (wts @ Q)).real / np.pi

    # Beyond: the load's transform times the slowest large-q decay
    # exp(-2 z) (the large-q rate is >= 2 here) below 1e-15 of the peak.
    q_max = max(2 * math.sqrt(max(1.0, 36.0 - 2.0 * z)) / w, 40.0 / max(z, 1e-3) + 4.0)
    q_max = min(q_max, 2 * math.sqrt(36.0) / w)
    edges = np.r_[0.0, np.geomspace(q_low, q_max, 60)]
    out = np.zeros(3)
    for lo, hi in zip(edges[:-1], edges[1:]):
        for i in range(3):
            out[i] += quad(lambda q: stresses(q)[i], lo, hi, epsabs=1e-14,
                           epsrel=1e-12, limit=200)[0]
    return out


def _q_low(p, star):
    if p == 1.0:
        return 1e-9
    c, D = slow_branches(star, p)
    return 1e-3 * float(np.abs(c).min() / D.max())
