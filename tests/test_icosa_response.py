"""Tests of the 3D icosahedral response (dfcn.icosa_response)."""

import math

import numpy as np
import pytest
import scipy.linalg as sl
from scipy import integrate

from dfcn import _icosa_modes
from dfcn._icosa_largez import _kernel
from dfcn.icosa import icosa_boltzmann_jacobian, icosa_fixed_point, icosa_star
from dfcn.icosa_response import (GaussianLoad3D, IcosaResponseSolver,
                                 icosa_large_depth, icosa_response)

ST = icosa_star()
FP2 = icosa_fixed_point(2.0)
LOAD = GaussianLoad3D({0: 1.0, 2: 0.5}, 2.0)
# A member of the six-dimensional fixed set off the symmetric lines (no
# rotation or mirror symmetry; p = 1.94).
GENERAL = np.array([0.3, -0.2, 5.37, 0.3, 0.2, -0.1])


# ---------------------------------------------------------------- references

def _decaying_schur(fp, qx, qy):
    """Decaying invariant subspace of M(q) by the sorted complex Schur form
    (no eigenvectors, no selection by sorting eigenvalues): (Z1, T11)."""
    J = icosa_boltzmann_jacobian(fp.P)
    M = (J - 1j * np.diag(qx * ST.vectors[:, 0] + qy * ST.vectors[:, 1])) / ST.sz[:, None]
    T, Z, sdim = sl.schur(M, output="complex", sort="lhp")
    assert sdim == 10
    return Z[:, :10], T[:10, :10]


def _Q_schur(fp, amps, width, qx, qy, z, weights):
    """``weights . Q(q, z)``: the decaying solution fitted to the load."""
    Z1, T11 = _decaying_schur(fp, qx, qy)
    g = math.pi * width ** 2 * math.exp(-(qx * qx + qy * qy) * width ** 2 / 4) * amps
    return weights @ (Z1 @ (sl.expm(T11 * z) @ np.linalg.solve(Z1[:10], g)))


