"""Tests of dfcn.response: the slab response to a localised load."""

import math

import mpmath as mp
import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import quad

from dfcn.fixed import fixed_point, poisson_ratios
from dfcn.response import (GaussianLoad, ResponseSolver, asymptotic_response,
                           flamant, response, slow_branches)
from dfcn.star import Star, boltzmann_jacobian
from _mpjac import mp_jacobian

HH = GaussianLoad.hhresponse()
V0 = GaussianLoad.vertical_p0()
V15 = GaussianLoad.vertical_p1p5()


@pytest.fixture(scope="module")
def hh():
    return ResponseSolver("horizontal", 3.0, HH, 1e-8)


@pytest.fixture(scope="module")
def vert():
    return (ResponseSolver("vertical", 2.0, V0, 1e-8),
            ResponseSolver("vertical", 2.0, V15, 1e-8))


def _stresses(r):
    return np.stack([r.sigma_zz, r.sigma_xx, r.sigma_xz])


# ---------------------------------------------------------------------------
# Independent references
# ---------------------------------------------------------------------------

def _quad_reference(fp, load, x, z):
    """(sigma_zz, sigma_xx, sigma_xz) at one point by adaptive quad over q.

    Independent of dfcn.linear / dfcn.spectrum: the decaying modes come from
    the generalised eigenproblem (J - i q S) v = kappa C v with C = diag(vz)
    singular for horizontal directions (infinite eigenvalues dropped), one
    solve per q, integrated by QUADPACK at tolerance 1e-13.
    """
    star = fp.star
    J = boltzmann_jacobian(fp.P)
    C = np.diag(star.vz)
    top = list(star.top)
    a = load.top_amplitudes(star)
    w = load.width
    wts = np.stack([star.vz ** 2, star.vx ** 2, star.vx * star.vz])

    def Q(q):
        k, V = sla.eig(J - 1j * q * np.diag(star.vx), C)
        fin = np.isfinite(k)
        k, V = k[fin], V[:, fin]
        sel = np.argsort(k.real)[:len(top)]
        assert np.all(k[sel].real < 0) and np.sum(k.real < 0) == len(top)
        g = a * w * math.sqrt(math.pi) * math.exp(-(q * w) ** 2 / 4)
        c = np.linalg.solve(V[top][:, sel], g)
        return V[:, sel] @ (np.exp(k[sel] * z) * c)

    qmax = 2 * math.sqrt(40.0) / w
    edges = np.r_[0.0, np.geomspace(1e-3, qmax, 30)]
    out = []
    for wt in wts:
        f = lambda q: (np.exp(1j * q * x) * (wt @ Q(q))).real / np.pi  # noqa: E731
        out.append(sum(quad(f, lo, hi, epsabs=1e-15, epsrel=1e-13,
                            limit=400)[0] for lo, hi in zip(edges[:-1], edges[1:])))
    return np.array(out)


def _mp_reference_hh(p, x, z, dps=30):
    """sigma_zz of the horizontal star, P0 = P1 load (width sqrt(0.4)), in
    mpmath: exact fixed point, Jacobian from Eq. discretemaster, horizontal
    rows eliminated, mp.eig, tanh-sinh quadrature."""
    with mp.workdps(dps):
        p = mp.mpf(p)
        P = [p, p, mp.mpf(1), 1 / p, 1 / p, mp.mpf(1)]
        s3 = mp.sqrt(3) / 2
        vz = [s3, s3, 0, -s3, -s3, 0]
        vx = [-mp.mpf(1) / 2, mp.mpf(1) / 2, 1, mp.mpf(1) / 2, -mp.mpf(1) / 2, -1]
        J = mp_jacobian(P)
        act, lat = [0, 1, 3, 4], [2, 5]
        w2 = mp.mpf("0.4")

        def szz(q):
            A = mp.matrix(6, 6)
            for i in range(6):
                for j in range(6):
                    A[i, j] = J[i, j] - (1j * q * vx[i] if i == j else 0)
            sub = lambda r, c: mp.matrix([[A[i, j] for j in c] for i in r])  # noqa: E731
            X = -(mp.inverse(sub(lat, lat)) * sub(lat, act))
            Mr = sub(act, act) + sub(act, lat) * X
            for i in range(4):
                for j in range(4):
                    Mr[i, j] /= vz[act[i]]
            E, ER = mp.eig(Mr)
            idx = sorted(range(4), key=lambda i: mp.re(E[i]))[:2]
            full = []
            for i in idx:
                v = ER[:, i]
                vl = X * v
                f = [0] * 6
                for r, n in enumerate(act):
                    f[n] = v[r]
                for r, n in enumerate(lat):
                    f[n] = vl[r]
                full.append(f)
            g = mp.sqrt(w2 * mp.pi) * mp.exp(-q * q * w2 / 4)
            Vt = mp.matrix([[full[0][0], full[1][0]], [full[0][1], full[1][1]]])
            c = mp.lu_solve(Vt, mp.matrix([g, g]))
            tot = 0
            for j, i in enumerate(idx):
                tot += c[j] * mp.exp(E[i] * z) * sum(
                    vz[n] ** 2 * full[j][n] for n in range(6))
            return mp.re(mp.exp(1j * q * x) * tot) / mp.pi

        return mp.quad(szz, [0, 1, 3, 6, 10, 15, 24])


# ---------------------------------------------------------------------------
# Force balance and boundary data
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("star,p,load", [("horizontal", 3.0, HH),
                                         ("vertical", 2.0, V15),
                                         (-0.3, 2.0, GaussianLoad({0: 1.0, 5: -0.4}, 0.3))])
