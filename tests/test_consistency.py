"""Cross-module consistency: each test ties two independently written parts
of dfcn together (star / fixed / slab / phase / spectrum / response / nfold).

Every check compares two different computations of the same quantity, so a
mistake in either one makes it fail.
"""

import math

import numpy as np
import pytest

from dfcn import (GaussianLoad, ResponseSolver, Star, boltzmann,
                  boltzmann_jacobian, fixed_point, low_q, nfold_critical_depth,
                  nfold_slab, phase_portrait, poisson_ratios, response, slab,
                  spectrum, stress)
from dfcn.phase import PhasePortrait

EPS = np.finfo(float).eps
STARS = ["horizontal", "vertical", -0.3]


# ------------------------------------------------------------ fixed / star

@pytest.mark.parametrize("star", STARS + [-0.1])
@pytest.mark.parametrize("kw", [dict(p=1.5), dict(p=40.0), dict(p=0.3),
                                dict(anisotropy=1.2, tilt=0.4),
                                dict(anisotropy=3.0, tilt=-0.2)])
def test_fixed_point_stress_and_residual(star, kw):
    """FixedPoint.stress is stress() of its P; P is a zero of boltzmann and
    of its Jacobian's null space (the two tangents of the fixed set)."""
    fp = fixed_point(star, **kw)
    sig = stress(star, fp.P)
    for a, b in zip(sig, fp.stress):
        assert a == pytest.approx(b, rel=1e-15, abs=1e-15 * sig.sigma_zz)
    assert np.max(np.abs(boltzmann(fp.P))) <= 64 * EPS * fp.P.max() ** 2
    J = boltzmann_jacobian(fp.P)
    st = Star(star)
    for t in (fp.P * st.vz, fp.P * st.vx):
        assert np.max(np.abs(J @ t)) <= 1e-13 * fp.P.max() ** 2
    # ... and the general family reproduces the same point from (A, alpha).
    again = fixed_point(star, anisotropy=fp.anisotropy, tilt=fp.tilt)
    np.testing.assert_allclose(again.P, fp.P, rtol=1e-13)


@pytest.mark.parametrize("star", ["horizontal", "vertical"])
@pytest.mark.parametrize("p", [1.0 + 1e-6, 1.001, 1.1, 2.0, 3.0, 10.0, 1e3])
def test_c_squared_is_nu2(star, p):
    """low_q's wave speed c (spectrum module) squared is the Poisson ratio
    nu2 of the fixed set (fixed module), for both symmetric stars."""
    c = low_q(star, p).c
    nu2 = poisson_ratios(star, p)[1]
    assert c * c == pytest.approx(nu2, rel=1e-12)


@pytest.mark.parametrize("star", STARS)
def test_spectrum_zero_q_matches_fixed_set(star):
    """At q = 0 the spectrum has exactly two zero eigenvalues, the tangents
    of the fixed set (P vz, P vx), and len(top) - 2 decaying ones."""
    st = Star(star)
    k = spectrum(star, 2.0, [0.0])[0]
    scale = np.max(np.abs(k))
    assert np.sum(np.abs(k) < 1e-12 * scale) == 2
    assert np.sum(k.real < -1e-6 * scale) == len(st.top) - 2
    assert k.size == 6 - len(st.lateral)


# ------------------------------------------------------------ slab / fixed

def test_horizontal_plateaus_are_fixed_points():
    """Deep closed-form slabs sit on fixed_point(...) plateaus (P1 P3 = 1)."""
    d = 200.0
    for a, b in [(3.0, 3.0), (3.0, 0.2), (0.5, 4.0)]:
        prof = slab("horizontal", a, b, d, z=np.linspace(0, d, 2001))
        # Away from the boundary layers and the transition z = C, by 32
        # lengths 1/(2 k gamma) of the exponential approach (Eq. solns).
        G = prof.G
        L = 1 / (2 * G / ((1 + G) * math.sqrt(3)) * math.sqrt(G * G - 4))
        mid = (prof.z > 32 * L) & (prof.z < d - 32 * L)
        if prof.C is not None:
            mid &= np.abs(prof.z - prof.C) > 32 * L
        P = prof.P[:, mid]
        assert P.shape[1] > 10
        np.testing.assert_allclose(P[1] * P[3], 1.0, rtol=1e-12)
        for j in range(P.shape[1]):
            np.testing.assert_allclose(P[:, j], fixed_point(
                "horizontal", P[1, j]).P, rtol=1e-12)


