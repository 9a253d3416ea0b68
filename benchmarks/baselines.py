"""The straightforward methods dfcn is measured against.

Each is what a researcher would write first from the paper, on the same
equations and inputs as the dfcn solver it is compared with:

* :func:`slab_solve_bvp` - ``scipy.integrate.solve_bvp`` on Eq. hp13
  (horizontal star, symmetric entering densities), unknowns ``(P1, P3)``,
  ``G = P1 + P3`` evaluated from the state, boundary conditions
  ``P1(0) = a``, ``P3(d) = b``; a uniform initial mesh of 101 nodes, the
  constant initial guess ``(a, b)``, no analytic Jacobian, ``max_nodes``
  raised to 1e5 (the default 1000 fails at once for deep slabs).
* :func:`spectrum_eig_loop` - the reduced matrix ``M(q)`` of Eq. linearh
  from :func:`dfcn.linear.fourier_operator` (built once, batched: that part
  is not what is being compared), then a Python loop of
  ``numpy.linalg.eigvals`` over ``q`` (the eigenvalue-only form of
  ``numpy.linalg.eig``, i.e. the faster of the two).
* :func:`response_paper_recipe` - the recipe of Sec. 4 (Fig. hhresponse):
  ``q = (n - 1/2) dq`` with ``dq = 0.01``, ``n = 1..1000``, one
  ``numpy.linalg.eig`` per ``q`` in a loop, the decaying pair combined to
  meet the load on the entering directions, and a direct (vectorised over
  ``x``) cosine/sine sum over ``q`` for each of the six components.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.integrate import solve_bvp

from dfcn import fixed_point, stress
from dfcn.linear import fourier_operator

SQRT3 = np.sqrt(3.0)


class BaselineSlab(NamedTuple):
    """solve_bvp result on the evaluation grid."""

    z: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    P3: np.ndarray
    success: bool
    message: str
    nodes: int


def _hp13(z, y):
    P1, P3 = y
    G = P1 + P3
    r = 2 * G / ((1 + G) * SQRT3) * (1 - P1 * P3)
    return np.vstack([r, -r])


def slab_solve_bvp(a, b, d, z, *, tol=1e-8, max_nodes=100_000, n_mesh=101):
    """Eq. hp13 with ``P1(0) = a``, ``P3(d) = b`` by ``solve_bvp``.

    Returns
    -------
    BaselineSlab
        ``P2`` from Eq. hp2.  ``success`` is solve_bvp's own flag; a run
        that raises or returns non-finite values counts as a failure.
    """
    mesh = np.linspace(0.0, d, n_mesh)
    guess = np.vstack([np.full(n_mesh, float(a)), np.full(n_mesh, float(b))])

    def bc(ya, yb):
        return np.array([ya[0] - a, yb[1] - b])

    nan = np.full(np.shape(z), np.nan)
    with np.errstate(all="ignore"):
        try:
            sol = solve_bvp(_hp13, bc, mesh, guess, tol=tol,
                            max_nodes=max_nodes)
        except (ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
            return BaselineSlab(z, nan, nan, nan, False, f"raised {exc!r}", 0)
        P1, P3 = sol.sol(z)
        G = P1 + P3
        P2 = (G + P1 * P3) / (1 + G)
    ok = bool(sol.success and np.all(np.isfinite(P1)) and np.all(np.isfinite(P3)))
    return BaselineSlab(z, P1, P2, P3, ok, str(sol.message), int(sol.x.size))


def spectrum_eig_loop(star, p, q):
    """Eigenvalues of M(q), one ``numpy.linalg.eigvals`` per wavenumber.

    Rows sorted by real part, then imaginary part (as ``dfcn.spectrum``).
    """
    op = fourier_operator(fixed_point(star, p), q)
    out = np.empty(op.M.shape[:2], dtype=complex)
    for i in range(op.q.size):
        w = np.linalg.eigvals(op.M[i])
        out[i] = w[np.lexsort((w.imag, w.real))]
    return out


class BaselineResponse(NamedTuple):
    x: np.ndarray
    z: float
    P: np.ndarray           # (6, nx) perturbation densities
    sigma_zz: np.ndarray
    sigma_xx: np.ndarray
    sigma_xz: np.ndarray


def response_paper_recipe(star, p, amplitudes, width, x, z, *, dq=0.01,
                          nq=1000):
    """The paper's fixed-grid response at one depth (Sec. 4).

    Parameters
    ----------
    star : Star
    p : float
        Fixed point ``fixed_point(star, p)``.
    amplitudes : mapping
        ``{top direction: amplitude}`` of the Gaussian load
        ``amplitude * exp(-(x / width)^2)`` (other entering directions 0).
    width : float
        Gaussian width (``sqrt(0.4)`` gives the paper's ``exp(-q^2/10)``).
    x : array_like
    z : float

    Notes
    -----
    ``p(x, z) = (dq / pi) sum_q Re[exp(i q x) Q(q, z)]``, the midpoint rule
    for ``(1/pi) Re int_0^inf`` (Eq. responseform), with ``Q(q, z) =
    V diag(exp(kappa z)) c`` and ``V_top c = w sqrt(pi) exp(-q^2 w^2/4)
    amplitudes``.  The constant ``w sqrt(pi)`` only normalises the sum to the
    load's amplitude at ``z = 0``.
    """
    x = np.asarray(x, dtype=float)
    fp = fixed_point(star, p)
    q = (np.arange(1, nq + 1) - 0.5) * dq
    op = fourier_operator(fp, q)
    top = list(star.top)
    rows = [int(np.flatnonzero(op.active == n)[0]) for n in top]
    amp = np.array([float(amplitudes.get(n, 0.0)) for n in top])
    Q = np.empty((q.size, 6), dtype=complex)
    for i in range(q.size):
        kap, V = np.linalg.eig(op.M[i])
        dec = np.flatnonzero(kap.real < 0)
        if dec.size != len(top):
            raise RuntimeError(f"{dec.size} decaying modes at q = {q[i]}")
        F = width * np.sqrt(np.pi) * np.exp(-(q[i] * width) ** 2 / 4)
        c = np.linalg.solve(V[rows][:, dec], F * amp)
        Q[i] = op.lift[i] @ (V[:, dec] @ (c * np.exp(kap[dec] * z)))
    qx = np.outer(x, q)
    P = (dq / np.pi) * (np.cos(qx) @ Q.real - np.sin(qx) @ Q.imag).T
    s = stress(star, P)
    return BaselineResponse(x, float(z), P, s.sigma_zz, s.sigma_xx, s.sigma_xz)
