"""Slab profiles (Sec. 3, Figs. soln, solnv): closed forms and shooting."""

import math
from fractions import Fraction

import mpmath as mp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import dfcn
from dfcn.slab import SlabConvergenceError, SlabProfile, slab
from dfcn.star import Star, boltzmann

from _mpslab import depth_for, reference

EPS = np.finfo(float).eps
SQ3 = math.sqrt(3.0)
_K2 = 4.0 / (3.0 * SQ3)             # k of Eq. hp13 at G = 2


def _closed(prof):
    return prof._evaluate.__self__


def _compare_mp(a, b, d, nz=13, tol=1e-12):
    """Max relative error of P1, P3 vs mpmath, allowing the float z's
    condition number ``eps |dlnP/dz| (z + d)``; also G."""
    prof = slab("horizontal", a, b, d)
    assert prof.branch in ("tanh", "coth", "tan")
    z = np.linspace(0.0, d, nz)
    if prof.C is not None and 0.0 < prof.C < d:
        z = np.union1d(z, [prof.C, 0.5 * (prof.C + d), 0.5 * prof.C])
    q = prof.at(z)
    cl = _closed(prof)
    guess = (prof.G, cl.params.g) if prof.branch == "tan" else \
        cl.params.log_sM
    G, C, P1, P3, dP1 = reference(a, b, d, list(z), prof.branch, guess)
    assert abs(mp.mpf(prof.G) - G) <= 16 * EPS * G
    # C: rounding of 2 k gamma d (~eps d), and its 1/gamma singularity at
    # G = 2 (the float G's rounding, relative eps G^2/|G^2 - 4|).
    sing = abs(G * G - 4)
    if sing > 1e-2:      # near G = 2, C ~ 1/gamma is ill-conditioned
        tolC = (1e-13 * max(1.0, abs(C)) + 4 * EPS * d
                + 16 * EPS * abs(C) * G * G / sing)
        assert abs(mp.mpf(prof.C) - C) <= tolC
    worst = 0.0
    for i, zi in enumerate(z):
        for num, ref, der in ((q.P[1, i], P1[i], dP1[i]),
                              (q.P[3, i], P3[i], -dP1[i])):
            if abs(ref) < 1e-30 * G:        # an exact zero at the boundary
                assert num == 0.0
                continue
            rel = float(abs(mp.mpf(num) - ref) / abs(ref))
            cond = float(abs(der / ref)) * (zi + d) * EPS
            assert rel <= max(tol, 16 * cond), (zi, num, ref, rel, cond)
            # ... and within the profile's own error estimate.
            assert rel <= max(prof.error_estimate, 16 * cond)
            worst = max(worst, rel / max(tol, 16 * cond))
    return prof, worst


PAIRS = [(3.0, 3.0), (3.0, 0.5), (0.5, 3.0), (0.5, 0.5), (0.3, 0.9),
         (1e-6, 1e-6), (1e6, 2e-6), (1e-6, 1e6), (1e6, 1e6), (1e-8, 5.0),
         (1.5, 0.4), (0.0, 0.7), (1e6, 1e-8), (1.0 + 1e-9, 1.0 - 2e-9)]


@pytest.mark.parametrize("d", [1e-3, 1.0, 10.0, 100.0, 1e3, 1e4])
@pytest.mark.parametrize("a,b", PAIRS)
def test_closed_form_vs_mpmath(a, b, d):
    prof, _ = _compare_mp(a, b, d)
    B = Fraction(a) * Fraction(b)
    expected = "I" if B >= 1 else ("II" if max(a, b) > 1 else "III")
    assert prof.kind == expected
    if B > 1:
        assert prof.branch == "tanh"
    elif max(a, b) <= 1:
        assert prof.branch == "tan"


@pytest.mark.parametrize("G", [2 - 1e-9, 2 + 1e-9, 2 - 1e-12, 2 + 1e-12,
                               2 - 1e-6, 2 + 1e-6])
@pytest.mark.parametrize("a,b", [(1.5, 0.4), (0.4, 1.5), (1.2, 0.7)])
def test_near_G2_type_II(a, b, G):
    """Across G = 2 at d ~ tau2: tan below, coth above, both to 1e-12."""
    d = float(depth_for(a, b, G))
    prof, _ = _compare_mp(a, b, d)
    assert prof.branch == ("coth" if G > 2 else "tan")
    assert prof.kind == "II"
    assert abs(prof.G - G) <= 4 * EPS


@pytest.mark.parametrize("a,b,G", [(0.5, 0.5, 2 - 1e-7), (0.9, 0.2, 2 - 1e-9),
                                   (1 + 1e-6, 1 + 1e-6, 2 + 1e-9),
                                   (1 + 2e-6, 1 + 1e-7, 2 + 1e-7)])
def test_near_G2_deep_types_I_III(a, b, G):
    d = float(depth_for(a, b, G))
    prof, _ = _compare_mp(a, b, d)
    assert prof.branch == ("tanh" if G > 2 else "tan")
    assert abs(prof.G - G) <= 8 * EPS


@pytest.mark.parametrize("d", [1e-3, 1.0, 10.0, 1e3, 1e4])
@pytest.mark.parametrize("e", [1e-9, -1e-9, 1e-15, -1e-15])
@pytest.mark.parametrize("a,b", [(3.0, 1 / 3), (1e-6, 1e6), (1.0, 1.0)])
def test_near_B1(a, b, e, d):
    """B = 1 +- e: tanh above, coth/tan below, all to 1e-12 vs mpmath."""
    if a == b:
        a = 1.0 + e
    elif a < 1:
        a = (1 + e) * 1e-6
    else:
        b = (1 + e) / 3
    prof, _ = _compare_mp(a, b, d)
    assert prof.branch in (("tanh",) if a * b > 1 else ("coth", "tan"))