def test_force_balance_every_depth(star, p, load):
    s = ResponseSolver(star, p, load, 1e-8)
    x = np.linspace(-250, 250, 12501)
    r = s.evaluate(x, [0.0, 0.3, 1.0, 5.0, 30.0, 100.0])
    fz = np.trapezoid(r.sigma_zz, x, axis=1)
    fx = np.trapezoid(r.sigma_xz, x, axis=1)
    np.testing.assert_allclose(fz, r.force_z, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(fx, r.force_x, rtol=1e-7, atol=1e-9)
    # The load's total force: injected plus the outgoing chains' answer.
    st = Star(star)
    inj = np.sum(st.vz[list(st.top)] ** 2 * load.top_amplitudes(st)) * \
        load.width * math.sqrt(math.pi)
    out = np.trapezoid((st.vz[list(st.bottom), None] ** 2
                        * r.P[list(st.bottom), 0]).sum(0), x)
    assert r.force_z == pytest.approx(inj + out, rel=1e-7)


def test_entering_components_reproduce_the_load(hh):
    x = np.linspace(-6, 6, 1201)
    r = hh.evaluate(x, 0.0)
    prof = HH.profile("horizontal", x)
    for n in (0, 1):
        np.testing.assert_allclose(r.P[n], prof[n], atol=1e-8)
    assert np.all(np.isfinite(r.P))
    assert np.abs(r.P[[2, 3, 4, 5]]).max() < 10


def test_narrow_load_entering_components():
    s = ResponseSolver("vertical", 2.0, GaussianLoad({0: 1.0, 1: 0.5}, 0.01))
    x = np.linspace(-0.05, 0.05, 201)
    r = s.evaluate(x, 0.0)
    prof = np.exp(-(x / 0.01) ** 2)
    np.testing.assert_allclose(r.P[0], prof, atol=1e-6)
    np.testing.assert_allclose(r.P[1], 0.5 * prof, atol=1e-6)
    np.testing.assert_allclose(r.P[5], 0.0, atol=1e-6)
    assert r.error_estimate <= 1e-6
    assert r.q_max > 600          # the paper's q <= 10 cannot resolve this


# ---------------------------------------------------------------------------
# Accuracy against independent references
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("star,fpkw,load,pts", [
    ("horizontal", dict(p=3.0), HH, [(0.0, 0.0), (0.3, 0.5), (1.5, 2.0)]),
    ("vertical", dict(p=2.0), V15, [(0.05, 0.0), (0.7, 0.2), (0.0, 2.0)]),
    (-0.3, dict(p=2.0), GaussianLoad({0: 1.0, 5: 0.5}, 0.2), [(-0.4, 0.3), (0.6, 3.0)]),
    ("vertical", dict(anisotropy=1.2, tilt=0.15), V0, [(0.2, 0.5), (-0.3, 2.5)]),
])
@pytest.mark.parametrize("rtol", [1e-6, 1e-9])
def test_error_estimate_bounds_true_error(star, fpkw, load, pts, rtol):
    fp = fixed_point(star, **fpkw)
    if "p" in fpkw:
        s = ResponseSolver(star, fpkw["p"], load, rtol)
    else:
        s = ResponseSolver(star, None, load, rtol, **fpkw)
    for x, z in pts:
        ref = _quad_reference(fp, load, x, z)
        r = s.evaluate(np.array([x, 0.0]), z)
        scale = np.abs(s.evaluate(np.linspace(-15, 15, 3001), z).sigma_zz).max()
        err = np.abs(_stresses(r)[:, 0] - ref).max() / scale
        assert err <= r.error_estimate, (x, z, err, r.error_estimate)
        assert r.error_estimate <= rtol


@pytest.mark.parametrize("star,fpkw,load,pts", [
    ("horizontal", dict(p=3.0), HH, [(0.0, 0.0), (0.3, 0.5), (1.5, 2.0)]),
    ("vertical", dict(p=2.0), V15, [(0.05, 0.0), (0.7, 0.2), (0.0, 2.0)]),
    ("vertical", dict(anisotropy=1.2, tilt=0.15), V0, [(0.2, 0.5), (-0.3, 2.5)]),
])
def test_sigma_zz_only(star, fpkw, load, pts):
    """``fields="sigma_zz"``: the sigma_zz of the full evaluation (within
    the two error estimates), its own estimate bounding its true error, and
    nothing else computed."""
    fp = fixed_point(star, **fpkw)
    kw = dict(fpkw)
    p = kw.pop("p", None)
    full = ResponseSolver(star, p, load, 1e-9, **kw)
    only = ResponseSolver(star, p, load, 1e-9, **kw)
    x = np.linspace(-15, 15, 3001)
    z = np.array([z for _, z in pts])
    a, b = full.evaluate(x, z), only.evaluate(x, z, fields="sigma_zz")
    assert b.P is None and b.sigma_xx is None and b.sigma_xz is None
    assert b.sigma_zz.shape == a.sigma_zz.shape == (z.size, x.size)
    scale = np.abs(a.sigma_zz).max(axis=1)
    diff = np.abs(a.sigma_zz - b.sigma_zz).max(axis=1) / scale
    # (its own cut-off: the envelope of sigma_zz alone may end sooner)
    assert np.all(diff <= a.error_estimate + b.error_estimate), diff
    assert np.all(b.error_estimate <= 1e-9)
    for (xi, zi), s in zip(pts, scale):
        ref = _quad_reference(fp, load, xi, zi)[0]
        r = only.evaluate(xi, zi, fields="sigma_zz")
        assert r.sigma_zz.shape == () and r.P is None
        assert abs(r.sigma_zz - ref) / s <= r.error_estimate, (xi, zi)
    with pytest.raises(ValueError, match="fields must be 'all' or 'sigma_zz'"):
        response(star, p, load, 0.0, 1.0, fields="sigma_xx", **kw)


@pytest.mark.slow
def test_mpmath_reference_hard_point():
    """30-digit reference at one point (horizontal p = 3, z = 0.5)."""
    x, z = 0.7, 0.5
    ref = float(_mp_reference_hh(3, mp.mpf(x), mp.mpf(z)))
    r = ResponseSolver("horizontal", 3.0, HH, 1e-11).evaluate(np.array([x]), z)
    err = abs(r.sigma_zz[0] - ref) / np.abs(
        response("horizontal", 3.0, HH, np.linspace(-5, 5, 1001), z).sigma_zz).max()
    assert err <= max(r.error_estimate, 1e-13)
    assert err < 1e-10


def test_uniform_and_scattered_x_agree(hh):
    x = np.linspace(-7, 9, 801)
    perm = np.random.default_rng(1).permutation(x.size)
    a = hh.evaluate(x, [0.0, 1.0, 50.0])
    b = hh.evaluate(x[perm], [0.0, 1.0, 50.0])
    np.testing.assert_allclose(b.P, a.P[:, :, perm], atol=1e-12)


def test_chirp_z_sum_accurate_on_large_grids():
    """The Bluestein sum with exactly reduced chirps matches the direct sum
    to rounding on a 20000-node grid (scipy.signal.czt loses ~1e-11 here)."""
    from dfcn import _czt as mod
    rng = np.random.default_rng(3)
    a = rng.normal(size=(2, 20000)) + 1j * rng.normal(size=(2, 20000))
    x = np.linspace(-37.0, 41.0, 500)
    h = 2.0 ** -7
    fast = mod._sum(a, h, x, True)
    slow = mod._sum(a, h, x, False)
    l1 = np.abs(a).sum(axis=1, keepdims=True)
    assert np.abs(fast - slow).max() / l1.max() < 2e-14


def test_tightest_rtol(hh):
    s = ResponseSolver("horizontal", 3.0, HH, 1e-12)
    r = s.evaluate(np.linspace(-10, 10, 1000), [0.0, 1.0, 100.0])
    assert np.all(r.error_estimate <= 1e-12)
    ref = _quad_reference(s.fixed_point, HH, 0.4, 1.0)
    got = s.evaluate(np.array([0.4]), 1.0)
    scale = np.abs(r.sigma_zz[1]).max()
    assert np.abs(_stresses(got)[:, 0] - ref).max() / scale < 1e-12


def test_zero_wavenumber_limit(hh):
    """The exact q = 0 data are the q -> 0 limit of the decaying modes."""
    kappa, B = hh._loaded.modes(np.array([1e-6]))
    np.testing.assert_allclose(B[0].sum(axis=1), hh._B0.sum(axis=1),
                               rtol=1e-5, atol=1e-8)
    np.testing.assert_allclose(kappa[0], 0.0, atol=1e-5)


# ---------------------------------------------------------------------------
# Large depth: two diffusing peaks (Eq. responselargez)
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("star,p,load", [("horizontal", 3.0, HH),
                                         ("vertical", 2.0, V15)])
def test_large_depth_two_peaks(star, p, load):
    s = ResponseSolver(star, p, load, 1e-7)
    c, D = s.branches
    nu2 = poisson_ratios(star, p)[1]
    assert c[0] ** 2 == pytest.approx(nu2, rel=1e-6)
    errs = []
    for z in (100.0, 1000.0):
        x = np.linspace(-2 * c[0] * z, 2 * c[0] * z, 8001)
        r = s.evaluate(x, z)
        assert r.error_estimate < 1e-6
        right = x > 0
        xr, sr = x[right], r.sigma_zz[right]
        i = np.argmax(sr)
        assert abs(xr[i] - c[0] * z) < 0.2 * math.sqrt(2 * D[0] * z) + 2
        mass = np.trapezoid(sr, xr)
        mean = np.trapezoid(xr * sr, xr) / mass
        var = np.trapezoid((xr - mean) ** 2 * sr, xr) / mass
        assert var == pytest.approx(2 * D[0] * z, rel=3 / math.sqrt(z) + 0.02)
        # sigma_xx / sigma_zz -> c^2 = nu2 and sigma_xz / sigma_zz -> c.
        assert r.sigma_xx[right][i] / sr[i] == pytest.approx(nu2, rel=0.05)
        assert r.sigma_xz[right][i] / sr[i] == pytest.approx(c[0], rel=0.05)
        asy = asymptotic_response(star, p, x, z, r.force_z, r.force_x)
        errs.append(np.abs(asy.sigma_zz[0] - r.sigma_zz).max()
                    / np.abs(r.sigma_zz).max())
    assert errs[1] < 0.5 * errs[0] and errs[1] < 0.05


def test_depth_1e4_reaches_1e6():
    s = ResponseSolver("horizontal", 3.0, HH, 1e-6)
    r = s.evaluate(np.linspace(-9000, 9000, 3001), 1e4)
    assert r.error_estimate <= 1e-6
    i = np.argmax(r.sigma_zz)
    assert abs(abs(r.x[i]) - 1e4 / math.sqrt(3)) < 30


def test_asymptotic_weights_from_force_balance():
    a = asymptotic_response(-0.3, 2.0, np.linspace(-50, 50, 11), 10.0, 2.0, 0.3)
    assert a.weights.sum() == pytest.approx(2.0)
    assert np.dot(a.weights, a.c) == pytest.approx(0.3)
    assert a.sigma_zz.shape == (1, 11)


# ---------------------------------------------------------------------------
# The paper's figures
# ---------------------------------------------------------------------------

def test_fig_hhresponse_symmetries(hh):
    x = np.linspace(-5, 5, 1001)          # symmetric about 0
    r = hh.evaluate(x, 0.0)
    g = np.exp(-(x / math.sqrt(0.4)) ** 2)
    np.testing.assert_allclose(r.P[1], g, atol=1e-8)
    np.testing.assert_allclose(r.P[0], r.P[1], atol=1e-8)
    np.testing.assert_allclose(r.P[4], r.P[3][::-1], atol=1e-9)
    np.testing.assert_allclose(r.P[5], r.P[2][::-1], atol=1e-9)
    r = hh.evaluate(x, [0.2, 1.0, 10.0])
    np.testing.assert_allclose(r.sigma_zz, r.sigma_zz[:, ::-1], atol=1e-9)
    np.testing.assert_allclose(r.sigma_xx, r.sigma_xx[:, ::-1], atol=1e-9)
    np.testing.assert_allclose(r.sigma_xz, -r.sigma_xz[:, ::-1], atol=1e-9)
    assert r.force_x == pytest.approx(0.0, abs=1e-12)


def test_vertical_loads_same_entering_stress(vert):
    """Eq. vpertchoices: same sigma_zz in the entering chains at z = 0, but
    different total sigma_zz(0), sigma_xx(0) and total force."""
    s0, s15 = vert
    st = Star("vertical")
    top = list(st.top)
    x = np.linspace(-3, 3, 1201)
    a, b = s0.evaluate(x, 0.0), s15.evaluate(x, 0.0)
    ea = (st.vz[top, None] ** 2 * a.P[top]).sum(0)
    eb = (st.vz[top, None] ** 2 * b.P[top]).sum(0)
    np.testing.assert_allclose(ea, eb, atol=1e-8)
    np.testing.assert_allclose(ea, np.exp(-(x / 0.09) ** 2), atol=1e-8)
    # The outgoing chains answer differently: the total sigma_zz(x, 0) are
    # close (2.3% of the peak) but not equal, sigma_xx(0) differ by 50x, and
    # the total forces by 11%.
    d = np.abs(a.sigma_zz - b.sigma_zz).max() / np.abs(b.sigma_zz).max()
    assert 0.01 < d < 0.05
    assert np.abs(b.sigma_xx).max() > 10 * np.abs(a.sigma_xx).max()
    assert s0.force_z == pytest.approx(0.144314703, rel=1e-6)
    assert s15.force_z == pytest.approx(0.161529357, rel=1e-6)
    injected = 0.09 * math.sqrt(math.pi)
    assert s0.force_z < injected < s15.force_z


def test_vertical_loads_alike_at_large_depth(vert):
    s0, s15 = vert
    diffs = []
    for z in (1.0, 20.0, 400.0):
        x = np.linspace(-3 * z - 10, 3 * z + 10, 3001)
        a, b = s0.evaluate(x, z), s15.evaluate(x, z)
        na, nb = a.sigma_zz / a.force_z, b.sigma_zz / b.force_z
        diffs.append(np.abs(na - nb).max() / np.abs(nb).max())
    assert diffs[0] > 1 and diffs[1] < 0.2 and diffs[2] < 0.03
    assert diffs[2] < diffs[1] < diffs[0]


def _maxima(s, frac=1e-3):
    inner = (s[1:-1] > s[:-2]) & (s[1:-1] >= s[2:]) & (s[1:-1] > frac * s.max())
    return np.flatnonzero(inner) + 1


def test_fig_hvcontour_peak_splitting(vert):
    """Vertical p = 2, P1 = P5 = 2 eps: small side peaks near the top, one
    central peak at intermediate depth, two peaks below z ~ 4.5."""
    s = vert[1]
    x = np.linspace(-20, 20, 4001)
    z = np.array([0.1, 0.3, 0.8, 1.5, 3.0, 4.0, 6.0, 10.0])
    r = s.evaluate(x, z)
    counts = [len(_maxima(row)) for row in r.sigma_zz]
    assert counts[0] > 1 and counts[1] > 1
    assert counts[2:6] == [1, 1, 1, 1]
    for row in r.sigma_zz[2:6]:
        assert abs(x[_maxima(row)[0]]) < 1e-9
    assert counts[6:] == [2, 2]
    for row in r.sigma_zz[6:]:
        i = _maxima(row)
        assert x[i[0]] == pytest.approx(-x[i[1]])


# ---------------------------------------------------------------------------
# Low-q constants, rotated stars, general fixed points
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("p", [1.05, 2.0, 3.0, 10.0])
def test_slow_branches_closed_forms(p):
    c, D = slow_branches("horizontal", p)
    np.testing.assert_allclose(c, [1 / math.sqrt(3), -1 / math.sqrt(3)], rtol=1e-8)
    np.testing.assert_allclose(D, 4 / math.sqrt(3) / (p ** 2 - p ** -2), rtol=1e-6)
    r = lambda n, s: p ** n + s * p ** -n  # noqa: E731
    Dv = 6 * (2 * r(4, 1) + r(3, 1) + 8 * r(2, 1) + 9 * r(1, 1) + 14) / (
        (4 * r(1, 1) + 1) ** 2 * (2 * r(3, -1) + r(2, -1) - 2 * r(1, -1)))
    cv = math.sqrt(3 / (4 * r(1, 1) + 1))
    c, D = slow_branches("vertical", p)
    np.testing.assert_allclose(c, [cv, -cv], rtol=1e-8)
    np.testing.assert_allclose(D, Dv, rtol=1e-6)


def test_rotated_star_and_tilted_fixed_point():
    for kw in (dict(star=-0.3, p=2.0), dict(star="vertical", anisotropy=1.0, tilt=0.1)):
        star = kw.pop("star")
        p = kw.pop("p", None)
        load = GaussianLoad({0: 1.0, 1: 0.3}, 0.2)
        s = ResponseSolver(star, p, load, 1e-7, **kw)
        c, D = s.branches
        assert c[0] > 0 > c[1] and abs(c[0] + c[1]) > 1e-3   # no mirror symmetry
        assert np.all(D > 0)
        x = np.linspace(-300, 300, 30001)
        r = s.evaluate(x, [0.0, 2.0, 100.0])
        np.testing.assert_allclose(np.trapezoid(r.sigma_zz, x, axis=1), r.force_z, rtol=1e-6)
        np.testing.assert_allclose(np.trapezoid(r.sigma_xz, x, axis=1), r.force_x,
                                   rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(r.P[0, 0], np.exp(-(x / 0.2) ** 2), atol=1e-6)
        assert np.all(r.error_estimate <= 1e-7)
        zz = 100.0
        right = r.sigma_zz[2] * (x > 0)
        left = r.sigma_zz[2] * (x < 0)
        assert x[np.argmax(right)] == pytest.approx(c[0] * zz, abs=0.1 * zz * abs(c[0]))
        assert x[np.argmax(left)] == pytest.approx(c[1] * zz, abs=0.1 * zz * abs(c[1]))


def test_near_isotropic_p():
    """p = 1.001: D = 577, long-range tails; the a posteriori check widens
    the window until the estimate meets rtol, and the estimate is honest."""
    x = np.linspace(-30, 30, 601)
    a = ResponseSolver("horizontal", 1.001, HH, 1e-6).evaluate(x, [0.0, 2.0])
    b = ResponseSolver("horizontal", 1.001, HH, 1e-9).evaluate(x, [0.0, 2.0])
    scale = np.abs(b.sigma_zz).max(axis=1)
    err = np.abs(_stresses(a) - _stresses(b)).max(axis=(0, 2)) / scale
    assert np.all(err <= a.error_estimate) and np.all(a.error_estimate <= 1e-6)
    assert slow_branches("horizontal", 1.001).D[0] == pytest.approx(
        4 / math.sqrt(3) / (1.001 ** 2 - 1.001 ** -2), rel=1e-6)


# (sigma_zz, sigma_xx, sigma_xz) at x = 0.5 and max_x |sigma_zz| at that
# depth: an independent reference, plain eig of M(q) per q and adaptive
# scipy quad (epsrel 1e-11) of Eq. responseform; the solver at rtol = 1e-11
# agrees to <= 8e-15 of the scale (the scale is its max on 24001 x in
# [-300, 300] at rtol = 1e-9).
_NEAR_ISOTROPIC = [
    ("vertical", 1.003, V15, 1.0, 1e-5,
     (0.009013427072283137, -0.0043343014057101335, 0.006921976024083548),
     0.01821200565733145),
    ("vertical", 1.003, V15, 0.1, 1e-6,
     (-0.04876416745247967, 0.014570217508345409, -0.02228474897079515),
     0.2570005503087094),
    ("horizontal", 1.01, HH, 0.0, 3e-5,
     (0.13390333790054007, 0.11101348103618497, 0.02778536628634024),
     0.5014616263395706),
]


@pytest.mark.parametrize("star, p, load, z, rtol, ref, scale", _NEAR_ISOTROPIC)
def test_near_isotropic_estimate_bounds_error(star, p, load, z, rtol, ref, scale):
    """Near p = 1 the tail changes sign at |x| ~ 0.6 D / c and peaks near
    D / c; a window short of it put |p_h - p_2h| at the tail's zero, and
    the estimate was 22x, 11x and 4x below the true error of these cases
    (3.9e-5, 2.8e-6, 4.9e-5).  The window now covers the tail."""
    r = response(star, p, load, [0.5], [z], rtol=rtol)
    err = np.abs(_stresses(r)[:, 0, 0] - np.array(ref)).max() / scale
    assert err <= r.error_estimate[0] <= rtol


@pytest.mark.parametrize("p", [1.001, 1.3, 3.0, 50.0])
def test_horizontal_total_force_closed_form(p):
    """Q(0) lies in span{P vz, P vx}: matching P0 = P1 = g gives
    Q(0) = g P vz / (p sqrt(3)/2), so F_z = F_injected (1 - p^-2), F_x = 0.
    Near p = 1 the outgoing chains cancel almost all of the injected force."""
    s = ResponseSolver("horizontal", p, GaussianLoad({0: 1.0, 1: 1.0}, 0.5))
    injected = 2 * 0.75 * 0.5 * math.sqrt(math.pi)
    assert s.force_z == pytest.approx(injected * (1 - p ** -2), rel=1e-12)
    assert s.force_x == pytest.approx(0.0, abs=1e-14)


def test_very_large_p():
    s = ResponseSolver("vertical", 200.0, V0, 1e-6)
    x = np.linspace(-20, 20, 2001)
    r = s.evaluate(x, [0.0, 5.0, 200.0])
    assert np.all(np.isfinite(r.P)) and np.all(r.error_estimate <= 1e-6)
    np.testing.assert_allclose(np.trapezoid(r.sigma_zz[1:], x, axis=1), r.force_z, rtol=1e-5)


# ---------------------------------------------------------------------------
# API: shapes, caching, wrappers, Flamant
# ---------------------------------------------------------------------------

def test_shapes_and_scalars(hh):
    r = hh.evaluate(0.5, 1.0)
    assert r.P.shape == (6,) and np.ndim(r.sigma_zz) == 0
    assert np.ndim(r.error_estimate) == 0
    r = hh.evaluate(np.linspace(-1, 1, 5), [0.0, 1.0, 2.0])
    assert r.P.shape == (6, 3, 5) and r.sigma_xz.shape == (3, 5)
    assert r.error_estimate.shape == r.q_step.shape == r.q_max.shape == (3,)
    r = hh.evaluate(np.linspace(-1, 1, 5), 2.0)
    assert r.P.shape == (6, 5) and r.sigma_zz.shape == (5,)
    w = response("horizontal", 3.0, HH, np.linspace(-1, 1, 5), 2.0, 1e-8)
    np.testing.assert_allclose(w.P, r.P, atol=1e-10)


def test_cache_reuses_eigen_solves(monkeypatch):
    s = ResponseSolver("vertical", 2.0, V15, 1e-6)
    x = np.linspace(-10, 10, 1001)
    first = s.evaluate(x, 1.0)
    calls = []
    mod = _modes_module()
    orig = mod.decaying_modes
    monkeypatch.setattr(mod, "decaying_modes",
                        lambda fp, q, **kw: calls.append(np.size(q)) or orig(fp, q, **kw))
    again = s.evaluate(x, 1.0)
    np.testing.assert_array_equal(again.P, first.P)
    s.evaluate(x, 1.05)
    assert calls == []


def test_flamant():
    x = np.linspace(-2000, 2000, 400001)
    szz, sxx, sxz = flamant(x, 1.0, 2.5)
    assert np.trapezoid(szz, x) == pytest.approx(2.5, rel=1e-3)
    assert np.trapezoid(sxz, x) == pytest.approx(0.0, abs=1e-9)
    assert np.all(sxz[x > 0] > 0)
    # Equilibrium: d_z s_zz + d_x s_xz = 0 and d_z s_xz + d_x s_xx = 0.
    h = 1e-5
    X, Z = 0.7, 1.3
    f = lambda a, b: np.array(flamant(a, b, 1.0, force_x=0.4))  # noqa: E731
    dz = (f(X, Z + h) - f(X, Z - h)) / (2 * h)
    dx = (f(X + h, Z) - f(X - h, Z)) / (2 * h)
    assert dz[0] + dx[2] == pytest.approx(0.0, abs=1e-8)
    assert dz[2] + dx[1] == pytest.approx(0.0, abs=1e-8)
    s = flamant(0.3, 2.0)
    r2 = 0.3 ** 2 + 4
    assert s[0] == pytest.approx(2 / np.pi * 8 / r2 ** 2)


def test_gaussian_load_presets():
    assert HH.amplitudes == {0: 1.0, 1: 1.0}
    assert HH.width ** 2 / 4 == pytest.approx(0.1)      # a_j = exp(-q^2/10)
    assert V0.amplitudes == {0: 1.0} and V0.width == 0.09
    assert V15.amplitudes == {1: 2.0, 5: 2.0}
    assert GaussianLoad({0: 1}, 1.0) == GaussianLoad({0: 1.0}, 1.0)
    assert hash(GaussianLoad({0: 1}, 1.0)) == hash(GaussianLoad({0: 1.0}, 1.0))


# ---------------------------------------------------------------------------
# Every ValueError path
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs,match", [
    (dict(x=[0.0, np.nan]), "x"),
    (dict(x=np.inf), "x"),
    (dict(z=[1.0, np.inf]), "z"),
    (dict(z=-0.1), "z"),
    (dict(x=np.zeros((2, 2))), "x"),
    (dict(rtol=1e-13), "rtol"),
    (dict(rtol=0.5), "rtol"),
    (dict(rtol=np.nan), "rtol"),
    (dict(p=0.5), "p"),
    (dict(p=0.0), "p"),
    (dict(p=np.inf), "p"),
    (dict(p=1.1e8), "p = 110000000.0 is too anisotropic"),
    (dict(load={0: 1.0}), "load"),
    (dict(load=GaussianLoad({2: 1.0}, 1.0)), "direction 2"),
    (dict(load=GaussianLoad({3: 1.0}, 1.0)), "direction 3"),
    (dict(p=None), "p"),
    (dict(p=None, tilt=0.1), "tilt"),
    (dict(anisotropy=1.0), r"either p \(> 0: P1 on the unsheared fixed line\) or anisotropy .*not both"),
])
def test_response_value_errors(kwargs, match):
    args = dict(star="horizontal", p=3.0, load=HH, x=[0.0, 1.0], z=1.0, rtol=1e-6)
    args.update(kwargs)
    extra = {k: args.pop(k) for k in ("anisotropy", "tilt") if k in args}
    with pytest.raises(ValueError, match=match):
        response(args["star"], args["p"], args["load"], args["x"], args["z"],
                 args["rtol"], **extra)