def test_vertical_plateau_is_a_fixed_point():
    """Fig. solnv, deeper: the flat regions are points of the fixed set
    (P_n P_{n+3} = 1 and P = fixed_point('vertical', P1))."""
    d = 30.0
    prof = slab("vertical", {0: 4.0, 1: 2.5, 5: 2.5}, {3: 4.0, 2: 2.5, 4: 2.5},
                d)
    assert prof.converged
    # Between the top layer (decay rate ~10.8) and the transition at d/2
    # (rate ~2.6): exp(-2.6 * 8) ~ 1e-9.
    z = np.array([4.0, 5.0, 6.0, 7.0])
    P = prof(z)
    tol = 1e-8
    for j in range(z.size):
        fp = fixed_point("vertical", P[1, j])
        np.testing.assert_allclose(P[:, j], fp.P, rtol=tol)
    np.testing.assert_allclose(P[:3] * P[3:], 1.0, rtol=tol)
    # The lower plateau is the mirror image (z -> d - z).
    np.testing.assert_allclose(prof(d - z), P[[3, 2, 1, 0, 5, 4]], rtol=1e-9)


@pytest.mark.parametrize("a,b,d", [(3.0, 3.0, 10.0), (3.0, 0.2, 10.0),
                                   (0.5, 2.0, 6.0), (0.3, 0.4, 3.0),
                                   (1.5, 0.6, 25.0)])
def test_bvp_equals_closed_form_to_reported_error(a, b, d):
    """The shooting solver on horizontal symmetric data agrees with the
    closed form of Eq. solns to within its own error_estimate."""
    num = slab("horizontal", a, b, d, method="bvp")
    assert num.converged and num.method == "shooting"
    ref = slab("horizontal", a, b, d, z=num.z)
    assert ref.method == "closed form"
    err = np.max(np.abs(num.P - ref.P) / ref.P)
    assert err <= num.error_estimate
    assert num.error_estimate < 1e-7
    # The invariants the closed form has exactly: sigma_zz and G.
    np.testing.assert_allclose(num.sigma_zz, ref.sigma_zz[0], rtol=1e-9)
    np.testing.assert_allclose(num.P[1] + num.P[3], ref.G, rtol=1e-9)


@pytest.mark.parametrize("d", [0.5, 3.0])
def test_horizontal_linear_theory_bvp_equals_closed_form(d):
    """fusion=False: collocation and the linear closed form agree, also
    beyond sqrt(3)/2 where both go negative."""
    num = slab("horizontal", 2.0, 0.5, d, fusion=False, method="bvp")
    ref = slab("horizontal", 2.0, 0.5, d, fusion=False, z=num.z)
    assert ref.branch == "linear"
    scale = np.max(np.abs(ref.P))
    assert np.max(np.abs(num.P - ref.P)) <= max(num.error_estimate,
                                                1e-9) * scale
    assert num.physical == ref.physical == (d < math.sqrt(3) / 2)


@pytest.mark.parametrize("d", [0.4, 1.0, 3.0])
def test_vertical_linear_slab_is_nfold_six(d):
    """slab(vertical, fusion=False) (collocation on Eq. discretemaster) and
    nfold_slab(6) (eigen-expansion of Eq. fgeneral) are the same solution."""
    top = {0: 1.0, 1: 0.4, 5: 0.7}
    bottom = {2: 0.3, 3: 0.9, 4: 0.0}
    num = slab("vertical", top, bottom, d, fusion=False)
    assert num.converged
    lin = nfold_slab(6, d, [top[j] for j in (0, 1, 5)],
                     [bottom[j] for j in (2, 3, 4)])
    F = lin(num.z)
    scale = np.max(np.abs(F))
    assert np.max(np.abs(num.P - F)) <= max(num.error_estimate, 1e-9) * scale
    assert num.sigma_zz[0] == pytest.approx(lin.sigma_zz, rel=1e-9)
    assert num.sigma_xz[0] == pytest.approx(lin.sigma_xz, abs=1e-9)