def polar_reference(fp, load, x, y, z, *, qmax, panels, nodes, na):
    """sigma_zz at the points (x_i, y_i): Gauss-Legendre panels in |q| times
    the periodic trapezoid rule in the azimuth (half the circle, the other
    half by conjugation), modes from :func:`_Q_schur`.  Shares nothing with
    the Cartesian grid, its step and cut-off logic or its mode selection."""
    t, wt = np.polynomial.legendre.leggauss(nodes)
    edges = np.linspace(0.0, qmax, panels + 1)
    qs = np.concatenate([0.5 * (b - a) * t + 0.5 * (a + b)
                         for a, b in zip(edges[:-1], edges[1:])])
    ws = np.concatenate([0.5 * (b - a) * wt for a, b in zip(edges[:-1], edges[1:])])
    az = np.arange(na // 2) * 2 * np.pi / na
    amps = load.top_amplitudes()
    wz = ST.vectors[:, 2] ** 2
    out = np.zeros(len(x))
    for q, wq in zip(qs, ws):
        for a in az:
            qx, qy = q * math.cos(a), q * math.sin(a)
            S = _Q_schur(fp, amps, load.width, qx, qy, z, wz)
            out += 2 * (wq * q * (2 * np.pi / na) / (4 * np.pi ** 2) * S
                        * np.exp(1j * (qx * np.asarray(x) + qy * np.asarray(y)))).real
    return out


# Polar reference values (recomputed by test_reference_values, slow):
# FP2, LOAD, z = 1 at the points (x_i, y_i) below.
REF_X = np.array([0.0, 1.5, -2.0])
REF_Y = np.array([0.0, 0.7, 2.5])
REF_SZZ = np.array([1.135608431884722, 0.6812924709465038, 0.09001979618529425])


@pytest.mark.slow
def test_reference_values():
    ref = polar_reference(FP2, LOAD, REF_X, REF_Y, 1.0, qmax=6.0, panels=6,
                          nodes=12, na=48)
    np.testing.assert_allclose(ref, REF_SZZ, rtol=0, atol=2e-12)


# ---------------------------------------------------------------- the load

def test_load_validation():
    with pytest.raises(ValueError, match="upward"):
        GaussianLoad3D({12: 1.0}, 1.0)
    with pytest.raises(ValueError, match="0..9"):
        GaussianLoad3D({20: 1.0}, 1.0)
    with pytest.raises(ValueError, match="0..9"):
        GaussianLoad3D({-1: 1.0}, 1.0)
    with pytest.raises(ValueError, match="nonzero"):
        GaussianLoad3D({0: 0.0}, 1.0)
    with pytest.raises(ValueError, match="nonzero"):
        GaussianLoad3D({}, 1.0)
    with pytest.raises(ValueError, match="width"):
        GaussianLoad3D({0: 1.0}, 0.0)
    with pytest.raises(ValueError, match="width"):
        GaussianLoad3D({0: 1.0}, -1.0)
    with pytest.raises(ValueError, match="amplitudes"):
        GaussianLoad3D({0: float("nan")}, 1.0)
    with pytest.raises(ValueError, match="keys"):
        GaussianLoad3D({True: 1.0}, 1.0)
    with pytest.raises(TypeError, match="mapping"):
        GaussianLoad3D(3.0, 1.0)
    load = GaussianLoad3D({0: 1.0, 4: 2.0}, 0.5)
    assert load == GaussianLoad3D({4: 2.0, 0: 1.0}, 0.5)
    assert math.isclose(load.injected_force,
                        math.pi * 0.25 * (1.0 + 2.0 / 9.0), rel_tol=1e-14)
    prof = load.profile([0.0, 0.5], [0.0])
    assert prof.shape == (20, 1, 2)
    assert prof[4, 0, 1] == pytest.approx(2.0 * math.exp(-1.0), rel=1e-15)
    assert np.all(prof[10:] == 0)


def test_response_bad_input():
    x = [0.0]
    with pytest.raises(ValueError, match="fixed_point"):
        icosa_response(1.0, LOAD, x, x, [1.0])
    with pytest.raises(ValueError, match="fixed_point"):
        icosa_response(0.5, LOAD, x, x, [1.0])
    with pytest.raises(TypeError, match="fixed_point"):
        icosa_response("2", LOAD, x, x, [1.0])
    with pytest.raises(TypeError, match="load"):
        icosa_response(2.0, {0: 1.0}, x, x, [1.0])
    with pytest.raises(ValueError, match="z"):
        icosa_response(2.0, LOAD, x, x, [-1.0])
    with pytest.raises(ValueError, match="rtol"):
        icosa_response(2.0, LOAD, x, x, [1.0], rtol=1e-14)
    with pytest.raises(ValueError, match="fields"):
        icosa_response(2.0, LOAD, x, x, [1.0], fields="P")
    with pytest.raises(ValueError, match="x"):
        icosa_response(2.0, LOAD, [[0.0]], x, [1.0])
    with pytest.raises(ValueError, match="y"):
        icosa_response(2.0, LOAD, x, [np.inf], [1.0])
    # p < 1 given as a fixed point: the upward chains dominate.
    with pytest.raises(ValueError, match="decaying"):
        icosa_response(icosa_fixed_point(0.5), LOAD, x, x, [1.0])
    # The isotropic point: the zero eigenvalue is defective.
    with pytest.raises(ValueError, match="semisimple"):
        icosa_response(icosa_fixed_point(1.0), LOAD, x, x, [1.0])
    with pytest.raises(ValueError, match="form"):
        icosa_large_depth(2.0, LOAD, x, x, [1.0], form="gauss")
    with pytest.raises(ValueError, match="z"):
        icosa_large_depth(2.0, LOAD, x, x, [0.0])


# ---------------------------------------------------------------- accuracy

def test_spot_values_and_estimates_against_polar_reference():
    for rtol in (1e-2, 1e-4, 1e-9):
        res = icosa_response(FP2, LOAD, REF_X, REF_Y, [1.0], rtol=rtol)
        got = np.diag(res.sigma_zz[0])
        # max |sigma_zz| at z = 1 is at the origin (the first point).
        err = np.abs(got - REF_SZZ).max() / abs(REF_SZZ[0])
        assert res.error_estimate[0] <= rtol
        assert err <= res.error_estimate[0] + 5e-12, (rtol, err)
    assert err < 1e-10


@pytest.mark.parametrize("p", [1.1, 20.0], ids=["near isotropic", "large p"])
def test_estimate_bounds_error_hard_cases(p):
    """Near p = 1 (D large, long slow tails) and at large p the coarse
    estimate still bounds the error (truth: the solver at rtol 1e-8, itself
    validated against the polar reference above)."""
    load = GaussianLoad3D({0: 1.0, 5: 0.3}, 2.0)
    x = np.linspace(-6, 6, 13)
    coarse = icosa_response(p, load, x, x, [0.5], rtol=1e-3)
    fine = icosa_response(p, load, x, x, [0.5], rtol=1e-8)
    assert fine.error_estimate[0] < 1e-8
    err = np.abs(coarse.sigma_zz - fine.sigma_zz).max() / np.abs(fine.sigma_zz).max()
    assert err <= coarse.error_estimate[0] <= 1e-3
    assert np.all(np.isfinite(fine.sigma_zz))


def test_decaying_modes_against_schur():
    """The engine's Q(q, z) at single wavevectors against the sorted Schur
    form (another algorithm for the decaying subspace)."""
    from dfcn._icosa_grid import GridSolver
    fp = icosa_fixed_point(log_P=ST.charges @ GENERAL)
    a = LOAD.top_amplitudes()
    solver = GridSolver(fp, a, LOAD.width, 1e-6, "stress")
    W = solver.W
    for qx, qy, z in [(0.3, -0.1, 0.7), (1e-3, 2e-3, 5.0), (2.5, 1.0, 0.2)]:
        kappa, C = solver._coeffs(*solver._modes(np.r_[qx], np.r_[qy]))
        got = C[0] @ np.exp(kappa[0] * z)
        want = _Q_schur(fp, a, LOAD.width, qx, qy, z, W)
        np.testing.assert_allclose(got, want, rtol=0,
                                   atol=1e-11 * np.abs(want).max())


def _plane_integral(f, x, y):
    return integrate.trapezoid(integrate.trapezoid(f, x, axis=-1), y, axis=-1)


@pytest.mark.parametrize("fp", [
    FP2,
    icosa_fixed_point(log_P=ST.charges @ GENERAL),
], ids=["p=2", "general member"])
def test_force_balance(fp):
    """int sigma_zz, sigma_xz, sigma_yz dx dy at every depth = the exact
    q = 0 values (force balance; the window covers the response)."""
    x = np.linspace(-15, 15, 61)
    z = np.array([0.0, 1.0, 2.5])
    res = icosa_response(fp, LOAD, x, x, z, rtol=1e-6, fields="stress")
    assert np.all(res.error_estimate <= 1e-6)
    for field, force in ((res.sigma_zz, res.force_z), (res.sigma_xz, res.force_x),
                         (res.sigma_yz, res.force_y)):
        total = _plane_integral(field, x, x)
        np.testing.assert_allclose(total, force, rtol=0,
                                   atol=2e-6 * abs(res.force_z))
    assert abs(res.force_x) > 1e-2 * res.force_z     # a tilted load pushes sideways


def test_boundary_condition_met():
    """At z = 0 the ten entering densities are the load itself."""
    x = np.linspace(-5, 5, 11)
    res = icosa_response(FP2, LOAD, x, x[::2], [0.0], rtol=1e-7, fields="all")
    prof = LOAD.profile(x, x[::2])
    np.testing.assert_allclose(res.P[:10, 0], prof[:10], rtol=0, atol=1e-7)
    # the outgoing chains answer (they are not zero)
    assert np.abs(res.P[10:, 0]).max() > 1e-3
    # stresses are the weighted sums of the densities
    np.testing.assert_allclose(res.sigma_zz, np.tensordot(ST.sz ** 2, res.P, 1),
                               rtol=0, atol=1e-12)


@pytest.mark.parametrize("fp", [FP2, icosa_fixed_point(1.5, beta=2.0)],
                         ids=["log-linear p=2", "paper beta=2, p=1.5"])
def test_three_fold_symmetry(fp):
    r, t = 2.0, 0.35
    ang = t + np.array([0.0, 2 * np.pi / 3, 4 * np.pi / 3])
    px, py = r * np.cos(ang), r * np.sin(ang)
    loads = [(GaussianLoad3D({0: 1.0}, 2.0), True),
             (GaussianLoad3D({1: 1.0}, 2.0), False)]
    if fp is FP2:
        loads.append((GaussianLoad3D({1: 1.0, 2: 1.0, 3: 1.0}, 2.0), True))
    for load, symmetric in loads:
        res = icosa_response(fp, load, px, py, [1.0], rtol=1e-5)
        vals = np.diag(res.sigma_zz[0])
        spread = np.ptp(vals) / np.abs(vals).max()
        if symmetric:
            assert spread < 2e-5, spread
        else:
            assert spread > 1e-2, spread


def test_solver_reuses_eigen_data():
    x = np.linspace(-4, 4, 9)
    solver = IcosaResponseSolver(FP2, LOAD, rtol=1e-5)
    first = solver.evaluate(x, x, [1.0])
    again = solver.evaluate(x, x, [1.0, 1.3])
    assert again.n_eigen_solves == first.n_eigen_solves
    np.testing.assert_array_equal(again.sigma_zz[0], first.sigma_zz[0])
    one = icosa_response(FP2, LOAD, x, x, [1.3], rtol=1e-5)
    np.testing.assert_allclose(again.sigma_zz[1], one.sigma_zz[0], rtol=0,
                               atol=1e-5 * np.abs(one.sigma_zz).max())


def test_mirror_shortcut_matches_general(monkeypatch):
    """The eigen-data at (qx, -qy) by permutation = solved directly."""
    x = np.linspace(-3, 3, 7)
    load = GaussianLoad3D({1: 1.0, 5: -0.4}, 2.0)
    a = icosa_response(FP2, load, x, x + 0.3, [0.0, 1.0], rtol=1e-4)
    monkeypatch.setattr(_icosa_modes, "symmetry_permutations", lambda fp: {})
    b = icosa_response(FP2, load, x, x + 0.3, [0.0, 1.0], rtol=1e-4)
    assert b.n_eigen_solves > 1.5 * a.n_eigen_solves
    np.testing.assert_allclose(a.sigma_zz, b.sigma_zz, rtol=0,
                               atol=1e-11 * np.abs(a.sigma_zz).max())


def test_fourier_slice():
    """2D-like check: int sigma_zz dy is the 1D transform of the qy = 0
    line, (1/pi) Re int_0^inf S(qx, 0, z) exp(i qx x) dqx, done by adaptive
    quadrature with Schur modes (independent of the 2D grid, its symmetry
    shortcuts and its error control)."""
    z = 1.2
    y = np.linspace(-16, 16, 65)
    x = np.array([-1.0, 0.0, 2.0])
    res = icosa_response(FP2, LOAD, x, y, [z], rtol=1e-6)
    line = integrate.trapezoid(res.sigma_zz[0], y, axis=0)
    amps, wz = LOAD.top_amplitudes(), ST.vectors[:, 2] ** 2
    for xi, got in zip(x, line):
        f = lambda q: (_Q_schur(FP2, amps, LOAD.width, q, 0.0, z, wz)
                       * np.exp(1j * q * xi)).real / np.pi
        want, _ = integrate.quad(f, 0.0, 12.0, epsabs=1e-12, limit=200)
        assert abs(got - want) < 1e-6 * res.force_z, (xi, got, want)


# ---------------------------------------------------------------- large depth

def test_slow_operators_match_icosa_low_q():
    from dfcn._icosa_largez import slow_data
    from dfcn.icosa import icosa_low_q
    for fp in (FP2, icosa_fixed_point(log_P=ST.charges @ GENERAL)):
        for a in (0.3, 1.0, 2.5):
            gamma, d, _, _ = slow_data(fp, [a])
            lq = icosa_low_q(fp, azimuth=a)
            k = np.argsort(gamma[0])
            np.testing.assert_allclose(1j * gamma[0][k], lq.c, atol=1e-12)
            np.testing.assert_allclose(d[0][k], lq.d, atol=1e-10)


def test_closed_form_kernel():
    for u, beta in [(0.0, 1.0), (1.3, 0.4), (-3.0, 2.0), (10.0, 0.5)]:
        re = integrate.quad(lambda q: q * math.exp(-beta * q * q) * math.cos(q * u),
                            0, np.inf, limit=400)[0]
        im = integrate.quad(lambda q: q * math.exp(-beta * q * q) * math.sin(q * u),
                            0, np.inf, limit=400)[0]
        assert abs(_kernel(u, beta) - (re + 1j * im)) < 1e-9


def test_large_depth_forms():
    """The slow form carries the exact force; the closed form is its
    decoupled limit; both reduce to the same charges."""
    x = np.linspace(-30, 30, 61)
    z = 12.0
    slow = icosa_large_depth(FP2, LOAD, x, x, [z], rtol=1e-6)
    assert slow.error_estimate[0] < 1e-6
    np.testing.assert_allclose(_plane_integral(slow.sigma_zz[0], x, x),
                               slow.force_z, rtol=1e-6)
    res0 = icosa_response(FP2, LOAD, [0.0], [0.0], [0.0], rtol=1e-3)
    assert slow.force_z == pytest.approx(res0.force_z, rel=1e-13)
    np.testing.assert_allclose(slow.charges, res0.charges, rtol=1e-13)
    closed = icosa_large_depth(FP2, LOAD, x[::3], [0.0], [z], form="closed",
                               rtol=1e-6)
    assert closed.error_estimate[0] < 1e-6
    diff = np.abs(closed.sigma_zz[0, 0] - slow.sigma_zz[0, 30, ::3]).max()
    assert 1e-3 < diff / np.abs(slow.sigma_zz).max() < 0.5


@pytest.mark.slow
def test_response_approaches_slow_form():
    """max |sigma_zz - slow form| / max |sigma_zz| falls with depth once
    D z exceeds the load's w^2 / 4 (numbers in docs/icosa_response.md)."""
    load = GaussianLoad3D({0: 1.0}, 2.0)
    errs = []
    for z in (8.0, 32.0):
        x = np.linspace(-1.6 * z - 6, 1.6 * z + 6, 41)
        full = icosa_response(FP2, load, x, [0.0], [z], rtol=1e-4)
        slow = icosa_large_depth(FP2, load, x, [0.0], [z], rtol=1e-5)
        errs.append(np.abs(full.sigma_zz - slow.sigma_zz).max()
                    / np.abs(full.sigma_zz).max())
    assert errs[1] < 0.75 * errs[0], errs