def test_type_boundaries_continuous():
    """Profiles at B = 1 +- 1e-9 and at G = 2 +- 1e-9 agree to ~1e-9."""
    z = np.linspace(0, 10, 41)
    lo = slab("horizontal", 2.0, (1 - 1e-9) / 2, 10.0, z=z)
    hi = slab("horizontal", 2.0, (1 + 1e-9) / 2, 10.0, z=z)
    fx = slab("horizontal", 2.0, 0.5, 10.0, z=z)
    assert (lo.branch, hi.branch, fx.branch) == ("coth", "tanh", "fixed")
    assert np.max(np.abs(lo.P - hi.P) / fx.P) < 3e-9
    assert np.max(np.abs(lo.P - fx.P) / fx.P) < 3e-9
    d_lo = float(depth_for(1.5, 0.4, 2 - 1e-9))
    d_hi = float(depth_for(1.5, 0.4, 2 + 1e-9))
    zz = np.linspace(0, d_lo, 21)
    t = slab("horizontal", 1.5, 0.4, d_lo, z=zz)
    c = slab("horizontal", 1.5, 0.4, d_hi, z=zz)
    assert (t.branch, c.branch) == ("tan", "coth")
    assert np.max(np.abs(t.P - c.P) / c.P) < 1e-8


def test_rational_G2():
    """d = tau2 exactly: G = 2, u = u0/(1 - k u0 z) (checked in mpmath)."""
    a, b = 1.5, 0.25
    tau2 = 0.25 / (_K2 * 0.5 * 0.75)
    z = np.linspace(0.0, tau2, 11)
    prof = slab("horizontal", a, b, tau2, z=z)
    assert prof.branch == "rational" and prof.G == 2.0 and prof.kind == "II"
    with mp.workdps(40):
        k = 4 / (3 * mp.sqrt(3))
        u0 = mp.mpf(a) - 1
        for zi, p1, p3 in zip(z, prof.P[1], prof.P[3]):
            ref = 1 + u0 / (1 - k * u0 * mp.mpf(zi))
            assert abs(p1 - ref) <= 1e-14 * ref
            assert abs(p3 - (2 - ref)) <= 1e-14 * (2 - ref)
    assert abs(prof.C - 1 / (_K2 * 0.5)) < 1e-14
    # Neighbours on both sides: tan and coth, within 1e-11 of it.
    for f, br in ((1 - 1e-12, "tan"), (1 + 1e-12, "coth")):
        q = slab("horizontal", a, b, tau2 * f, z=z * f)
        assert q.branch == br
        assert np.max(np.abs(q.P - prof.P) / prof.P) < 1e-11


def test_profile_invariants():
    """BCs exact, G and sigma_zz constant, Eq. hp2, positivity, symmetry."""
    for a, b, d in [(3, 3, 10), (3, 0.1, 10), (0.5, 0.5, 100),
                    (1e6, 1e-8, 1.0), (1e-8, 1e-8, 1.0), (0.9, 1e-8, 1e3),
                    (2.0, 7.0, 5.0), (1.5, 0.4, 0.3)]:
        p = slab("horizontal", a, b, d)
        P = p.P
        assert P[0, 0] == P[1, 0] == a and P[3, -1] == P[4, -1] == b
        assert p.z[0] == 0.0 and p.z[-1] == d and np.all(np.diff(p.z) > 0)
        assert np.all(P >= 0) and p.physical and p.converged
        assert np.allclose(P[1] + P[3], p.G, rtol=4 * EPS, atol=0)
        assert np.ptp(p.sigma_zz) <= 16 * EPS * p.sigma_zz[0]
        assert np.allclose(p.sigma_zz, 1.5 * p.G, rtol=4 * EPS)
        assert np.array_equal(P[2], P[5]) and np.array_equal(P[0], P[1])
        assert np.allclose(P[2], (p.G + P[1] * P[3]) / (1 + p.G), rtol=4 * EPS)
        assert np.allclose(p.sigma_xx, 2 * P[2] + 0.5 * (P[1] + P[3]),
                           rtol=8 * EPS)
        assert np.max(np.abs(p.sigma_xz)) <= 4 * EPS * p.sigma_zz[0]
        # Reflection z -> d - z with P1 <-> P3 maps (a, b) to (b, a).
        m = slab("horizontal", b, a, d, z=d - p.z)
        # (d - (d - z) != z in floats: allow the z-rounding, 1e-15 G.)
        assert np.allclose(m.P[3], P[1], rtol=1e-13, atol=1e-15 * p.G)
        assert np.allclose(m.P[1], P[3], rtol=1e-13, atol=1e-15 * p.G)
        # The Boltzmann equation itself (Eq. discretemaster) is satisfied.
        R = boltzmann(P)
        assert np.max(np.abs(R[[2, 5]])) <= 1e-14 * np.max(P)


