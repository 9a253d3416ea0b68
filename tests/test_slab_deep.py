"""Numerical slabs (multiple shooting) on every star, deep and thin.

Independent checks: the closed forms of Eq. solns (horizontal, symmetric
data, forced through the numerical method), finite differences of the
returned profile against Eq. discretemaster, an independent DOP853
integration from the profile's own states, the fixed-set identities
``P_{n+1} P_{n-1} = P_n`` in the interior, and a much finer solve.
"""

import math
import pickle

import mpmath as mp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from dfcn.slab import SlabConvergenceError, slab
from dfcn.star import Star, boltzmann

from _mpslab import reference

EPS = np.finfo(float).eps

EXPLORER_TOP = {0: 3.0, 1: 3.0, 5: 1.0}          # the explorer's default
EXPLORER_BOT = {2: 1.0, 3: 3.0, 4: 3.0}
ASYM_TOP = {0: 2.0, 1: 1.0, 5: 0.5}
ASYM_BOT = {2: 0.2, 3: 1.5, 4: 3.0}

CASES = {
    "vertical-explorer": ("vertical", EXPLORER_TOP, EXPLORER_BOT),
    "vertical-asymmetric": ("vertical", ASYM_TOP, ASYM_BOT),
    "rotated-asymmetric": (-0.3, ASYM_TOP, ASYM_BOT),
    "horizontal-asymmetric": ("horizontal", {0: 3.0, 1: 1.0},
                              {3: 2.0, 4: 0.5}),
}


def _rel(a, b):
    return np.abs(a - b) / np.maximum(np.abs(b), 1e-12 * np.max(np.abs(b)))


def _check_profile(p, residual=1e-6):
    """Boundary data, force balance, positivity, and Eq. discretemaster by
    finite differences of the returned profile (independent of the
    solver's own discretisation)."""
    st, d = p.star, p.depth
    assert p.converged and p.physical and np.all(p.P > 0)
    for n, v in p.top.items():
        assert p.P[n, 0] == v
    for n, v in p.bottom.items():
        assert p.P[n, -1] == v
    scale = np.max(np.abs(p.sigma_zz))
    assert np.ptp(p.sigma_zz) <= 1e-12 * scale
    assert np.ptp(p.sigma_xz) <= 1e-12 * scale
    act = np.flatnonzero(st.vz != 0)
    # 6th-order central differences at depths spread over the slab,
    # including the layers (h well below the thinnest layer).
    h = 1e-3 * min(1.0, d) / max(1.0, np.max(p.P))
    z = np.unique(np.concatenate([
        np.linspace(4 * h, d - 4 * h, 40),
        np.geomspace(4 * h, 0.5 * d, 20), d - np.geomspace(4 * h, 0.5 * d, 20)]))
    c = np.array([-1, 9, -45, 0, 45, -9, 1]) / 60.0
    rows = np.stack([p(z + j * h) for j in range(-3, 4)])     # (7, 6, nz)
    dP = np.tensordot(c, rows, axes=1) / h
    rhs = boltzmann(p(z))[act] / st.vz[act][:, None]
    big = np.max(np.abs(rhs))
    assert np.max(np.abs(dP[act] - rhs)) <= residual * big
    # lateral densities (horizontal star) satisfy R_l = 0
    if st.lateral:
        R = boltzmann(p.P)
        assert np.max(np.abs(R[list(st.lateral)])) <= 1e-12 * np.max(p.P)
    # an independent integrator (DOP853) from the profile's state
    lat = np.array(st.lateral, dtype=int)

    def full(y):
        P = np.zeros(6)
        P[act] = y
        for l in lat:
            P[l] = (P[(l + 1) % 6] + P[(l - 1) % 6] + P[(l + 1) % 6]
                    * P[(l - 1) % 6]) / (1 + P[(l + 2) % 6] + P[(l - 2) % 6])
        return P

    def f(_, y):
        return boltzmann(full(y))[act] / st.vz[act]

    # (a short stretch: the growing modes, rate ~ 6 max P, amplify the
    # profile's own rounding along an initial-value integration)
    stretch = min(0.25, 0.5 * d, 0.1 / np.max(p.P))
    for z0 in (0.0, 0.3 * d):
        z1 = z0 + stretch
        ivp = solve_ivp(f, (z0, z1), p(z0)[act, 0], method="DOP853",
                        rtol=1e-13, atol=1e-13)
        assert np.max(_rel(p(z1)[act, 0], ivp.y[:, -1])) < 1e-8
    return p


