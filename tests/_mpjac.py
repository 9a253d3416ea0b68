"""The Jacobian of Eq. discretemaster in mpmath, for the independent
high-precision references of the spectrum and response tests."""

import mpmath as mp


def mp_jacobian(P):
    """``J_nm = dR_n / dP_m`` at the six densities ``P`` (mp numbers), as
    an ``mp.matrix``; Eq. discretemaster, written out from the paper (not
    from :func:`dfcn.boltzmann_jacobian`)."""
    J = mp.matrix(6, 6)
    for n in range(6):
        a, b, c, d = (n + 1) % 6, (n - 1) % 6, (n + 2) % 6, (n - 2) % 6
        J[n, n] += -1 - P[c] - P[d]
        J[n, a] += 1 + P[b]
        J[n, b] += 1 + P[a]
        J[n, c] -= P[n]
        J[n, d] -= P[n]
    return J