def test_ode_residual_finite_differences():
    """dP1/dz (6th-order central differences) = k (1 - P1 P3) (Eq. hp13)."""
    for a, b, d in [(3, 3, 10), (3, 0.1, 4), (0.5, 0.5, 20), (1.5, 0.4, 0.3),
                    (0.2, 4.0, 3.0)]:
        p = slab("horizontal", a, b, d)
        h = 1e-3 * min(1.0, d)
        z = np.linspace(4 * h, d - 4 * h, 50)
        c = np.array([-1, 9, -45, 0, 45, -9, 1]) / 60.0
        P1 = np.stack([p(z + j * h)[1] for j in range(-3, 4)])
        dP1 = (c @ P1) / h
        q = p(z)
        k = 2 * p.G / ((1 + p.G) * SQ3)
        rhs = k * (1 - q[1] * q[3])
        scale = np.max(np.abs(rhs)) + 1e-300
        assert np.max(np.abs(dP1 - rhs)) <= 1e-8 * scale


def test_deep_plateaus_flat():
    p = slab("horizontal", 3.0, 3.0, 100.0)
    assert p.C == 50.0
    top = (p.z > 5) & (p.z < 30)
    bot = (p.z > 70) & (p.z < 95)
    s = p.G / 2 + math.sqrt(p.G ** 2 / 4 - 1)
    assert np.ptp(p.P[1, top]) <= 6 * EPS and np.ptp(p.P[3, bot]) <= 6 * EPS
    assert np.allclose(p.P[1, top], s, rtol=2 * EPS)
    assert np.allclose(p.P[3, top], 1 / s, rtol=2 * EPS)
    assert np.max(np.abs(p.P[1, top] * p.P[3, top] - 1)) < 4 * EPS
    # sigma_xx: bump in the transition region (Fig. soln(a)).
    i = np.argmin(np.abs(p.z - 50.0))
    assert p.sigma_xx[i] > p.sigma_xx[top].max() + 0.5
    # Type III deep: plateau at (1, 1) in the middle, power-law edges.
    q = slab("horizontal", 0.5, 0.5, 1e4, z=[0.0, 100.0, 5000.0, 9900.0])
    assert abs(q.P[1, 2] - 1) < 1e-6 and abs(q.P[1, 1] - 1) > 1e-3
    assert q.C == pytest.approx(5000.0, rel=1e-14)


def test_extreme_densities_and_depths():
    """No overflow / cancellation for densities 1e-8..1e8 and d up to 1e4."""
    for a in [0.0, 1e-8, 1e-3, 0.5, 1.0, 2.0, 1e3, 1e8]:
        for b in [0.0, 1e-8, 0.7, 1.0, 1e8]:
            for d in [1e-4, 0.5, 10.0, 1e4]:
                p = slab("horizontal", a, b, d)
                assert np.all(np.isfinite(p.P)) and np.all(p.P >= 0)
                assert p.P[1, 0] == a and p.P[3, -1] == b
                if p.G > 0:
                    assert np.ptp(p.sigma_zz) <= 16 * EPS * p.sigma_zz[0]
    # P3(0) ~ 1/a far below P1 ~ a keeps its relative accuracy.
    p = slab("horizontal", 1e8, 1e8, 1e4, z=[0.0])
    assert p.P[3, 0] == pytest.approx(1e-8, rel=4 * EPS)


NEAR_FACE = [1e-12, 1e-9, 1e-6, 1e-3]


@pytest.mark.parametrize("a,b,d", [
    (0.0, 1e-8, 1e4), (1e-12, 1e-8, 1e4), (0.0, 0.5, 1e3), (1e-12, 0.5, 1e3),
    (1e-8, 0.5, 1e3), (0.0, 0.999, 10.0), (1e-8, 0.0, 1e4), (0.3, 1e-12, 1e3),
    (1e-8, 5.0, 100.0), (5.0, 1e-8, 100.0), (0.0, 3.0, 10.0),
    (1e-12, 1e12, 10.0), (1e12, 1e-12, 10.0)])
def test_small_density_at_its_face_vs_mpmath(a, b, d):
    """A density ~ k z next to the face it enters keeps ~1e-14 relative
    accuracy at z ~ 1e-12 (regression: with P1(0) = a < P3(d) = b the
    profile was evaluated at d - (d - z), relative error ulp(d)/z, 0.8 at
    a = 0, b = 1e-8, d = 1e4, z = 1e-12, while error_estimate said 3e-14).
    No allowance for the conditioning of z: these z and d - z are exact."""
    z = np.array([0.0] + NEAR_FACE + [d - v for v in NEAR_FACE[::-1]] + [d])
    prof = slab("horizontal", a, b, d, z=z)
    cl = _closed(prof)
    guess = (prof.G, cl.params.g) if prof.branch == "tan" else \
        cl.params.log_sM
    G, C, P1, P3, _ = reference(a, b, d, list(z), prof.branch, guess,
                                dps=60)
    assert abs(mp.mpf(prof.G) - G) <= 16 * EPS * G
    # P1 near the top and P3 near the bottom, where they are smallest.
    pairs = [(prof.P[1, i], P1[i]) for i in range(1, 5)] + \
        [(prof.P[3, i], P3[i]) for i in range(5, 9)]
    worst = max(float(abs(mp.mpf(x) - r) / r) for x, r in pairs)
    assert worst <= 1e-13
    assert worst <= prof.error_estimate
    # The leading terms P1 = a + k z (1 - a P3(0)) at the top, exactly.
    k = 2 * G / ((1 + G) * mp.sqrt(3))
    lead = mp.mpf(a) + k * mp.mpf(1e-12) * (1 - mp.mpf(a) * P3[0])
    assert abs(P1[1] - lead) <= 1e-10 * P1[1]