@pytest.mark.parametrize("d", [20.0, 100.0, 1000.0, 1e4])
@pytest.mark.parametrize("case", sorted(CASES))
def test_deep_asymmetric_slabs(case, d):
    star, top, bottom = CASES[case]
    p = _check_profile(slab(star, top, bottom, d))
    # (at d = 1e4 the float z itself limits the accuracy in the layers)
    assert p.method == "shooting" and p.error_estimate <= max(
        p.tol, 1e-13 * d)
    if d < 100.0:
        return
    # The interior sits on the fixed set: the densities at d/4 obey the
    # identities of P_n = exp(A cos(theta_n - alpha)) and are the reported
    # fixed point.
    it = p.interior
    assert it is not None and it.star == p.star
    P = p(0.25 * d)[:, 0]
    assert np.max(np.abs(boltzmann(P))) <= 1e-9 * np.max(P)
    assert np.allclose(np.roll(P, -1) * np.roll(P, 1), P, rtol=1e-9)
    assert np.allclose(P * np.roll(P, 3), 1.0, rtol=1e-9)
    assert np.allclose(P, it.P, rtol=1e-9)
    assert np.allclose(it.fixed_point().P, it.P, rtol=1e-12)
    assert all(0.0 <= w < 5.0 for w in it.layer_widths)
    assert max(it.layer_widths) > 0.0


@pytest.mark.parametrize("d", [20.0, 1e4])
@pytest.mark.parametrize("case", ["vertical-explorer", "rotated-asymmetric"])
def test_estimate_bounds_the_error_of_a_finer_solve(case, d):
    star, top, bottom = CASES[case]
    fine = slab(star, top, bottom, d, tol=1e-11)
    for tol in (1e-4, 1e-8):
        rough = slab(star, top, bottom, d, tol=tol, z=fine.z)
        err = float(np.max(_rel(rough.P, fine.P)))
        assert err <= rough.error_estimate <= max(tol, 1e-13 * d)
    assert fine.error_estimate <= max(1e-11, 1e-13 * d)


def test_explorer_default_selects_a_tilted_fixed_point():
    """The explorer's default vertical data: its top data lie on the fixed
    set (A = 2 ln 3 / sqrt 3, alpha = pi/6, sheared), which the interior
    of a deep slab takes over; on the unsheared line there is no p."""
    p = slab("vertical", EXPLORER_TOP, EXPLORER_BOT, 100.0)
    it = p.interior
    assert it.anisotropy == pytest.approx(2 * math.log(3) / math.sqrt(3),
                                          rel=1e-10)
    assert it.tilt == pytest.approx(math.pi / 6, abs=1e-10)
    assert it.p is None and abs(p.sigma_xz[0]) > 0.1
    # Symmetric data (Fig. solnv): unsheared, p on the vertical line.
    q = slab("vertical", {0: 4.0, 1: 2.5, 5: 2.5}, {3: 4.0, 2: 2.5, 4: 2.5},
             100.0)
    assert abs(q.interior.tilt) < 1e-12 and q.interior.p is not None
    P = q.interior.P
    p1 = q.interior.p
    assert np.allclose(P, [p1 ** 2, p1, 1 / p1, p1 ** -2, 1 / p1, p1],
                       rtol=1e-12)


@pytest.mark.parametrize("d", [100.0, 1000.0, 1e4])
@pytest.mark.parametrize("a, b, kind", [(3.0, 3.0, "I"), (3.0, 0.5, "I"),
                                        (0.5, 3.0, "I"), (3.0, 0.1, "II"),
                                        (0.1, 3.0, "II"), (0.5, 0.3, "III")])
