"""The nonlinear response (dfcn.nonlinear) against independent references:
the exact slab closed forms (Eq. solns), the linear theory (dfcn.response),
force balance, symmetry, and its own refinement."""

import numpy as np
import pytest

from dfcn import GaussianLoad, Star, fixed_point, response, slab, stress
from dfcn._nonlinear import Discretisation, ZMap, continuation
from dfcn.nonlinear import NonlinearSolveError, nonlinear_response


@pytest.mark.parametrize("eps, kind", [
    (3.0, "I"),
    pytest.param(-1.0, "II", marks=pytest.mark.slow),
    pytest.param(-2.5, "III", marks=pytest.mark.slow)])
def test_wide_load_centre_is_the_exact_slab(eps, kind):
    # w >> d: at x = 0 the columns are the uniform slab up to O((d/w)^2).
    d, p = 1.0, 3.0
    load = GaussianLoad({0: eps, 1: eps}, 2000.0)
    z = np.array([0.0, 0.1, 0.5, 1.0])
    r = nonlinear_response("horizontal", p, load, [0.0], z, depth=d,
                           rtol=1e-5)
    ref = slab("horizontal", p + eps, 1 / p, d, z)
    assert ref.kind == kind
    err = np.max(np.abs(r.P[:, :, 0] - ref.P)) / np.max(ref.P)
    assert err < 1e-5
    assert np.max(r.error_estimate) < 1e-5


def _linear_departure(eps):
    load = GaussianLoad.hhresponse(eps)
    x = np.linspace(-6.0, 6.0, 121)
    z = np.array([1.0, 3.0])
    r = nonlinear_response("horizontal", 3.0, load, x, z, rtol=1e-5)
    lin = response("horizontal", 3.0, GaussianLoad.hhresponse(1.0), x, z,
                   rtol=1e-9)
    dep = r.departure()
    scale = np.max(np.abs(lin.sigma_zz), axis=1)
    dev = np.max(np.abs(dep.sigma_zz / eps - lin.sigma_zz), axis=1) / scale
    return dev, r


@pytest.mark.slow
def test_weak_load_tends_to_linear_response_linearly():
    d1, r1 = _linear_departure(0.01)
    d2, r2 = _linear_departure(0.02)
    # second-order theory: the departure is proportional to the amplitude
    assert np.all(d1 < 0.01)
    np.testing.assert_allclose(d2 / d1, 2.0, rtol=0.05)
    assert np.all(r1.error_estimate < 1e-5)


@pytest.mark.slow
def test_force_balance_positivity_symmetry_strong_load():
    load = GaussianLoad.hhresponse(3.0)          # as large as P* itself
    x = np.linspace(-12.0, 12.0, 481)
    z = np.array([0.0, 0.3, 1.0, 2.0])
    r = nonlinear_response("horizontal", 3.0, load, x, z, depth=2.0,
                           rtol=1e-5)
    dx = x[1] - x[0]
    dep = r.departure()
    Fz = np.sum(dep.sigma_zz, axis=1) * dx
    Fx = np.sum(dep.sigma_xz, axis=1) * dx
    np.testing.assert_allclose(Fz, Fz[0], rtol=1e-6)
    assert np.max(np.abs(Fx)) < 1e-6 * Fz[0]
    assert np.all(r.P > 0)
    np.testing.assert_allclose(r.sigma_zz, r.sigma_zz[:, ::-1], atol=1e-6)
    np.testing.assert_allclose(r.sigma_xz, -r.sigma_xz[:, ::-1], atol=1e-6)
    assert r.newton_iterations >= 3 and r.linear_iterations >= r.newton_iterations


@pytest.mark.slow
def test_error_estimate_bounds_true_error():
    load = GaussianLoad.hhresponse(1.5)
    x = np.linspace(-3.0, 3.0, 61)
    z = np.array([0.2, 1.0, 2.0])
    rough = nonlinear_response("horizontal", 3.0, load, x, z, depth=2.0,
                               rtol=1e-3)
    fine = nonlinear_response("horizontal", 3.0, load, x, z, depth=2.0,
                              rtol=1e-6)
    peak = np.max(np.abs(fine.departure().sigma_zz), axis=1)
    true = np.max(np.abs(rough.sigma_zz - fine.sigma_zz), axis=1) / peak
    assert np.all(true <= rough.error_estimate)
    assert np.all(rough.error_estimate <= 1e-3)