def test_error_estimate_catches_a_misevaluated_profile():
    """The flow-map check inside ``error_estimate`` bounds the error of
    densities evaluated at a rounded argument (the old d - (d - z) bug)."""
    for a, b, d in [(0.0, 1e-8, 1e4), (1e-12, 1e-8, 1e4), (1e-8, 0.5, 1e3),
                    (0.0, 0.5, 1e3), (1e-8, 5.0, 100.0)]:
        prof = slab("horizontal", a, b, d)
        cl = _closed(prof)
        z = np.union1d(prof.z, [1e-12, 1e-9])
        good = prof.at(z)
        bad = cl.evaluate(d - (d - z))
        bad[:, 0] = good.P[:, 0]                   # boundary value exact
        err = np.max(np.abs(bad[[1, 3]] - good.P[[1, 3]])
                     / np.where(good.P[[1, 3]] > 0, good.P[[1, 3]], 1.0))
        assert err > 1e-9                          # the rounding hurts ...
        assert cl.estimate(z, bad) >= err          # ... and is reported
        # The right one shows no defect: its estimate is the a priori one.
        assert good.error_estimate == cl.error_estimate < 1e-11
        assert good.error_estimate == cl.estimate(good.z, good.P)


def test_data_differences_correctly_rounded():
    """``a b - 1`` (Dekker product + fsum), ``2 - a - b`` (fsum) and the
    single subtractions equal the exactly rounded rational values, also for
    ``b`` within 1e-12 of ``1/a`` and for ``a, b`` from 1e-300 to 1e100."""
    from dfcn._slab_closed import _Data
    rng = np.random.default_rng(5)
    a = 10.0 ** rng.uniform(-300, 100, 3000)
    b = np.where(rng.random(3000) < 0.5, 10.0 ** rng.uniform(-300, 100, 3000),
                 (1 + rng.uniform(-1e-12, 1e-12, 3000)) / a)
    b = np.minimum(b, 1e100)
    for x, y in zip(np.r_[a, 1 + rng.uniform(-1e-9, 1e-9, 500)],
                    np.r_[b, 1 + rng.uniform(-1e-9, 1e-9, 500)]):
        x, y = float(x), float(y)
        D = _Data.of(x, y, 1.0)
        FM, Fm = Fraction(D.M), Fraction(D.m)
        assert D.Bm1 == float(FM * Fm - 1)
        assert D.tmab == float(2 - FM - Fm)
        assert (D.Mm1, D.one_m, D.Mmm) == (float(FM - 1), float(1 - Fm),
                                           float(FM - Fm))


def test_tiny_and_subnormal_data():
    """G ~ a + b ~ 1e-300: no floor on the root bracket (G was 2e-200)."""
    for a, b, d in [(1e-300, 1e-300, 1e-4), (1e-300, 0.0, 0.5),
                    (1e-200, 1e-200, 0.8), (1e-140, 1e-140, 0.5),
                    (1e-310, 0.0, 0.5)]:
        p = slab("horizontal", a, b, d)
        with mp.workdps(40):
            # Fusion terms ~G^2: the linear theory's G to a relative ~G.
            G = (mp.mpf(a) + b) / (1 - 2 * mp.mpf(d) / mp.sqrt(3))
        rel = 16 * EPS if a > 1e-300 else 1e-10        # subnormal digits
        assert abs(p.G - G) <= rel * G, (a, b, d, p.G)
        assert np.all(np.isfinite(p.P)) and np.all(p.P >= 0)
        assert p.P[1, 0] == a and p.P[3, -1] == b
    # Just above the 1e-150 switch the root finder gives the same G.
    p = slab("horizontal", 1e-148, 1e-148, 0.5)
    assert p.G == pytest.approx(2e-148 / (1 - 1 / SQ3), rel=16 * EPS)


def test_zero_load():
    p = slab("horizontal", 0.0, 0.0, 0.5)
    assert p.branch == "zero" and np.all(p.P == 0) and p.G == 0.0
    q = slab("horizontal", 0.0, 0.0, 2.0)
    assert q.branch == "tan" and q.G > 0 and "P = 0" in q.message
    # It is the limit of positive entering densities.
    r = slab("horizontal", 1e-12, 1e-12, 2.0, z=q.z)
    assert np.max(np.abs(r.P - q.P)) < 1e-10
    # Below sqrt(3)/2 the positive-data solutions vanish with the data.
    s = slab("horizontal", 1e-12, 1e-12, 0.8)
    assert s.G < 1e-10


def test_linear_theory():
    for d in [0.5, 0.8]:
        p = slab("horizontal", 2.0, 1.0, d, fusion=False)
        assert p.physical and p.branch == "linear"
        assert p.G == pytest.approx(3.0 / (1 - 2 * d / SQ3), rel=1e-14)
    p = slab("horizontal", 2.0, 1.0, 1.0, fusion=False)
    assert not p.physical and p.P[3, 0] < 0 and p.G < 0
    assert "unphysical" in p.message
    assert p.P[1, 0] == 2.0 and p.P[3, -1] == 1.0
    assert np.allclose(np.diff(p.P[1]) / np.diff(p.z), 2 * p.G / SQ3)
    # Even a huge P3 entering from below cannot keep P3(0) positive.
    q = slab("horizontal", 0.0, 1e6, 0.9, fusion=False)
    assert q.P[3, 0] < 0
    with pytest.raises(ValueError, match=r"depth .*resonance"):
        slab("horizontal", 1.0, 1.0, SQ3 / 2, fusion=False)
    # The numerical BVP without fusion agrees.
    r = slab("horizontal", {0: 2.0, 1: 2.0}, {3: 1.0, 4: 1.0}, 0.5,
             fusion=False, method="bvp", z=p.z[:1])
    assert r.P[3, 0] == pytest.approx(
        slab("horizontal", 2.0, 1.0, 0.5, fusion=False, z=[0.0]).P[3, 0],
        rel=1e-8)