@pytest.mark.parametrize("amps,width,match", [
    ({0: 1.0}, 0.0, "width"),
    ({0: 1.0}, -1.0, "width"),
    ({0: 1.0}, np.nan, "width"),
    ({6: 1.0}, 1.0, "0..5"),
    ({"a": 1.0}, 1.0, "0..5"),
    ({0: np.inf}, 1.0, "amplitudes"),
    ({}, 1.0, "nonzero"),
    ({0: 0.0}, 1.0, "nonzero"),
    ([1.0], 1.0, "mapping"),
])
def test_gaussian_load_value_errors(amps, width, match):
    with pytest.raises(ValueError, match=match):
        GaussianLoad(amps, width)


def test_extreme_anisotropy_limits():
    """Largest allowed anisotropy (density ratio 1e16) still works; beyond
    it low-q rounding swamps D ~ p^-2 and the solver refuses."""
    for star, p, load in (("horizontal", 1e8, HH), ("vertical", 1e4, V0)):
        s = ResponseSolver(star, p, load)
        x = np.linspace(-200, 200, 20001)
        r = s.evaluate(x, [0.0, 100.0])
        assert np.all(r.error_estimate <= 1e-6)
        np.testing.assert_allclose(np.trapezoid(r.sigma_zz, x, axis=1), s.force_z,
                                   rtol=1e-6)
    with pytest.raises(ValueError, match="p = 11000.0"):
        ResponseSolver("vertical", 1.1e4, V0)
    with pytest.raises(ValueError, match="anisotropy"):
        ResponseSolver("vertical", None, V0, anisotropy=19.0)


