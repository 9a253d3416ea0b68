"""The fixed set (Sec. 3, Sec. 5.1) and the two Poisson ratios."""

import mpmath as mp
import numpy as np
import pytest
from scipy.optimize import least_squares

from dfcn import (Star, boltzmann, fixed_point, fixed_set_tangent, poisson_ratios,
                  spectrum, stress)

P_GRID = np.geomspace(1.0, 1e3, 25)


def _scaled_residual(P):
    return np.abs(boltzmann(P)).max() / max(1.0, P.max() * P.max())


@pytest.mark.parametrize("orientation", ["horizontal", "vertical"])
def test_paper_lines(orientation):
    for p in np.concatenate([P_GRID, 1 / P_GRID]):
        fp = fixed_point(orientation, p)
        if orientation == "horizontal":
            expect = [p, p, 1, 1 / p, 1 / p, 1]
        else:
            expect = [p * p, p, 1 / p, 1 / p ** 2, 1 / p, p]
        assert np.allclose(fp.P, expect, rtol=1e-15, atol=0)
        assert fp.p == p
        assert _scaled_residual(fp.P) < 1e-15
        assert fp.stress.sigma_xz == pytest.approx(0, abs=1e-15 * fp.P.max())
        # Same point from the general family.
        g = fixed_point(orientation, anisotropy=fp.anisotropy, tilt=fp.tilt)
        assert np.allclose(g.P, fp.P, rtol=1e-12)


@pytest.mark.parametrize("orientation", ["horizontal", "vertical", -0.3, -0.07])
def test_general_family_is_a_zero(orientation):
    rng = np.random.default_rng(7)
    for A, alpha in zip(rng.uniform(0, 8, 40), rng.uniform(-np.pi, np.pi, 40)):
        fp = fixed_point(orientation, anisotropy=A, tilt=alpha)
        assert _scaled_residual(fp.P) < 4e-15


def test_family_is_an_exact_zero_in_high_precision():
    """The proof in dfcn.fixed, checked at 50 digits for an arbitrary star."""
    mp.mp.dps = 50
    try:
        for phi, A, alpha in [(-0.3, 2.5, 0.7), (-mp.pi / 6, 5, -1.2), (0, 0.3, 3)]:
            th = [n * mp.pi / 3 + phi for n in range(6)]
            P = [mp.e ** (A * mp.cos(t - alpha)) for t in th]
            for n in range(6):
                r = (-P[n] + P[(n + 1) % 6] + P[n - 1] + P[(n + 1) % 6] * P[n - 1]
                     - P[n] * (P[(n + 2) % 6] + P[n - 2]))
                assert abs(r) < mp.mpf(10) ** -45 * max(P) ** 2
    finally:
        mp.mp.dps = 15


@pytest.mark.parametrize("orientation", ["horizontal", "vertical", -0.3])
def test_no_other_positive_fixed_points(orientation):
    """Numerical search: random positive starts converge onto the family (F).

    A state is in the family iff its logs satisfy a_{n+1} + a_{n-1} = a_n.
    """
    rng = np.random.default_rng(11)
    found = 0
    for _ in range(60):
        x0 = rng.uniform(-3, 3, 6)
        sol = least_squares(lambda a: boltzmann(np.exp(a)) / np.exp(a), x0,
                            xtol=1e-15, ftol=1e-15, gtol=1e-15)
        if np.max(np.abs(sol.fun)) > 1e-10:
            continue  # did not converge to a zero
        found += 1
        a = sol.x
        assert np.max(np.abs(np.roll(a, -1) + np.roll(a, 1) - a)) < 1e-7
    assert found > 30


@pytest.mark.parametrize("orientation", [-0.3, -0.1, -0.5])
def test_rotated_star_unsheared_line(orientation):
    for p in [1.0 + 1e-8, 1.01, 2.0, 10.0, 1e3, 0.2]:
        fp = fixed_point(orientation, p)
        assert fp.P[1] == pytest.approx(p, rel=1e-13)
        assert abs(fp.stress.sigma_xz) < 1e-13 * fp.stress.sigma_zz
        assert _scaled_residual(fp.P) < 1e-14


def test_unsheared_tilt_for_given_anisotropy():
    fp = fixed_point(-0.3, anisotropy=3.0)
    assert abs(fp.stress.sigma_xz) < 1e-14 * fp.stress.sigma_zz
    assert fixed_point("vertical", anisotropy=3.0).tilt == 0.0
    sheared = fixed_point(-0.3, anisotropy=3.0, tilt=0.0)
    assert abs(sheared.stress.sigma_xz) > 1e-3


def _nu_horizontal(p):
    return (4 + p + 1 / p) / (3 * (p + 1 / p)), 1 / 3


def _nu_vertical(p):
    r1, r2 = p + 1 / p, p * p + 1 / (p * p)
    return 3 * r1 / (2 * r2 + r1), 3 / (1 + 4 * r1)