# --- numerical BVP ----------------------------------------------------------

SOLNV_TOP = {0: 4.0, 1: 2.5, 5: 2.5}
SOLNV_BOT = {3: 4.0, 2: 2.5, 4: 2.5}


def _check_bvp(p):
    assert p.converged and p.method == "shooting"
    assert p.error_estimate < 1e-6
    st = p.star
    for n in st.top:
        assert abs(p.P[n, 0] - p.top[n]) <= 1e-12 * p.top[n]
    for n in st.bottom:
        assert abs(p.P[n, -1] - p.bottom[n]) <= 1e-12 * p.bottom[n]
    assert np.ptp(p.sigma_zz) <= 1e-12 * np.abs(p.sigma_zz).max()
    assert np.ptp(p.sigma_xz) <= 1e-12 * np.abs(p.sigma_zz).max()
    assert np.all(p.P > 0) and p.physical
    # Residual: integrate the ODE independently (DOP853) over a short
    # stretch from a mesh point and compare with the collocation solution.
    act = np.flatnonzero(st.vz != 0)
    lat = np.array(st.lateral, dtype=int)

    def full(y):
        P = np.zeros(6)
        P[act] = y
        for l in lat:
            P[l] = (P[(l + 1) % 6] + P[(l - 1) % 6]
                    + P[(l + 1) % 6] * P[(l - 1) % 6]) / (
                1 + P[(l + 2) % 6] + P[(l - 2) % 6])
        return P

    def f(z, y):
        return boltzmann(full(y))[act] / st.vz[act]

    for z0 in (0.5 * p.depth, 0.1 * p.depth):
        z1 = z0 + 0.25
        ivp = solve_ivp(f, (z0, z1), p(z0)[act, 0], method="DOP853",
                        rtol=1e-13, atol=1e-13)
        ref = ivp.y[:, -1]
        err = np.max(np.abs(p(z1)[act, 0] - ref) / ref)
        assert err < 1e-8, (z0, err)
    return p


def _near_fixed_point(P, tol):
    R = boltzmann(P)
    return np.max(np.abs(R)) < tol * np.max(P)


def test_fig_solnv():
    p = _check_bvp(slab("vertical", SOLNV_TOP, SOLNV_BOT, 10.0))
    z, P = p.z, p.P
    # x -> -x symmetric (P1 = P5, P2 = P4) and z -> d - z symmetric.
    assert np.allclose(P[1], P[5], rtol=1e-12) and np.allclose(P[2], P[4])
    mirror = p.at(10.0 - z).P[[3, 2, 1, 0, 5, 4]]
    assert np.allclose(mirror, P, rtol=1e-12)
    # Plateaus at fixed points (P_n P_n+3 = 1) between boundary layers and
    # the transition; sigma_xx bump in the middle.
    q = p.at([0.0, 1.0, 5.0])
    assert _near_fixed_point(q.P[:, 1], 1e-4)
    assert abs(q.P[0, 1] * q.P[3, 1] - 1) < 1e-3
    assert np.max(np.abs(q.P[:, 0] - q.P[:, 1])) > 0.3      # top layer
    assert q.sigma_xx[2] > q.sigma_xx[1] + 0.5
    assert not _near_fixed_point(q.P[:, 0], 1e-2)


def test_fig_solnv_deep():
    p = _check_bvp(slab("vertical", SOLNV_TOP, SOLNV_BOT, 100.0))
    q = p.at([25.0, 50.0])
    assert _near_fixed_point(q.P[:, 0], 1e-8)
    assert q.sigma_xx[1] > q.sigma_xx[0] + 0.5


def test_bvp_matches_closed_form():
    p = slab("horizontal", 3.0, 3.0, 10.0, method="bvp")
    _check_bvp(p)
    ref = slab("horizontal", 3.0, 3.0, 10.0, z=p.z)
    err = np.max(np.abs(p.P - ref.P) / ref.P)
    assert err <= p.error_estimate
    assert err < 1e-9
    q = slab("horizontal", 0.5, 2.0, 6.0, method="bvp")
    ref = slab("horizontal", 0.5, 2.0, 6.0, z=q.z)
    assert np.max(np.abs(q.P - ref.P) / ref.P) <= q.error_estimate


def test_horizontal_asymmetric_and_rotated():
    p = _check_bvp(slab("horizontal", {0: 3.0, 1: 1.0}, {3: 2.0, 4: 0.5}, 8.0))
    assert p.G is None and p.kind is None
    R = boltzmann(p.P)
    assert np.max(np.abs(R[[2, 5]])) < 1e-12 * p.P.max()
    assert abs(p.sigma_xz[0]) > 1e-3                     # sheared
    r = _check_bvp(slab(-0.3, 2.0, 1.5, 6.0))
    assert r.star == Star(-0.3)


def test_at_and_call():
    p = slab("horizontal", 3.0, 0.5, 7.0)
    z = np.array([0.0, 1.0, 3.5, 7.0])
    q = p.at(z)
    assert np.array_equal(q.z, z) and q.G == p.G
    assert np.array_equal(q.P, slab("horizontal", 3.0, 0.5, 7.0, z=z).P)
    assert np.array_equal(p(z), q.P)
    assert p(2.0).shape == (6, 1)
    v = slab("vertical", SOLNV_TOP, SOLNV_BOT, 3.0)
    assert np.allclose(v.at(v.z).P, v.P, rtol=1e-14)
    assert dfcn.slab is slab and dfcn.SlabProfile is SlabProfile