def test_vertical_star_rejects_lateral_or_bottom():
    with pytest.raises(ValueError, match="direction 3"):
        response("vertical", 2.0, GaussianLoad({3: 1.0}, 0.1), 0.0, 1.0)
    with pytest.raises(ValueError, match="direction 2"):
        response(-0.3, 2.0, GaussianLoad({2: 1.0}, 0.1), 0.0, 1.0)


def test_too_wide_x_range_is_refused():
    s = ResponseSolver("vertical", 2.0, GaussianLoad({0: 1.0}, 0.01))
    with pytest.raises(ValueError, match="x range"):
        s.evaluate(np.linspace(-1e4, 1e4, 1001), 0.0)


def test_other_value_errors():
    with pytest.raises(ValueError, match="z"):
        flamant(0.0, 0.0)
    with pytest.raises(ValueError, match="force"):
        flamant(0.0, 1.0, np.nan)
    with pytest.raises(ValueError, match="z"):
        asymptotic_response("horizontal", 3.0, 0.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="p"):
        asymptotic_response("horizontal", 0.8, 0.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="force_z"):
        asymptotic_response("horizontal", 3.0, 0.0, 1.0, np.nan)


def test_flamant_extreme_coordinates():
    """Regression: r^4 overflowed / underflowed for |x|, z ~ 1e+-200."""
    x = np.array([1e200, 0.0, 3e-200, -2.0])
    z = np.array([1e200, 1e-200, 4e-200, 0.5])
    szz, sxx, sxz = flamant(x, z, 2.0, force_x=0.5)
    assert np.all(np.isfinite(szz + sxx + sxz))
    for xi, zi, a, b, c in zip(x, z, szz, sxx, sxz):
        xm, zm = mp.mpf(xi), mp.mpf(zi)
        r2 = xm * xm + zm * zm
        rad = 2 / mp.pi * (2 * zm + mp.mpf(0.5) * xm) / r2 ** 2
        for got, want in ((a, rad * zm * zm), (b, rad * xm * xm),
                          (c, rad * xm * zm)):
            assert abs(got - float(want)) <= 1e-14 * abs(float(rad * r2))
    with pytest.raises(ValueError, match="x, z must not be so close"):
        flamant([0.0], [1e-320])