@pytest.mark.parametrize("orientation,formula", [("horizontal", _nu_horizontal),
                                                 ("vertical", _nu_vertical)])
def test_poisson_ratios_match_the_paper(orientation, formula):
    for p in np.concatenate([P_GRID, [1 + 1e-9, 1 + 1e-5]]):
        nu1, nu2 = poisson_ratios(orientation, p)
        e1, e2 = formula(p)
        assert nu1 == pytest.approx(e1, rel=2e-14)
        assert nu2 == pytest.approx(e2, rel=2e-13)


def test_poisson_ratio_limits():
    for o in ("horizontal", "vertical", -0.3):
        nu1, nu2 = poisson_ratios(o, 1.0)
        assert nu1 == pytest.approx(1.0, rel=1e-14)
        assert nu2 == pytest.approx(1 / 3, rel=1e-14)
    assert poisson_ratios("horizontal", 1e6)[0] == pytest.approx(1 / 3, rel=1e-5)
    assert poisson_ratios("vertical", 1e6)[1] < 1e-6


def test_nu2_of_rotated_star_by_finite_differences():
    """nu2 = d sigma_xx / d sigma_zz along the unsheared line, independently."""
    st = Star(-0.3)
    for p in [1.5, 4.0, 50.0]:
        h = 1e-5 * p
        s_hi = fixed_point(st, p + h).stress
        s_lo = fixed_point(st, p - h).stress
        fd = (s_hi.sigma_xx - s_lo.sigma_xx) / (s_hi.sigma_zz - s_lo.sigma_zz)
        assert poisson_ratios(st, p)[1] == pytest.approx(fd, rel=1e-7)


def test_tangent_is_in_the_null_space():
    from dfcn import boltzmann_jacobian
    for o in ("horizontal", "vertical", -0.3):
        fp = fixed_point(o, 2.5)
        J = boltzmann_jacobian(fp.P)
        t = fixed_set_tangent(fp)
        assert np.abs(J @ t).max() < 1e-13 * np.abs(J).max() * np.abs(t).max()
        st = fp.star
        for v in (fp.P * st.vz, fp.P * st.vx):
            assert np.abs(J @ v).max() < 1e-13 * np.abs(J).max() * np.abs(v).max()
        # Moving along the tangent keeps sigma_xz = 0 to first order.
        assert abs(stress(st, t).sigma_xz) < 1e-12 * stress(st, t).sigma_zz


_P_RANGE = "> 0 (P1 on the unsheared fixed line)"
_ARGUMENTS = ("give either p (> 0: P1 on the unsheared fixed line) or "
              "anisotropy (>= 0, optionally with tilt in radians), not both; "
              "tilt only with anisotropy")


@pytest.mark.parametrize("kwargs,message", [
    (dict(p=0.0), f"p must be {_P_RANGE}; got 0.0"),
    (dict(p=-1.0), f"p must be {_P_RANGE}; got -1.0"),
    (dict(p=np.nan), f"p must be finite {_P_RANGE}; got nan"),
    (dict(p=np.inf), f"p must be finite {_P_RANGE}; got inf"),
    (dict(p=10 ** 400), f"p must be finite {_P_RANGE}; got an integer of "
                        "401 digits"),
    (dict(p=1e305), "p must keep the fixed point's densities within e^-700 "
                    ".. e^700 (|ln p| <= 700 for the horizontal star); got "
                    "A = 810.9328551960003"),
    (dict(anisotropy=-1.0), "anisotropy must be >= 0; got -1.0"),
    (dict(anisotropy=np.nan), "anisotropy must be finite >= 0; got nan"),
    (dict(anisotropy=-10 ** 400), "anisotropy must be finite >= 0; got an "
                                  "integer of 401 digits"),
    (dict(anisotropy=1.0, tilt=np.inf), "tilt must be finite (any finite "
                                        "value); got inf"),
    (dict(p=2.0, anisotropy=1.0), _ARGUMENTS),
    (dict(p=2.0, tilt=0.1), _ARGUMENTS),
    ({}, _ARGUMENTS),
])
def test_bad_input_message_names_parameter_and_range(kwargs, message):
    for call in (lambda: fixed_point("horizontal", **kwargs),
                 lambda: spectrum("horizontal", q=[1.0], **kwargs)):
        with pytest.raises(ValueError) as info:
            call()
        assert str(info.value) == message


@pytest.mark.parametrize("kwargs", [dict(p="3"), dict(p=3j), dict(p=[3.0]),
                                    dict(p=True), dict(anisotropy="x"),
                                    dict(anisotropy=1.0, tilt="0")])
