"""Nonlinear response to a strong localised load (Eq. discretemaster, all terms).

The linear theory (:mod:`dfcn.response`, Eq. linearh, Eq. responseform) is
the derivative of this at zero load; here the fusion terms are kept.  The
method, the accuracy contract and the findings are in docs/nonlinear.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np
from scipy.interpolate import CubicSpline

from . import _nonlinear as _nl
from ._checks import real_array, real_scalar
from .fixed import FixedPoint, fixed_point
from .response import GaussianLoad
from .spectrum import low_q, spectrum
from .star import Stress, as_star, stress

__all__ = ["nonlinear_response", "NonlinearResponse", "NonlinearProgress",
           "NonlinearSolveError"]


class NonlinearSolveError(RuntimeError):
    """The solve stopped (no convergence, or cancelled by the callback).

    Attributes
    ----------
    amplitude_reached : float
        Fraction of the load's amplitudes (0..1) at which a converged
        solution was last obtained.
    """

    def __init__(self, message, amplitude_reached):
        super().__init__(message)
        self.amplitude_reached = amplitude_reached


@dataclass(frozen=True)
class NonlinearProgress:
    """What the ``callback`` of :func:`nonlinear_response` receives.

    Attributes
    ----------
    stage : str
        ``"newton"`` (after a Newton step) or ``"grid"`` (a grid finished).
    amplitude : float
        Fraction of the load being solved for (continuation), 0..1.
    newton_iteration : int
    step : float
        Largest change of a density in the last Newton step.
    grid : tuple of int
        ``(N, K)``: points in x, intervals in z.
    """

    stage: str
    amplitude: float
    newton_iteration: int
    step: float
    grid: tuple


@dataclass(frozen=True)
class NonlinearResponse:
    """Nonlinear response of the slab to a :class:`~dfcn.GaussianLoad`.

    Attributes
    ----------
    x, z : ndarray
        The points asked for (1-D).
    P : ndarray, shape (6, len(z), len(x))
        Full chain densities (background included).
    sigma_zz, sigma_xx, sigma_xz : ndarray, shape (len(z), len(x))
        Full stresses (Eq. stresstensor), background included.
    background : Stress
        ``sigma*`` of the fixed point.
    error_estimate : ndarray, shape (len(z),)
        Estimated bound on ``max_x`` of the absolute error of the three
        stresses, relative to ``max_x |sigma - sigma*|`` at that depth (the
        largest of the three components, over the whole box): z
        discretisation (Richardson), x resolution (spectral tail), box
        width and bottom truncation, and the Newton tolerance.
    newton_iterations, linear_iterations : int
        Totals over all grids and continuation steps (GMRES iterations).
    continuation_steps : int
    amplitude_reached : float
        1.0 (a failure raises :class:`NonlinearSolveError`).
    fixed_point : FixedPoint
    load : GaussianLoad
    depth : float or None
        The slab depth (``None``: semi-infinite).
    computational_depth, box_width : float
        Depth ``Z`` of the computed slab and period ``L`` in x.
    grid : tuple of int
        ``(N, K)`` of the finest grid.
    """

    x: np.ndarray
    z: np.ndarray
    P: np.ndarray
    sigma_zz: np.ndarray
    sigma_xx: np.ndarray
    sigma_xz: np.ndarray
    background: Stress
    error_estimate: np.ndarray
    newton_iterations: int
    linear_iterations: int
    continuation_steps: int
    amplitude_reached: float
    fixed_point: FixedPoint
    load: GaussianLoad
    depth: Optional[float]
    computational_depth: float
    box_width: float
    grid: tuple

    def departure(self):
        """``sigma - sigma*`` as a :class:`Stress` (the perturbation)."""
        b = self.background
        return Stress(self.sigma_zz - b.sigma_zz, self.sigma_xx - b.sigma_xx,
                      self.sigma_xz - b.sigma_xz)


def _resolve_fixed(star, p, anisotropy, tilt, semi_infinite):
    if anisotropy is None:
        if tilt is not None:
            raise ValueError("tilt needs anisotropy (give anisotropy= and "
                             "tilt= instead of p)")
        if p is None:
            raise ValueError("give p (> 0, P1 at the fixed point) or "
                             "anisotropy (>= 0)")
        low = 1.0 if semi_infinite else 0.0
        p = real_scalar("p", p, low=low, low_open=True,
                        allowed="> 1 for the semi-infinite medium (depth="
                        "None; p <= 1 has no decaying response)"
                        if semi_infinite else "> 0")
        return fixed_point(star, p)
    if p is not None:
        raise ValueError("give either p or anisotropy (and tilt), not both")
    fp = fixed_point(star, anisotropy=anisotropy, tilt=tilt)
    if semi_infinite and fp.anisotropy == 0.0:
        raise ValueError("anisotropy must be > 0 for the semi-infinite "
                         "medium (A = 0 is isotropic: D infinite)")
    return fp


def _rates(fp, semi_infinite):
    """Peak slopes, diffusion constant and the slowest upward decay rate."""
    kw = dict(anisotropy=fp.anisotropy, tilt=fp.tilt)
    if not semi_infinite:
        return None
    lq = low_q(fp.star, **kw)
    c = max(abs(lq.c_plus), abs(lq.c_minus))
    D = max(lq.D_plus, lq.D_minus)
    q = np.concatenate([np.geomspace(1e-3, 1.0, 24), np.linspace(1.0, 40, 40)])
    k = spectrum(fp.star, q=q, **kw).real
    up = np.where(k > 1e-12, k, np.inf).min()
    return c, D, float(up)


def nonlinear_response(star, p, load, x, z, *, depth=None, rtol=1e-6,
                       anisotropy=None, tilt=None, callback=None,
                       max_points=2 ** 21):
    """Steady Eq. discretemaster under a Gaussian load, all nonlinear terms.

    Parameters
    ----------
    star : Star or str or float
    p : float or None
        ``P1`` of the unsheared fixed point (``> 1`` for ``depth=None``,
        ``> 0`` for a finite slab); ``None`` with ``anisotropy``.
    load : GaussianLoad
        At ``z = 0`` the entering chains carry ``P*_n + a_n exp(-(x/w)^2)``
        (absolute increments: the linear :func:`dfcn.response` is the
        derivative of this solution at ``a = 0``).
    x, z : array_like
        Points to report (1-D); ``0 <= z`` (``<= depth``).
    depth : float, optional
        Slab depth ``d``; upward chains enter at ``z = d`` with ``P*``.
        ``None``: the semi-infinite medium, truncated at a depth below
        ``max(z)`` where the upward decay of the truncation error keeps it
        inside ``rtol`` (included in ``error_estimate``).
    rtol : float
        Target of ``error_estimate``, in ``[1e-8, 1e-2]``.
    anisotropy, tilt : float, optional
        A general fixed point (see :func:`dfcn.fixed_point`).
    callback : callable, optional
        ``callback(NonlinearProgress)`` between Newton steps; returning
        ``False`` (or raising) stops the solve.
    max_points : int
        Budget of unknowns ``6 N (K + 1)`` of one grid.

    Returns
    -------
    NonlinearResponse

    Raises
    ------
    ValueError
        Bad input, e.g. an amplitude ``a_n < -P*_n`` (negative entering
        density).
    NonlinearSolveError
        No converged solution (says the amplitude fraction reached), or
        cancelled by ``callback``.

    Notes
    -----
    Fourier pseudo-spectral in x on a periodic box, the trapezoid rule in z
    on a graded mesh with Richardson extrapolation, Newton-GMRES with the
    linear theory about ``P*`` (Eq. linearh, exact per Fourier mode) as the
    preconditioner, continuation in the amplitude.  See docs/nonlinear.md.

    Examples
    --------
    >>> from dfcn import GaussianLoad
    >>> r = nonlinear_response("horizontal", 3.0, GaussianLoad.hhresponse(0.3),
    ...                        [0.0], [1.0], depth=2.0, rtol=1e-4)
    >>> bool(r.error_estimate[0] < 1e-4)
    True
    """
    star = as_star(star)
    if not isinstance(load, GaussianLoad):
        raise TypeError(f"load must be a GaussianLoad; got {type(load).__name__}")
    semi = depth is None
    if not semi:
        depth = real_scalar("depth", depth, low=0.0, high=1e4, low_open=True,
                            allowed="in (0, 1e4] (or None: semi-infinite)")
    rtol = real_scalar("rtol", rtol, low=1e-8, high=1e-2,
                       allowed="in [1e-8, 1e-2]")
    fp = _resolve_fixed(star, p, anisotropy, tilt, semi)
    a = load.top_amplitudes(star)
    for n, an in zip(star.top, a):
        if an < -fp.P[n]:
            raise ValueError(
                f"load amplitude a_{n} = {float(an)!r} makes the entering density "
                f"P*_{n} + a_{n} negative: a_{n} must be >= -P*_{n} = "
                f"{-float(fp.P[n])!r}")
    x = real_array("x", x, ndim=1, at_least_1d=True)
    z = real_array("z", z, ndim=1, at_least_1d=True, low=0.0)
    if not semi and z.max() > depth:
        raise ValueError(f"z must lie in [0, depth = {depth!r}]; got "
                         f"max(z) = {float(z.max())!r}")
    w = load.width
    amax = float(np.max(np.abs(a)))
    Pmax = float(np.max(fp.P)) + amax
    strength = amax / float(np.min(fp.P[list(star.top)]))

    # -- the box and the depth ------------------------------------------
    ln = math.log(10.0 / rtol)
    if semi:
        c, D, up = _rates(fp, True)
        zmax = max(float(z.max()), 3 * w)
        Z = zmax + ln / up
        spread = c * Z + 2.0 * math.sqrt(2 * D * Z * ln)
    else:
        Z = depth
        spread = 2.0 * Z
    half = max(float(np.max(np.abs(x))), 0.0) + spread + 2.0 * w * math.sqrt(ln) + 4.0
    half = max(half, float(np.max(np.abs(x))) + 1.0)
    L = 2.0 * half
    sharp = w / (math.sqrt(2.0) if strength > 0.1 else 1.0)
    dx = math.pi * sharp / (2.0 * math.sqrt(math.log(100.0 / rtol)))
    N = max(32, 2 ** int(math.ceil(math.log2(L / dx))))
    ell = min(0.5 * w, 0.5 / (1.0 + Pmax))
    zmap = _nl.ZMap(Z, min(max(Z / (32 * ell), 1.0), 400.0))

    counts = {"newton": 0, "linear": 0, "steps": 0}

    def report_for(grid):
        def report(t, reached, it, step):
            if callback is not None:
                res = callback(NonlinearProgress("newton", float(t), int(it),
                                                 float(step), grid))
                if res is False:
                    raise NonlinearSolveError(
                        "nonlinear_response cancelled by the callback at "
                        f"amplitude fraction {reached:.4g} (solving for "
                        f"{t:.4g})", float(reached))
        return report

    scale = max(amax, 1e-300)
    ntol = 1e-3 * rtol

    def solve(N, K, seed):
        disc = _nl.Discretisation(star, fp.P, a, w, L, N, zmap, K)
        report = report_for((N, K))
        u, t, ni, li, st = _nl.continuation(
            disc, tol=ntol, scale=scale, report=report,
            seed=None if seed is None else seed(disc))
        counts["newton"] += ni
        counts["linear"] += li
        counts["steps"] += st
        if t < 1.0:
            raise NonlinearSolveError(
                "nonlinear_response did not converge: continuation in the "
                f"amplitude reached {t:.4g} of the load (amplitudes "
                f"{dict(zip(star.top, (t * a).tolist()))}) on the grid "
                f"N = {N}, K = {K}", float(t))
        if callback is not None:
            if callback(NonlinearProgress("grid", 1.0, 0, 0.0, (N, K))) is False:
                raise NonlinearSolveError("nonlinear_response cancelled by "
                                          "the callback", 1.0)
        return disc, u

    def spline_seed(prev):
        pd, pu = prev
        cs = CubicSpline(pd.s, pu, axis=1)

        def seed(disc):
            v = cs(disc.s)
            if disc.N != pd.N:
                v = _fourier_resample(v, disc.N)
            return v
        return seed

    K = 32
    levels = [solve(N, K, None)]
    rich = []
    while True:
        levels.append(solve(N, 2 * K, spline_seed(levels[-1])))
        K *= 2
        rich.append(_richardson(*levels[-2:]))
        est, parts = _estimate(star, levels[-1], rich, zmap, z,
                               up if semi else None, ntol * scale)
        if np.max(est) <= rtol:
            break
        grow_x = np.max(parts["x"]) > 0.25 * rtol
        grow_z = np.max(parts["z"]) > 0.5 * rtol
        N2 = 2 * N if grow_x else N
        if 6 * N2 * (2 * K + 1) > max_points or not (grow_x or grow_z):
            break
        if grow_x:
            N = N2
            levels = [solve(N, K // 2, spline_seed(levels[-2]))]
            K //= 2
            rich = []
    disc_c, u_r = rich[-1]
    P = fp.P[:, None, None] + _evaluate(disc_c, u_r, zmap, x, z)
    sig = stress(star, P)
    fine = levels[-1]
    return NonlinearResponse(
        x=x, z=z, P=P, sigma_zz=sig.sigma_zz, sigma_xx=sig.sigma_xx,
        sigma_xz=sig.sigma_xz, background=fp.stress, error_estimate=est,
        newton_iterations=counts["newton"],
        linear_iterations=counts["linear"],
        continuation_steps=counts["steps"], amplitude_reached=1.0,
        fixed_point=fp, load=load, depth=None if semi else depth,
        computational_depth=Z, box_width=L, grid=(fine[0].N, fine[0].K))


def _fourier_resample(v, N):
    """Trigonometric interpolation of ``v`` (last axis periodic) onto ``N``."""
    n = v.shape[-1]
    V = np.fft.rfft(v, axis=-1)
    out = np.zeros(v.shape[:-1] + (N // 2 + 1,), dtype=complex)
    m = min(V.shape[-1], out.shape[-1]) - 1
    out[..., :m] = V[..., :m]
    return np.fft.irfft(out, n=N, axis=-1) * (N / n)


def _evaluate(disc, u, zmap, x, z):
    """``u`` on the nodes of ``disc`` -> the points ``(x, z)``: cubic spline
    in ``s``, trigonometric interpolation in x."""
    uz = CubicSpline(disc.s, u, axis=1)(zmap.s(z))
    U = np.fft.rfft(uz, axis=-1) / disc.N
    k = np.arange(U.shape[-1])
    wgt = np.where((k == 0) | ((disc.N % 2 == 0) & (k == disc.N // 2)), 1.0, 2.0)
    q = 2 * np.pi * k / disc.L
    phase = np.exp(1j * np.outer(q, x - disc.x[0]))
    return np.einsum("nzk,kx->nzx", U * wgt, phase).real


def _richardson(coarse, fine):
    """Richardson extrapolation of the trapezoid rule (error ``O(h^2)``,
    even expansion) on the coarse nodes: ``(disc, u)``."""
    (dc, uc), (_, uf) = coarse, fine
    return dc, uf[:, ::2] + (uf[:, ::2] - uc) / 3.0


def _at_z(level, zmap, z):
    d, u = level
    return CubicSpline(d.s, u, axis=1)(zmap.s(z))


def _estimate(star, fine, rich, zmap, z, up, newton_abs):
    """Error bound per depth of the last Richardson value ``rich[-1]``,
    relative to the peak of sigma - sigma* over the box.

    z: ``|R_k - R_{k-1}| / 4`` from the last two Richardson values (their
    asymptotic ratio is 16), or ``|u_2K - R|`` (the error of the plain fine
    solution, a bound) when only one exists.  x: the spectral tail of the
    top quarter of the Fourier modes.  Box: the perturbation at the edges
    of the period.  Bottom (semi-infinite): the perturbation near ``Z``
    decayed upward at the slowest rate ``up`` of the growing modes.
    """
    df, uf = fine
    r_z = _at_z(rich[-1], zmap, z)
    sr = stress(star, r_z)
    peak = np.max([np.max(np.abs(c), axis=-1) for c in sr], axis=0)
    peak = np.maximum(peak, 1e-300)
    if len(rich) > 1:
        other, factor = stress(star, _at_z(rich[-2], zmap, z)), 0.25
    else:
        other, factor = stress(star, _at_z(fine, zmap, z)), 1.0
    e_z = factor * np.max([np.max(np.abs(a - b), axis=-1)
                           for a, b in zip(sr, other)], axis=0) / peak
    U = np.abs(np.fft.rfft(r_z, axis=-1)) * 2.0 / df.N
    nq = U.shape[-1]
    e_x = np.max(np.sum(U[..., 3 * nq // 4:], axis=-1), axis=0) / peak
    edge = np.max(np.abs(r_z[..., [0, 1, -1]]), axis=(0, 2)) / peak
    est = e_z + e_x + edge + 10 * newton_abs / peak
    if up is not None:
        ubot = np.max(np.abs(uf[:, -max(2, df.K // 8):]))
        est = est + ubot * np.exp(-up * (zmap.Z - z)) / peak
    return est, {"z": e_z, "x": e_x}