# --- bad input --------------------------------------------------------------

@pytest.mark.parametrize("kw,match", [
    (dict(top=-1.0), "top"),
    (dict(top=float("nan")), "top"),
    (dict(bottom=float("inf")), "bottom"),
    (dict(bottom=1e101), "bottom"),
    (dict(top="x"), "top"),
    (dict(top={0: 1.0}), "missing"),
    (dict(top={0: 1.0, 1: 1.0, 3: 1.0}), "direction 3"),
    (dict(bottom={3: 1.0, 4: -2.0}), r"bottom\[4\]"),
    (dict(top={0.0: 1.0, 1: 1.0}), "integers"),
    (dict(depth=0.0), "depth"),
    (dict(depth=-1.0), "depth"),
    (dict(depth=float("nan")), "depth"),
    (dict(depth=float("inf")), "depth"),
    (dict(star="diagonal"), "orientation"),
    (dict(z=[0.0, 11.0]), "z must lie"),
    (dict(z=[-0.1]), "z must lie"),
    (dict(z=[float("nan")]), "z"),
    (dict(tol=0.0), "tol"),
    (dict(method="shooting"), "method"),
    (dict(top={0: 1.0, 1: 2.0}, method="closed"), "method='closed'"),
    (dict(fusion="yes"), "fusion"),
])
def test_bad_input(kw, match):
    args = dict(star="horizontal", top=1.0, bottom=1.0, depth=10.0)
    args.update(kw)
    with pytest.raises(ValueError, match=match):
        slab(args.pop("star"), args.pop("top"), args.pop("bottom"),
             args.pop("depth"), **args)


def test_bad_input_at():
    p = slab("horizontal", 1.0, 2.0, 3.0)
    with pytest.raises(ValueError, match="z must lie"):
        p.at([4.0])
    with pytest.raises(ValueError, match="z must lie"):
        p(-1.0)
    with pytest.raises(ValueError, match="direction 0"):
        slab("vertical", {0: 1.0, 1: 1.0, 5: 1.0}, {0: 1.0, 2: 1.0, 4: 1.0}, 1)


# --- property-based sweep ---------------------------------------------------

from hypothesis import given, settings, strategies as st  # noqa: E402

_dens = st.one_of(
    st.floats(-8, 8).map(lambda e: 10.0 ** e),
    st.floats(-1e-6, 1e-6).map(lambda e: 1.0 + e),
    st.sampled_from([0.0, 1.0, 0.5, 2.0]))
_depth = st.floats(-4, 4).map(lambda e: 10.0 ** e)


@settings(max_examples=60, deadline=None)
@given(a=_dens, b=_dens, d=_depth)
def test_random_data_invariants_and_mpmath(a, b, d):
    p = slab("horizontal", a, b, d)
    assert np.all(np.isfinite(p.P)) and np.all(p.P >= 0) and p.converged
    assert p.P[1, 0] == a and p.P[3, -1] == b
    if p.G > 0:      # exact but for the boundary points (phase rounding)
        assert np.ptp(p.sigma_zz) <= max(16 * EPS, p.error_estimate) * \
            p.sigma_zz[0]
        assert np.ptp(p.sigma_zz[1:-1]) <= 16 * EPS * p.sigma_zz[0]
    if p.branch in ("tanh", "coth", "tan") and (p.G * p.G - 4) ** 2 > 1e-20:
        _compare_mp(a, b, d, nz=5)


def test_bvp_small_and_zero_data_follow_positive_branch():
    """The homotopy from P = 1 finds the positive solution for small data
    (continuation in depth from small data can land on a negative one)."""
    for a in (1e-6, 1e-3, 0.1):
        # (the estimate's conditioning part is pessimistic for the 1e-6
        # densities next to the faces: ~5e-9 against a true 5e-15)
        p = slab("horizontal", a, a, 5.0, method="bvp", tol=1e-8)
        ref = slab("horizontal", a, a, 5.0, z=p.z)
        assert p.converged and p.physical
        assert np.max(np.abs(p.P - ref.P) / ref.P) <= max(p.error_estimate,
                                                          1e-12)
    z = slab("horizontal", 0.0, 0.0, 0.5, method="bvp")
    assert np.all(z.P == 0) and z.physical and z.error_estimate == 0.0
    s = slab("horizontal", 0.0, 0.0, 5.0, method="bvp")
    ref = slab("horizontal", 0.0, 0.0, 5.0, z=s.z)
    assert np.max(np.abs(s.P - ref.P)) <= 1e-9 * ref.G


def test_bvp_failure_is_raised(monkeypatch):
    """A numerical slab that cannot be solved within its budget raises, with
    the data and what was reached in the message; no profile is returned."""
    import dfcn._slab_shooting as engine
    monkeypatch.setattr(engine, "_MAX_SEGMENTS", 3)
    with pytest.raises(SlabConvergenceError,
                       match=r"vertical star .*depth=4.*more than 3 shooting"):
        slab("vertical", SOLNV_TOP, SOLNV_BOT, 4.0)


# ---------------------------------------------------------------- regressions

def test_physical_ignores_rounding_of_zero_densities():
    """Regression: a linear (fusion=False) vertical slab with zero bottom
    data and d below the n = 6 critical depth 1.156 came out
    physical=False because collocation left P = -2e-20 where P = 0 is
    imposed.  Genuinely negative solutions stay unphysical."""
    ok = slab("vertical", 1.0, 0.0, 1.0, fusion=False)
    assert ok.converged and ok.physical and ok.message == ""
    assert ok.P.min() > -1e-15
    bad = slab("vertical", 1.0, 0.0, 3.0, fusion=False)
    assert not bad.physical and bad.P.min() < -0.1