def test_trapezoid_converges_at_second_order_and_richardson_at_fourth():
    star = Star("horizontal")
    fp = fixed_point(star, 3.0)
    load = GaussianLoad.hhresponse(1.0)
    zmap = ZMap(1.0, 4.0)
    sols = []
    for K in (8, 16, 32, 64):
        disc = Discretisation(star, fp.P, load.top_amplitudes(star),
                              load.width, 16.0, 64, zmap, K)
        u, t, *_ = continuation(disc, tol=1e-12, scale=1.0)
        assert t == 1.0
        sols.append(u[:, ::K // 8])
    diff = [np.max(np.abs(b - a)) for a, b in zip(sols[:-1], sols[1:])]
    assert 3.5 < diff[1] / diff[2] < 4.5
    rich = [b + (b - a) / 3 for a, b in zip(sols[:-1], sols[1:])]
    e = [np.max(np.abs(b - a)) for a, b in zip(rich[:-1], rich[1:])]
    assert e[0] / e[1] > 12


def test_bad_input():
    load = GaussianLoad.hhresponse(-4.0)
    with pytest.raises(ValueError, match=r"a_0 = -4.0.*>= -P\*_0 = -3.0"):
        nonlinear_response("horizontal", 3.0, load, [0.0], [1.0])
    good = GaussianLoad.hhresponse(0.1)
    with pytest.raises(ValueError, match="rtol must be in"):
        nonlinear_response("horizontal", 3.0, good, [0.0], [1.0], rtol=1.0)
    with pytest.raises(ValueError, match="depth must be in"):
        nonlinear_response("horizontal", 3.0, good, [0.0], [1.0], depth=-1)
    with pytest.raises(ValueError, match=r"z must lie in \[0, depth"):
        nonlinear_response("horizontal", 3.0, good, [0.0], [2.0], depth=1.0)
    with pytest.raises(ValueError, match="p must be > 1 for the semi"):
        nonlinear_response("horizontal", 0.5, good, [0.0], [1.0])
    with pytest.raises(ValueError, match="does not enter at the top"):
        nonlinear_response("vertical", 3.0, GaussianLoad({3: 0.1}, 1.0),
                           [0.0], [1.0])
    with pytest.raises(TypeError, match="GaussianLoad"):
        nonlinear_response("horizontal", 3.0, {0: 1.0}, [0.0], [1.0])


def test_callback_cancels():
    seen = []

    def cb(progress):
        seen.append(progress)
        return False

    with pytest.raises(NonlinearSolveError, match="cancelled") as info:
        nonlinear_response("horizontal", 3.0, GaussianLoad.hhresponse(1.0),
                           [0.0], [1.0], depth=1.0, rtol=1e-4, callback=cb)
    assert len(seen) == 1 and seen[0].stage == "newton"
    assert info.value.amplitude_reached == 0.0


@pytest.mark.slow
@pytest.mark.parametrize("star, p, load, depth, xmax, rtol", [
    ("vertical", 3.0, GaussianLoad.vertical_p0(1.0), 1.0, 6.0, 1e-3),
    ("vertical", 3.0, GaussianLoad.vertical_p1p5(0.5), 1.0, 6.0, 1e-2),
    (Star(-0.3), 2.0, GaussianLoad({0: 2.0, 1: 1.0}, 0.4), 1.5, 12.0, 1e-4),
    ("horizontal", 1.05, GaussianLoad.hhresponse(1.0), 2.0, 30.0, 1e-4),
    ("horizontal", 30.0, GaussianLoad.hhresponse(10.0), 1.0, 12.0, 1e-4),
    ("horizontal", 3.0, GaussianLoad({0: 3.0, 1: 3.0}, 0.05), 0.5, 3.0, 1e-3),
])
def test_hard_cases_force_balance_and_positivity(star, p, load, depth, xmax,
                                                 rtol):
    x = np.linspace(-xmax, xmax, int(100 * xmax) + 1)
    z = np.linspace(0.0, depth, 4)
    r = nonlinear_response(star, p, load, x, z, depth=depth, rtol=rtol)
    assert np.all(r.error_estimate < rtol)
    assert np.all(r.P > 0)
    dep = r.departure()
    dx = x[1] - x[0]
    Fz = np.sum(dep.sigma_zz, axis=1) * dx
    Fx = np.sum(dep.sigma_xz, axis=1) * dx
    np.testing.assert_allclose(Fz, Fz[0], rtol=rtol)
    np.testing.assert_allclose(Fx, Fx[0], atol=rtol * abs(Fz[0]))


@pytest.mark.slow
def test_tilted_fixed_point():
    star = Star("horizontal")
    fp = fixed_point(star, anisotropy=1.2, tilt=0.2)
    load = GaussianLoad({0: 1.0, 1: 0.5}, 0.5)
    x = np.linspace(-10.0, 10.0, 801)
    z = np.array([0.0, 0.5, 1.0])
    r = nonlinear_response(star, None, load, x, z, depth=1.0, rtol=1e-4,
                           anisotropy=1.2, tilt=0.2)
    assert r.fixed_point.tilt == fp.tilt
    dep = r.departure()
    Fz = np.sum(dep.sigma_zz, axis=1) * (x[1] - x[0])
    np.testing.assert_allclose(Fz, Fz[0], rtol=1e-4)
    # far from the load the background (sheared: sigma*_xz != 0) is back
    np.testing.assert_allclose(r.sigma_xz[:, 0], stress(star, fp.P).sigma_xz,
                               rtol=1e-4)