@pytest.mark.parametrize("star,p,load", [("horizontal", 3.0, HH),
                                         ("vertical", 1.01, V15),
                                         (-0.3, 20.0, GaussianLoad({0: 1.0}, 0.3))])
def test_lean_eigen_path_matches_polished(star, p, load):
    """rtol >= 1e-8 uses plain eig (decaying_modes(polish=False)); its field
    is within its own error estimate of the polished rtol = 1e-11 field,
    from z = 0 to 1e3."""
    lean = ResponseSolver(star, p, load, 1e-6)
    tight = ResponseSolver(star, p, load, 1e-11)
    assert not lean._polish and tight._polish
    for z in [0.0, 0.3, 5.0, 1e3]:
        half = 8.0 + 1.2 * z
        x = np.linspace(-half, half, 801)
        a, b = lean.evaluate(x, z), tight.evaluate(x, z)
        err = np.abs(_stresses(a) - _stresses(b)).max() / np.abs(b.sigma_zz).max()
        assert err <= a.error_estimate + b.error_estimate, (z, err)
        assert a.error_estimate <= 1e-6


# ---------------------------------------------------------------------------
# Internals of the fast path: packed transforms, the step-2h identity, the
# sampled envelope, the eigen-solve count
# ---------------------------------------------------------------------------