def test_numerical_method_vs_closed_forms(a, b, kind, d):
    """The shooting solver forced on the horizontal symmetric data, against
    Eq. solns, to the requested tolerance and within its own estimate.
    Type III (G < 2, no hyperbolic interior: the cost grows with d) at
    d = 1e4 is in the benchmark instead."""
    if kind == "III" and d > 1e3:
        pytest.skip("type III at d = 1e4 takes ~40 s (benchmark)")
    tol = 1e-10 if kind != "III" else 1e-8
    p = slab("horizontal", a, b, d, method="bvp", tol=tol)
    ref = slab("horizontal", a, b, d, z=p.z)
    assert ref.kind == kind and p.method == "shooting"
    err = float(np.max(_rel(p.P, ref.P)))
    assert err <= tol and err <= p.error_estimate <= max(tol, 1e-13 * d)
    if kind != "III":
        # the selected plateau is the closed form's (s or 1/s)
        s = 0.5 * ref.G + math.sqrt(0.25 * ref.G ** 2 - 1.0)
        want = s if ref.P[1, p.z.size // 4] > 1.0 else 1.0 / s
        assert p.interior.p == pytest.approx(want, rel=1e-12)
        assert ref.interior.p == pytest.approx(want, rel=1e-12)


@pytest.mark.parametrize("d", [1e-300, 1e-100, 1e-16, 1e-8, 1e-3])
@pytest.mark.parametrize("star, top, bottom", [
    ("vertical", {0: 4.0, 1: 2.5, 5: 2.5}, {2: 2.5, 3: 4.0, 4: 2.5}),
    (-0.3, ASYM_TOP, ASYM_BOT), ("horizontal", {0: 1.0, 1: 2.0}, 0.5)])
def test_thin_slabs(star, top, bottom, d):
    """The thin-slab limit: outgoing densities are the other face's
    entering ones plus d R(P*) (P* the entering data of both faces)."""
    p = slab(star, top, bottom, d)
    st = p.star
    assert np.all(np.isfinite(p.P)) and p.physical and p.converged
    assert p.error_estimate <= 1e-10
    Ps = np.zeros(6)
    for n, v in p.top.items():
        Ps[n] = v
    for n, v in p.bottom.items():
        Ps[n] = v
    for l in st.lateral:
        Ps[l] = (Ps[(l + 1) % 6] + Ps[(l - 1) % 6] + Ps[(l + 1) % 6]
                 * Ps[(l - 1) % 6]) / (1 + Ps[(l + 2) % 6] + Ps[(l - 2) % 6])
    R = boltzmann(Ps)
    rel = max(1e-10, 1e3 * d * d)       # the expansion's O(d^2) remainder
    for n in st.bottom:         # P_n(0) = P_n(d) - d R_n / vz_n + O(d^2)
        want = p.bottom[n] - d * R[n] / st.vz[n]
        assert p.P[n, 0] == pytest.approx(want, rel=rel, abs=1e-300)
    for n in st.top:
        want = p.top[n] + d * R[n] / st.vz[n]
        assert p.P[n, -1] == pytest.approx(want, rel=rel, abs=1e-300)


@pytest.mark.parametrize("star", ["vertical", -0.3, "horizontal"])
@pytest.mark.parametrize("top, bottom", [(1.0, 30.0), (1.0, 100.0),
                                         (100.0, 1.0)])
def test_extreme_data(star, top, bottom):
    p = slab(star, top, bottom, 1.0)
    _check_profile(p, residual=1e-5)
    assert p.error_estimate <= p.tol


def test_near_vertical_angle_and_pickling():
    """An angle of 1e-12 is a (barely) rotated star; the profile pickles."""
    p = _check_profile(slab(1e-12, 3.0, 3.0, 10.0))
    q = pickle.loads(pickle.dumps(p))
    assert q == p and np.array_equal(q(np.array([1.0, 5.0])),
                                      p(np.array([1.0, 5.0])))


def test_zero_data_gives_the_zero_solution_exactly():
    p = slab("vertical", 0.0, 0.0, 0.5)
    assert np.all(p.P == 0.0) and p.error_estimate == 0.0
    assert "P = 0" in p.message


def test_failure_names_what_was_reached(monkeypatch):
    import dfcn._slab_shooting as engine
    monkeypatch.setattr(engine, "_MAX_SEGMENTS", 5)
    with pytest.raises(SlabConvergenceError,
                       match=r"-0\.3.*depth=20.*more than 5 shooting"):
        slab(Star(-0.3), ASYM_TOP, ASYM_BOT, 20.0)


# --- error estimates that bound the error ------------------------------------

def test_linear_slab_estimate_bounds_its_error():
    """fusion=False, d = 1e12: sigma_zz = 3 G / 2 ~ 5e-12 is a difference of
    O(1) densities; the estimate covers it and the densities' error
    (exact rational arithmetic in mpmath)."""
    p = slab("horizontal", 3.0, 1.0, 1e12, fusion=False)
    spread = np.ptp(p.sigma_zz) / np.max(np.abs(p.sigma_zz))
    assert 1e-6 < spread <= p.error_estimate < 1e-1
    with mp.workdps(60):
        G = mp.mpf(4) / (1 - 2 * mp.mpf(1e12) / mp.sqrt(3))
        c = 2 * G / mp.sqrt(3)
        for i in range(0, p.z.size, 10):
            z = mp.mpf(p.z[i])
            P1, P3 = 3 + c * z, 1 + c * (mp.mpf(1e12) - z)
            for num, ref in ((p.P[1, i], P1), (p.P[3, i], P3)):
                floor = 1e-12 * float(np.max(np.abs(p.P)))
                err = float(abs(mp.mpf(num) - ref)) / max(float(abs(ref)),
                                                          floor)
                assert err <= p.error_estimate
            szz = 1.5 * (p.P[1, i] + p.P[3, i])
            assert float(abs(szz - 1.5 * G) / abs(1.5 * G)) <= \
                p.error_estimate


def test_closed_form_estimate_sane_at_extreme_phase():
    """a = 1e10, b = 3, d = 1e15: the uniform phase bound 32 eps (1 + 2 k
    gamma d) was 8e10; at the returned depths it is the pointwise one,
    and it bounds the error against 50-digit mpmath."""
    a, b, d = 1e10, 3.0, 1e15
    p = slab("horizontal", a, b, d)
    assert p.error_estimate < 1e-13
    cl = p._evaluate.__self__
    idx = np.r_[0:p.z.size:20, p.z.size - 3:p.z.size]
    G, C, P1, P3, _ = reference(a, b, d, list(p.z[idx]), p.branch,
                                cl.params.log_sM)
    worst = max(float(abs(mp.mpf(num) - ref) / ref)
                for j, i in enumerate(idx)
                for num, ref in ((p.P[1, i], P1[j]), (p.P[3, i], P3[j])))
    assert worst <= p.error_estimate