def test_linear_theory_at_its_resonance_is_refused():
    """The linear slab problem (fusion=False) has no solution at d =
    sqrt(3)/2 for the horizontal star: refused naming the depth, for
    symmetric and asymmetric data alike."""
    for top in (1.0, {0: 1.0, 1: 2.0}):
        with pytest.raises(ValueError, match=r"depth .*resonance"):
            slab("horizontal", top, 0.0, math.sqrt(3) / 2, fusion=False)


@pytest.mark.parametrize("star, top, bottom, d", [
    ("horizontal", 3.0, 0.5, 4.0),              # closed form (tanh)
    ("horizontal", 0.5, 0.25, 10.0),            # closed form (tan)
    ("horizontal", {0: 2.0, 1: 1.0}, 0.5, 2.0),  # shooting
    ("vertical", 4.0, 4.0, 3.0),                # collocation
    (-0.3, 1.5, 0.5, 2.0),                      # a general star
])
def test_stress_fields_are_the_stress_of_the_densities(star, top, bottom, d):
    # The profile's stress uses cached per-star weights; it must be exactly
    # dfcn.star.stress of the returned P (also after .at).
    prof = slab(star, top, bottom, d)
    for p in (prof, prof.at(np.linspace(0.0, d, 9))):
        sig = dfcn.stress(p.star, p.P)
        assert np.array_equal(p.sigma_zz, sig.sigma_zz)
        assert np.array_equal(p.sigma_xx, sig.sigma_xx)
        assert np.array_equal(p.sigma_xz, sig.sigma_xz)


# --- speed-path invariants (lazy fields, lean construction, Brent port) -----

@pytest.mark.parametrize("a,b,d", [(3.0, 3.0, 1.0), (3.0, 3.0, 10.0),
                                   (3.0, 3.0, 100.0), (3.0, 3.0, 1000.0),
                                   (0.5, 0.25, 1.0), (0.5, 0.25, 10.0),
                                   (0.5, 0.25, 100.0), (0.5, 0.25, 1000.0)])
def test_benchmark_cases_vs_mpmath(a, b, d):
    """The benchmark's slabs (201 uniform depths) against the 50-digit
    closed form: the largest relative error is at the transition of the deep
    type-I slabs (z = d/2, where the float phase 2 k gamma z ~ 115-1150 is
    rounded): measured 3.2e-15 there, <= 1e-15 elsewhere."""
    z = np.linspace(0.0, d, 201)
    prof = slab("horizontal", a, b, d, z)
    cl = _closed(prof)
    guess = (prof.G, cl.params.g) if prof.branch == "tan" else \
        cl.params.log_sM
    pick = np.r_[0:201:8, 100, 200]                 # with the centre, d
    G, _, P1, P3, _ = reference(a, b, d, list(z[pick]), prof.branch, guess)
    worst = 0.0
    for j, i in enumerate(pick):
        P2 = (G + P1[j] * P3[j]) / (1 + G)
        for n, ref in ((1, P1[j]), (2, P2), (3, P3[j])):
            worst = max(worst, float(abs(mp.mpf(prof.P[n, i]) - ref) / ref))
    assert worst <= 4e-15
    assert worst <= prof.error_estimate


def test_deferred_fields_are_the_eager_values():
    """error_estimate and the stresses are computed on first access; the
    values, replace, ==, repr and .at() are those of eager fields."""
    import dataclasses
    from dfcn.slab import _Deferred
    for args in [(3.0, 3.0, 10.0), (0.5, 0.25, 10.0), (3.0, 0.1, 4.0),
                 (1.5, 0.25, 0.25 / (_K2 * 0.5 * 0.75)), (2.0, 0.5, 3.0),
                 (0.0, 0.0, 0.5)]:
        prof = slab("horizontal", *args)
        assert type(prof.__dict__["error_estimate"]) is _Deferred
        assert type(prof.__dict__["sigma_xx"]) is _Deferred
        cl = _closed(prof)
        assert prof.error_estimate == cl.estimate(prof.z, prof.P)
        assert type(prof.__dict__["error_estimate"]) is float
        sig = dfcn.stress(prof.star, prof.P)
        assert np.array_equal(prof.sigma_xx, sig.sigma_xx)
        assert np.array_equal(prof.sigma_zz, sig.sigma_zz)
        # Every field is set, as the generated __init__ would set it.
        names = [f.name for f in dataclasses.fields(SlabProfile)]
        assert set(prof.__dict__) == set(names)
        again = SlabProfile(**{n: getattr(prof, n) for n in names})
        assert again == prof and repr(again) == repr(prof)
        assert "error_estimate=" in repr(prof)
        q = dataclasses.replace(slab("horizontal", *args), message="x")
        assert q.error_estimate == prof.error_estimate and q.message == "x"
        z = np.linspace(0.0, args[2], 7)
        at = prof.at(z)
        assert at.error_estimate == cl.estimate(z, at.P)
        assert np.array_equal(at.sigma_zz, dfcn.stress(at.star, at.P).sigma_zz)
    with pytest.raises(dataclasses.FrozenInstanceError):
        prof.error_estimate = 0.0
    # Other methods set them eagerly; the field still reads the same.
    lin = slab("horizontal", 1.0, 1.0, 2.0, fusion=False)
    assert lin.error_estimate < 1e-11 and not lin.physical