def _module():
    import sys
    return sys.modules["dfcn.response"]


def _modes_module():
    from dfcn import _loaded_modes
    return _loaded_modes


def _czt():
    from dfcn import _czt
    return _czt


@pytest.mark.parametrize("rows,n,m", [(1, 7, 40), (3, 200, 333), (9, 79, 1000)])
def test_packed_chirp_z_sum_matches_direct(rows, n, m):
    """Two real sums per complex transform (odd row counts, complex a_0)."""
    mod = _czt()
    rng = np.random.default_rng(rows + n)
    a = rng.normal(size=(rows, n)) + 1j * rng.normal(size=(rows, n))
    x = np.linspace(-13.0, 29.0, m)
    h = 2.0 ** -5
    fast = mod._sum(a, h, x, True)
    direct = (a @ np.exp(1j * np.outer(h * np.arange(n), x))).real
    assert fast.shape == (rows, m)
    assert np.abs(fast - direct).max() / np.abs(a).sum(axis=1).max() < 1e-14


def test_step_2h_field_is_the_half_period_shift():
    """p_h - p_2h = -Re sum (-1)^j a_j e^{i j h x} (what the alias estimate
    evaluates): the step-2h trapezoid sum is p_h(x) + p_h(x + pi / h)."""
    mod = _czt()
    rng = np.random.default_rng(7)
    n, h = 64, 0.125
    a = rng.normal(size=(2, n)) + 1j * rng.normal(size=(2, n))
    x = np.linspace(-5.0, 7.0, 300)
    p_h = mod._sum(a, h, x, True)
    p_2h = mod._sum(2 * a[:, ::2], 2 * h, x, True)
    sign = np.where(np.arange(n) % 2 == 0, -1.0, 1.0)
    shifted = mod._sum(a * sign, h, x, True)
    np.testing.assert_allclose(p_h - p_2h, shifted, atol=1e-13)
    np.testing.assert_allclose(p_2h, p_h + mod._sum(a, h, x + np.pi / h, False),
                               atol=1e-12)