def test_vertical_linear_slab_goes_negative_at_nfold_critical_depth():
    """The collocation slab without fusion stays positive just below
    nfold_critical_depth(6) and goes negative just above it."""
    dc = nfold_critical_depth(6)
    below = slab("vertical", 1.0, 0.0, 0.98 * dc, fusion=False)
    above = slab("vertical", 1.0, 0.0, 1.02 * dc, fusion=False)
    assert below.converged and above.converged
    assert below.physical and not above.physical
    assert "linear theory" in above.message


# ------------------------------------------------------------ phase / slab

def test_phase_portrait_region_edge_is_the_slab_with_zero_bottom():
    """The lower edge of Fig. traj(b)'s sliver is P3(0) of slab(a, 0, d), and
    each slab trajectory lies on its own line P1 + P3 = G."""
    d = 3.0
    pp = phase_portrait(depth=d, n_region=16)
    sliver = pp.regions[0]
    a, lower = sliver[0, :16], sliver[1, :16]
    ref = [slab("horizontal", ai, 0.0, d, z=[0.0]).P[3, 0] for ai in a]
    np.testing.assert_allclose(lower, np.minimum(ref, pp.p3_max), rtol=1e-14)
    prof = slab("horizontal", 2.0, 0.5, d)
    tr = PhasePortrait.trajectory(prof)
    np.testing.assert_allclose(tr.sum(axis=0), prof.G, rtol=1e-13)


def test_phase_portrait_large_window_is_fast_and_sparse():
    """Regression: the default G levels scale with the window (a 1e6 window
    used to loop over 4e6 lines)."""
    pp = phase_portrait(p1_max=1e6, p3_max=1e6, n_region=8)
    assert 2.0 in pp.G
    assert np.unique(pp.G).size <= 41
    assert len(pp.trajectories) == pp.G.size <= 3 * 41


# ------------------------------------------------------------ response / slab

def _slab_linear_q0(star, p, load, z, d=40.0, delta=1e-4):
    """d/d(delta) of the uniform slab loaded with fp + delta * amplitudes,
    by central differences: the q = 0 (x-integrated) linear response."""
    st = Star(star)
    fp = fixed_point(star, p)
    amps = load.top_amplitudes(st)

    def run(sgn):
        top = {n: fp.P[n] + sgn * delta * a for n, a in zip(st.top, amps)}
        bottom = {n: fp.P[n] for n in st.bottom}
        return slab(star, top, bottom, d, z=z)

    hi, lo = run(1.0), run(-1.0)
    err = max(hi.error_estimate, lo.error_estimate) * np.max(fp.P) / delta
    return (hi.P - lo.P) / (2 * delta), (hi.sigma_zz - lo.sigma_zz)[0] / (
        2 * delta), (hi.sigma_xz - lo.sigma_xz)[0] / (2 * delta), err