def test_physical_uses_the_estimate_only_for_negative_densities():
    """A negative density within the (deferred) error estimate of the
    largest is rounding; beyond it the profile is unphysical."""
    from dfcn.slab import _Deferred, _finish
    star = Star("horizontal")
    base = dict(star=star, depth=1.0, top={0: 1.0, 1: 1.0},
                bottom={3: 1.0, 4: 1.0}, fusion=True, tol=1e-10)
    calls = []

    def estimate(z, P):
        calls.append(1)
        return 1e-8

    def make(low):
        def evaluate(z):
            P = np.ones((6, z.size))
            P[3, -1] = low
            return P
        return _finish(base, None, np.linspace(0.0, 1.0, 5), evaluate,
                       message="", estimate=estimate, G=None, C=None,
                       kind=None, branch=None, method="closed form",
                       converged=True)

    ok = make(0.0)
    assert ok.physical and not calls
    assert type(ok.__dict__["error_estimate"]) is _Deferred
    assert ok.error_estimate == 1e-8 and len(calls) == 1
    calls.clear()
    rounding = make(-1e-9)
    assert rounding.physical and rounding.message == "" and calls == [1]
    bad = make(-1e-6)
    assert not bad.physical and "unphysical" in bad.message


def test_brent_is_scipy_brentq():
    """The plain-float Brent loop returns scipy's brentq roots bit for bit
    (on the depth equations it is used for, and a few test functions)."""
    from scipy.optimize import brentq
    from dfcn._floats import brent as _brent
    from dfcn._slab_closed import (_BRENT, _BRENT_ANGLE, _Data, _F_log,
                                   _F_tan, _tan_phi, _tanh_pieces)
    fs = [(lambda x: x * x - 2.0, 0.0, 2.0, _BRENT),
          (math.cos, 0.0, 3.0, _BRENT),
          (lambda x: math.exp(x) - 1e-3 * x - 5.0, -10.0, 10.0, _BRENT),
          (lambda x: (x - 1.0) ** 3, -3.0, 2.0, _BRENT_ANGLE)]
    for a, b, d in [(3.0, 3.0, 1.0), (3.0, 0.5, 7.0), (1e6, 2e-6, 0.3)]:
        D = _Data.of(a, b, d)
        fs.append((lambda e, D=D: _F_log(D, _tanh_pieces(D, e)), -1e6,
                   math.log(D.M) + 1.0, _BRENT))
    for a, b, d in [(0.5, 0.25, 1.0), (0.1, 0.2, 1.0)]:
        D = _Data.of(a, b, d)
        fs.append((lambda p, D=D: _F_tan(D, _tan_phi(D, p)),
                   math.asin(0.5 * (a + b)), 0.25 * math.pi, _BRENT_ANGLE))
    for f, lo, hi, opts in fs:
        assert _brent(f, lo, hi, **opts) == brentq(f, lo, hi, **opts)


def test_profile_densities_are_read_only():
    """The deferred fields are computed from P later: P cannot change."""
    prof = slab("horizontal", 3.0, 3.0, 10.0)
    with pytest.raises(ValueError):
        prof.P[1, 0] = 0.0
    again = prof.at(np.linspace(0.0, 10.0, 5))
    with pytest.raises(ValueError):
        again.P[:] = 1.0
    assert np.allclose(again.sigma_zz, prof.sigma_zz[0])


@pytest.mark.parametrize("a, b, d, G", [
    (0.0, 0.1, 1e-310, 0.1), (0.05, 0.05, 1e-310, 0.1),
    (0.0, 1e-149, 1e-150, 1e-149), (1e-8, 1e-8, 1e-300, 2e-8)])
def test_root_finder_survives_underflowing_products(a, b, d, G):
    """Brent's sign test by comparison: with both F values tiny their
    product underflows, and a product test would lose the bracket (it
    returned G = sqrt 2 here)."""
    prof = slab("horizontal", a, b, d)
    assert prof.G == pytest.approx(G, rel=1e-12)
    assert prof.P[1, 0] == a and prof.P[3, -1] == b
    assert prof.P[3, 0] == pytest.approx(G - a, rel=1e-12)


def test_tiny_data_at_the_resonance_depth():
    """d = fl(sqrt 3 / 2): G = b / (1 - 2 d / sqrt 3) needs the gap to full
    relative accuracy (mpmath: 1.72599528741873e-284)."""
    d = math.sqrt(3.0) / 2
    mp.mp.dps = 60
    gap = 1 - 2 * mp.mpf(d) / mp.sqrt(3)
    ref = float(mp.mpf(1e-300) / gap)
    prof = slab("horizontal", 0.0, 1e-300, d)
    assert prof.G == pytest.approx(ref, rel=1e-12)
    assert prof.G == pytest.approx(1.72599528741873e-284, rel=1e-13)
    # subnormal data: no crash (the centre C is not resolvable there)
    tiny = slab("horizontal", 0.0, 5e-324, 1e-12)
    assert np.all(np.isfinite(tiny.P)) and tiny.P[3, -1] == 5e-324


def test_profiles_compare_by_value():
    a = slab("horizontal", 3.0, 3.0, 10.0)
    b = slab("horizontal", 3.0, 3.0, 10.0)
    assert a == b and not (a != b)
    assert a != slab("horizontal", 3.0, 2.0, 10.0)
    assert a != slab("horizontal", 3.0, 3.0, 10.0, z=np.linspace(0, 10, 7))
    with pytest.raises(TypeError):
        hash(a)