@pytest.mark.parametrize("n,N", [(50, 64), (300, 64)])
def test_period_sum_matches_direct(n, N):
    mod = _czt()
    rng = np.random.default_rng(n)
    a = rng.normal(size=(2, n)) + 1j * rng.normal(size=(2, n))
    k = np.arange(N)
    direct = (a @ np.exp(2j * np.pi * np.outer(np.arange(n), k) / N)).real
    np.testing.assert_allclose(mod._period_sum(a, N), direct, atol=1e-12 * n)


def test_two_by_two_solve():
    mod = _modes_module()
    rng = np.random.default_rng(2)
    A = rng.normal(size=(50, 2, 2)) + 1j * rng.normal(size=(50, 2, 2))
    b = rng.normal(size=(50, 2, 1)) + 1j * rng.normal(size=(50, 2, 1))
    np.testing.assert_allclose(mod._solve(A, b), np.linalg.solve(A, b)[:, :, 0],
                               rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("star,p,load,z,rtol", [
    ("horizontal", 3.0, HH, 1.0, 1e-3),
    ("horizontal", 3.0, HH, 1000.0, 1e-6),
    ("vertical", 2.0, V15, 0.5, 1e-8),
    ("vertical", 1.01, V15, 20.0, 1e-4),
])
def test_sampled_envelope_tail_bounds_the_dense_one(star, p, load, z, rtol,
                                                    monkeypatch):
    """The tail bound from the grid, the few nodes past its end and the
    dyadic samples is above the envelope integrated on a dense grid (the
    trapezoid rule's plan; at p = 1.01 the rule forced by raising the
    switch to the graded one)."""
    monkeypatch.setattr(_module(), "_D_GRADED", math.inf)
    s = ResponseSolver(star, p, load, rtol)
    assert not s.graded
    x = np.linspace(-3 - 1.2 * z, 3 + 1.2 * z, 401)
    r = s.evaluate(x, z)
    h, qmax = float(r.q_step), float(r.q_max)
    k = int(round(-math.log2(h)))
    rule = s._trapezoid_rule
    lo, hi = rule.support(np.array([z]), rtol)
    tol = 0.3 * rtol * rule.scale_guess(np.array([z]), lo, hi)
    plan = rule.plan(k, np.array([z]), 0.25 * tol, None)
    q0 = plan.last[0] * h
    assert q0 <= qmax
    q = q0 + np.geomspace(1e-3 * h, 2 * math.sqrt(720) / load.width, 3000)
    kappa, B = s._loaded.modes(q)
    env = np.einsum("qnm,qm->qn", np.abs(B), np.exp(kappa.real * z))
    w = np.abs(np.stack([s.star.vz ** 2, s.star.vx ** 2, s.star.vx * s.star.vz]))
    env = (env @ w.T).max(axis=1)          # envelopes of the three stresses
    dense = np.trapezoid(env, q) / np.pi
    assert dense <= plan.tail[0] <= 0.25 * tol[0]


def test_cold_call_eigen_solves(monkeypatch):
    """A cold evaluate solves the eigenproblem in one call (the grid to the
    a priori cut-off, the nodes past its end and the dyadic envelope
    samples), at few wavenumbers beyond the grid; a new depth reuses them."""
    mod = _modes_module()
    calls = []
    orig = mod.decaying_modes
    monkeypatch.setattr(mod, "decaying_modes",
                        lambda fp, q, **kw: calls.append(np.size(q)) or orig(fp, q, **kw))
    s = ResponseSolver("horizontal", 3.0, HH, 1e-3)
    x = np.linspace(-8.0, 8.0, 1000)
    r = s.evaluate(x, 1.0)
    nodes = int(round(float(r.q_max / r.q_step)))
    assert len(calls) == 1 and sum(calls) <= nodes + 30, (calls, nodes)
    calls.clear()
    s.evaluate(x, 1.5)
    assert calls == []
    # Deep: a new step of the ladder, again in one call.
    s.evaluate(np.linspace(-620.0, 620.0, 1000), 1000.0)
    assert len(calls) == 1


def test_large_q_decay_rate_closed_form():
    """kappa_n -> -i q vx_n / vz_n + J_nn / vz_n at large q: the slowest
    decaying rate is min_n (1 + P_{n+2} + P_{n-2}) / vz_n (vz_n > 0)."""
    for star, kw in (("horizontal", dict(p=3.0)), ("vertical", dict(p=2.0)),
                     (-0.3, dict(p=5.0)), ("vertical", dict(anisotropy=1.2, tilt=0.15))):
        s = ResponseSolver(star, kw.get("p"), GaussianLoad({int(Star(star).top[0]): 1.0}, 0.3),
                           1e-6, **{k: v for k, v in kw.items() if k != "p"})
        kappa, _ = s._loaded.modes(np.array([1e5]))
        assert -kappa.real.max() == pytest.approx(s._large_q_rate, rel=1e-4)


def test_scale_probes_cover_a_support_off_the_x_range():
    """x asked only far right of the load: the error estimate is relative to
    the peak of the response (probed over the support on one period), and
    bounds the error with that normalisation."""
    load = GaussianLoad({0: 1.0}, 0.2)
    s = ResponseSolver(-0.3, 2.0, load, 1e-6)
    x = np.linspace(4.0, 9.0, 300)
    far = s.evaluate(x, 0.5)
    tight = ResponseSolver(-0.3, 2.0, load, 1e-11).evaluate(x, 0.5)
    peak = np.abs(s.evaluate(np.linspace(-6.0, 9.0, 3001), 0.5).sigma_zz).max()
    assert peak > 20 * np.abs(far.sigma_zz).max()
    err = np.abs(_stresses(far) - _stresses(tight)).max()
    assert far.error_estimate <= 1e-6
    assert err <= far.error_estimate * peak


@pytest.mark.parametrize("t,kmax", [(0.012345678901234567, 2000), (3.3e-4, 9000)])
def test_chirp_phases_exact_against_mpmath(t, kmax):
    """exp(i t k^2) to rounding for phases up to 5e4 rad, on both the split
    (k^2 < 2^22) and the double-double (larger k) paths."""
    mod = _czt()
    k = np.arange(kmax)
    got = mod._chirp(t, k)
    sample = np.unique(np.r_[0, 1, 7, np.linspace(0, kmax - 1, 40).astype(int)])
    with mp.workdps(40):
        tt = mp.mpf(t)
        ref = np.array([complex(mp.expj(tt * int(j) ** 2)) for j in sample])
    assert np.abs(got[sample] - ref).max() < 1e-15     # plain t k^2: ~5e-12


def test_budget_message_names_the_x_range():
    """A trapezoid grid over a huge x range is refused with the range the
    response occupies (near p = 1 the graded rule has no such grid: its
    slow tail of range D/c ~ 1e6 at p = 1 + 1e-6 costs nothing extra)."""
    r = response("horizontal", 1.000001, GaussianLoad.hhresponse(),
                 np.linspace(-5.0, 5.0, 11), 1.0, rtol=1e-6)
    assert r.error_estimate <= 1e-6
    with pytest.raises(ValueError, match="narrower x range"):
        response("horizontal", 3.0, GaussianLoad.hhresponse(),
                 np.linspace(-1e9, 1e9, 11), 1.0)


class _NamedLoad(GaussianLoad):
    """A subclass (pickle must rebuild it as itself)."""

    __slots__ = ()


def test_load_response_and_solver_pickle():
    """GaussianLoad is immutable yet pickles and copies (through its
    constructor); so do the Response holding one and a ResponseSolver with
    its caches (multiprocessing, joblib)."""
    import copy
    import pickle
    load = GaussianLoad({0: 1.0, 1: 0.5}, 0.7)
    for clone in (pickle.loads(pickle.dumps(load)), copy.deepcopy(load)):
        assert clone == load and hash(clone) == hash(load)
        with pytest.raises(AttributeError):
            clone.width = 1.0
    sub = _NamedLoad({0: 1.0}, 0.5)
    assert type(pickle.loads(pickle.dumps(sub))) is _NamedLoad
    x = np.linspace(-4.0, 4.0, 33)
    res = response("horizontal", 3.0, load, x, 1.0, rtol=1e-6)
    res2 = pickle.loads(pickle.dumps(res))
    assert np.array_equal(res2.sigma_zz, res.sigma_zz) and res2.load == load
    solver = ResponseSolver("horizontal", 3.0, load, 1e-6)
    solver.evaluate(x, 1.0)
    clone = pickle.loads(pickle.dumps(solver))
    assert np.array_equal(clone.evaluate(x, 2.0).sigma_zz,
                          solver.evaluate(x, 2.0).sigma_zz)