@pytest.mark.parametrize("star,p,load", [
    ("horizontal", 2.0, GaussianLoad.hhresponse()),
    ("horizontal", 5.0, GaussianLoad({0: 1.0, 1: 0.3}, 0.5)),
    ("vertical", 2.0, GaussianLoad.vertical_p0()),
    ("vertical", 2.0, GaussianLoad.vertical_p1p5()),
    (-0.3, 2.0, GaussianLoad({0: 1.0, 5: 0.5}, 0.4)),
])
def test_response_q0_is_the_linearised_deep_slab(star, p, load):
    """int p_n(x, z) dx of the response (force_z, force_x, and every
    direction at several depths) equals the linearisation of the nonlinear
    uniform slab (dfcn.slab) about the same fixed point, per unit of injected
    chains: two independent solvers of the q = 0 problem."""
    z = np.array([0.0, 0.3, 1.5])
    dP, dszz, dsxz, err = _slab_linear_q0(star, p, load, z)
    inj = load.width * math.sqrt(math.pi)        # int exp(-(x/w)^2) dx
    rs = ResponseSolver(star, p, load, rtol=1e-9)
    tol = 1e-6 + 10 * err
    assert rs.force_z == pytest.approx(dszz * inj, rel=tol, abs=tol)
    assert rs.force_x == pytest.approx(dsxz * inj, abs=tol)
    if Star(star).is_horizontal and load.amplitudes[0] == load.amplitudes[1]:
        # The closed form F_z = F_injected (1 - p^-2).
        F_inj = inj * sum(Star(star).vz[n] ** 2 * a
                          for n, a in load.amplitudes.items())
        assert rs.force_z == pytest.approx(F_inj * (1 - p ** -2), rel=1e-12)
    # The full x-integrated profile at each depth, by the trapezoid rule on
    # a wide uniform grid (spectrally accurate for these smooth decaying
    # fields).
    x = np.linspace(-30.0, 30.0, 6001)
    r = rs.evaluate(x, z)
    integral = np.trapezoid(r.P, x, axis=2)            # (6, nz)
    scale = np.max(np.abs(dP)) * inj
    assert np.max(np.abs(integral - dP * inj)) <= tol * scale


# ------------------------------------------------------------ response / star

def _fd(f, h, axis):
    """4th-order central first derivative along ``axis`` (interior only)."""
    s = [slice(None)] * f.ndim

    def sh(k):
        s2 = list(s)
        s2[axis] = slice(2 + k, f.shape[axis] - 2 + k)
        return f[tuple(s2)]

    return (sh(-2) - 8 * sh(-1) + 8 * sh(1) - sh(2)) / (12 * h)


@pytest.mark.parametrize("star,kw,load,z0,h", [
    ("horizontal", dict(p=2.0), GaussianLoad.hhresponse(), 1.0, 0.01),
    ("vertical", dict(p=2.0), GaussianLoad.vertical_p0(), 0.8, 0.005),
    ("vertical", dict(p=3.0), GaussianLoad.vertical_p1p5(), 3.0, 0.01),
    (-0.3, dict(p=None, anisotropy=1.0, tilt=0.1),
     GaussianLoad({0: 1.0, 1: 0.5}, 0.3), 1.5, 0.01),
])
def test_response_satisfies_linearised_equation(star, kw, load, z0, h):
    """The response fields solve v_n . grad p_n = J p (Eq. linearh in real
    space, J = boltzmann_jacobian at the fixed point) on a fine grid, the
    lateral (vz = 0) rows included: finite differences in x and z."""
    x = np.arange(-3.0, 3.0 + h / 2, h)
    z = z0 + h * np.arange(-2, 3)
    p = kw.pop("p")
    r = response(star, p, load, x, z, rtol=1e-10, **kw)
    st = Star(star)
    J = boltzmann_jacobian(r.fixed_point.P)
    P = r.P                                           # (6, 5, nx)
    dz = _fd(P, h, 1)[:, 0, 2:-2]                     # at z0, interior x
    dx = _fd(P[:, 2], h, 1)
    lhs = st.vz[:, None] * dz + st.vx[:, None] * dx
    rhs = np.einsum("nm,mx->nx", J, P[:, 2, 2:-2])
    scale = np.max(np.abs(rhs))
    # Finite-difference truncation ~ h^4 f^(5) / 30 on fields of width >~ 0.1.
    assert np.max(np.abs(lhs - rhs)) <= 1e-5 * scale
    # The lateral rows are algebraic-free in z: vx dp/dx = (J p)_l.
    for n in st.lateral:
        assert np.max(np.abs(lhs[n] - rhs[n])) <= 1e-5 * scale