def test_wrong_type_is_a_type_error(kwargs):
    (name, value), = [(k, v) for k, v in kwargs.items()
                      if not isinstance(v, float)]
    rng = {"p": "> 0 (P1 on the unsheared fixed line)", "anisotropy": ">= 0",
           "tilt": "(any finite value)"}[name]
    with pytest.raises(TypeError) as info:
        fixed_point("horizontal", **kwargs)
    assert str(info.value) == f"{name} must be a real number {rng}; got {value!r}"
    # (also a ValueError, as every rejected input)
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize("tilt", [1e15, -3e12, 7.5, 1e300])
def test_any_finite_tilt_is_an_exact_fixed_point(tilt):
    """A huge tilt is the same direction as its exact remainder modulo 2 pi
    (a float reduction would be off by ~ tilt * 1e-16 and the densities no
    longer a fixed point)."""
    fp = fixed_point("horizontal", anisotropy=1.0, tilt=tilt)
    assert -np.pi < fp.tilt <= np.pi
    mp.mp.dps = 40
    ref = mp.atan2(mp.sin(mp.mpf(tilt)), mp.cos(mp.mpf(tilt)))
    assert abs(fp.tilt - float(ref)) < 1e-15
    assert np.abs(boltzmann(fp.P)).max() < 1e-14 * fp.P.max()


def test_fixed_set_tangent_needs_a_fixed_point():
    with pytest.raises(TypeError) as info:
        fixed_set_tangent(None)
    assert str(info.value) == ("fp must be a FixedPoint (see "
                               "dfcn.fixed_point); got NoneType")


# ---------------------------------------------------------------- regressions

@pytest.mark.parametrize("star,p", [("vertical", 1e-300), ("vertical", 1e200),
                                    ("horizontal", 5e-324), (-0.3, 1e305)])
def test_out_of_range_p_raises_before_overflow(star, p):
    """Regression: exp overflowed (FloatingPointError) before the range
    check; now a ValueError naming p and the allowed |ln p|."""
    with pytest.raises(ValueError, match=r"^p must .*\|ln p\| <="):
        fixed_point(star, p)
    with pytest.raises(ValueError, match="^anisotropy must"):
        fixed_point(star, anisotropy=2000.0)
    # The largest allowed ones still work, exactly on the paper's line.
    big = 1e150 if star == "vertical" else 1e300
    fp = fixed_point("vertical" if star == "vertical" else "horizontal", big)
    assert np.all(np.isfinite(fp.P)) and fp.P[1] == big


def test_poisson_ratios_refuses_p_and_anisotropy_together():
    """Regression: poisson_ratios(star, p, anisotropy=A) silently ignored p."""
    with pytest.raises(ValueError) as info:
        poisson_ratios("horizontal", 2.0, anisotropy=1.0)
    assert str(info.value) == _ARGUMENTS


def test_zero_dimensional_arrays_are_scalars():
    fp = fixed_point("horizontal", np.array(3.0))
    assert fp.P[1] == 3.0
    assert fixed_point("vertical", anisotropy=np.array(1)).anisotropy == 1.0
    with pytest.raises(TypeError, match=r"^p must be a real number > 0 "):
        fixed_point("horizontal", np.array([3.0]))


@pytest.mark.parametrize("A", [1.5, 1e-1, 1e-3, 1e-5, 1e-7, 1e-9])
def test_unsheared_tilt_accurate_near_isotropy(A):
    """Regression: the unsheared tilt of a rotated star was rounding noise
    for small A (alpha(1e-6) came out 2e-5 instead of 1.0e-14; it was set to
    0 below 1e-6).  30-digit reference: alpha ~ 0.0101 A^2."""
    mp.mp.dps = 40
    phi = mp.mpf(-0.3)
    th = [n * mp.pi / 3 + phi for n in range(6)]
    Am = mp.mpf(A)
    ref = mp.findroot(lambda a: sum(mp.sin(2 * t) * mp.exp(Am * mp.cos(t - a))
                                    for t in th) / Am ** 2, mp.mpf(0))
    fp = fixed_point(-0.3, anisotropy=A)
    assert abs(fp.tilt - float(ref)) <= 1e-15 + 1e-12 * abs(float(ref))
    assert abs(fp.stress.sigma_xz) < 1e-15 * fp.stress.sigma_zz


def test_poisson_ratios_is_a_named_result_that_unpacks():
    r = poisson_ratios("vertical", 2.0)
    nu1, nu2 = r
    assert (r.nu1, r.nu2) == (nu1, nu2) == (r[0], r[1]) and len(r) == 2
    assert r.fixed_point.p == 2.0
    # Vertical star closed forms (Sec. 5.1), r_n = p^n + p^-n.
    r1, r2 = 2.0 + 0.5, 4.0 + 0.25
    assert nu1 == pytest.approx(3 * r1 / (2 * r2 + r1), rel=1e-14)
    assert nu2 == pytest.approx(3 / (1 + 4 * r1), rel=1e-14)
