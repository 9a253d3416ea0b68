"""The response close to and at the isotropic point (p -> 1, p = 1).

Independent reference: the decaying modes from the generalised eigenproblem
``(J - i q S) v = kappa C v`` (scipy.linalg.eig, infinite eigenvalues of the
singular ``C`` dropped; not dfcn.linear / dfcn.spectrum), integrated by
QUADPACK-style adaptive Gauss-Kronrod (scipy.integrate.quad_vec, tolerance
1e-12) on panels graded geometrically from ``q_low = min(1e-4, 1e-3 c / D)``
to the load's cut-off, and an 8-point Gauss rule on ``[0, q_low]``.
"""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from dfcn.fixed import fixed_point
from dfcn.response import (GaussianLoad, ResponseSolver, asymptotic_response,
                           response, slow_branches)

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from quad_reference import q_low as _q_low  # noqa: E402
from quad_reference import response_quadrature as _quad_reference  # noqa: E402

HH = GaussianLoad.hhresponse()
V0 = GaussianLoad.vertical_p0()
V15 = GaussianLoad.vertical_p1p5()


def _check(star, p, load, z, rtol=1e-6, nx=3):
    """The solver's estimate bounds its error against the reference at a
    few x (the scale: max |sigma_zz| on a window across the response)."""
    fp = fixed_point(star, p)
    s = ResponseSolver(star, p, load, rtol)
    xs = np.array([0.0, 0.4 + 0.6 * z, -1.0 - 1.1 * z])[:nx]
    r = s.evaluate(xs, z)
    ref = _quad_reference(fp, load, xs, z, _q_low(p, star))
    win = s.evaluate(np.linspace(-4 - 2 * z, 4 + 2 * z, 801), z)
    scale = np.abs(win.sigma_zz).max()
    got = np.stack([r.sigma_zz, r.sigma_xx, r.sigma_xz])
    err = np.abs(got - ref).max() / scale
    assert err <= r.error_estimate <= rtol, (err, r.error_estimate)
    assert win.error_estimate <= rtol
    return err


_FAST = [("horizontal", HH), ("vertical", V15)]


@pytest.mark.parametrize("star,load", _FAST)
@pytest.mark.parametrize("p", [1.01, 1.0001, 1.0])
@pytest.mark.parametrize("z", [0.5, 20.0])
def test_estimate_bounds_error(star, load, p, z):
    _check(star, p, load, z)


@pytest.mark.slow
@pytest.mark.parametrize("star,load", _FAST + [("vertical", V0)])
@pytest.mark.parametrize("p", [1.01, 1.001, 1.0001, 1.000001, 1.0])
@pytest.mark.parametrize("z", [0.0, 0.3, 5.0, 100.0])
def test_estimate_bounds_error_all(star, load, p, z):
    _check(star, p, load, z)


def test_tight_rtol_at_p_1():
    """rtol = 1e-10 (the polished eigen path) at p = 1 + 1e-4 and p = 1."""
    for p in (1.0001, 1.0):
        err = _check("horizontal", p, HH, 2.0, rtol=1e-10, nx=2)
        assert err < 1e-10


def test_issue_reference_at_p_1():
    """Issue 12: horizontal star, P0 = P1 = exp(-x^2 / 0.4), z = 10:
    sigma_zz(0) = 0.0036870 (an independent quadrature)."""
    r = response("horizontal", 1.0, HH, 0.0, 10.0, rtol=1e-8)
    assert float(r.sigma_zz) == pytest.approx(0.0036870, abs=5e-8)


def test_p_to_1_is_continuous():
    """The fields at p = 1 + 1e-7 are those at p = 1 to O(p - 1); so are
    the forces (the horizontal star's F_z = F_injected (1 - p^-2) -> 0)."""
    x = np.linspace(-12.0, 12.0, 241)
    for star, load in _FAST:
        a = response(star, 1.0, load, x, [0.0, 1.0, 30.0], rtol=1e-8)
        b = response(star, 1.0 + 1e-7, load, x, [0.0, 1.0, 30.0], rtol=1e-8)
        scale = np.abs(a.sigma_zz).max(axis=1)
        d = np.abs(a.sigma_zz - b.sigma_zz).max(axis=1) / scale
        assert np.all(d < 1e3 * 1e-7), d
        assert b.force_z == pytest.approx(a.force_z, abs=1e-6)
    # Closer than A = 1e-7 (but not at p = 1) the slow scale c / D is below
    # the eigen-solves' rounding: refused, naming the range.
    with pytest.raises(ValueError, match=r"need A = 0 \(p = 1 exactly\) or "
                       r"A >= 1e-07"):
        response("horizontal", 1.0 + 1e-9, HH, x, 1.0)
    assert response("horizontal", 1.0, HH, 0.0, 1.0).force_z == pytest.approx(
        0.0, abs=1e-14)


def test_graded_and_trapezoid_rules_agree(monkeypatch):
    """At p = 1.01 (D = 29) both wavenumber rules apply: the trapezoid
    rule with its alias control (forced by raising the switch) and the
    graded rule agree within their two estimates."""
    import sys
    mod = sys.modules["dfcn.response"]
    x = np.linspace(-20.0, 20.0, 401)
    z = np.array([0.0, 2.0, 40.0])
    g = ResponseSolver("vertical", 1.01, V15, 1e-8)
    monkeypatch.setattr(mod, "_D_GRADED", math.inf)
    t = ResponseSolver("vertical", 1.01, V15, 1e-8)
    assert g.graded and not t.graded
    a, b = g.evaluate(x, z), t.evaluate(x, z)
    scale = np.abs(b.sigma_zz).max(axis=1)
    for fa, fb in ((a.sigma_zz, b.sigma_zz), (a.sigma_xx, b.sigma_xx),
                   (a.sigma_xz, b.sigma_xz)):
        d = np.abs(fa - fb).max(axis=1) / scale
        assert np.all(d <= a.error_estimate + b.error_estimate), d


@pytest.mark.parametrize("star,load", _FAST)
def test_boundary_data_and_force_balance_at_p_1(star, load):
    """p = 1: the entering components are the load at z = 0, and the
    x-integral of sigma_zz and sigma_xz is the force from q = 0 at every
    depth (force balance; the tails are algebraic, see below)."""
    s = ResponseSolver(star, 1.0, load, 1e-8)
    x = np.linspace(-3.0, 3.0, 601)
    r = s.evaluate(x, 0.0)
    prof = load.profile(star, x)
    for n in s.star.top:
        np.testing.assert_allclose(r.P[n], prof[n], atol=1e-7)
    # At p = 1 both forces vanish (Q(0) has no component on the neutral
    # modes) and sigma_zz has depth-independent tails -A / x^2 (the |q|
    # cusp of Q(q) at q = 0): the integral over |x| <= X is F + 2 A / X, so
    # two windows extrapolate to F.
    assert s.force_z == pytest.approx(0.0, abs=1e-14)
    ints = []
    for X in (150.0, 300.0):
        x = np.linspace(-X, X, int(20 * X) + 1)
        r = s.evaluate(x, 1.0)
        ints.append(np.trapezoid(r.sigma_zz, x))
        assert np.trapezoid(r.sigma_xz, x) == pytest.approx(s.force_x, abs=1e-9)
    assert ints[0] > 1e-4                        # the tail is real ...
    assert 2 * ints[1] - ints[0] == pytest.approx(s.force_z, abs=1e-6)


def test_low_q_form_refused_at_p_1():
    for f in (lambda: slow_branches("horizontal", 1.0),
              lambda: asymptotic_response("vertical", 1.0, 0.0, 1.0, 1.0),
              lambda: slow_branches("vertical", anisotropy=0.0)):
        with pytest.raises(ValueError, match="isotropic fixed point: D is "
                           "infinite"):
            f()
    assert ResponseSolver("horizontal", 1.0, HH).branches is None


@pytest.mark.parametrize("star,load", [("vertical", V0), (-0.3, GaussianLoad(
    {0: 1.0, 5: 0.5}, 0.2)), ("horizontal", GaussianLoad({0: 1.0}, 0.3))])
def test_no_net_force_at_p_1(star, load):
    s = ResponseSolver(star, 1.0, load)
    assert abs(s.force_z) < 1e-14 and abs(s.force_x) < 1e-14


# ---------------------------------------------------------------------------
# What the explorer asks: the response's own extent, a cost hint
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("p", [3.0, 1.001, 1.0])
@pytest.mark.parametrize("z", [0.0, 1.0, 30.0])
def test_extent_frames_the_field(p, z):
    """Inside [lo, hi] the field reaches every value above fraction * peak;
    outside it (checked on a wide independent grid) it stays below."""
    s = ResponseSolver("horizontal", p, HH)
    e = s.extent(z, fraction=0.02)
    assert e.lo < e.x_peak < e.hi or e.lo <= e.x_peak <= e.hi
    wide = max(5 * (e.hi - e.lo), 20.0)
    x = np.linspace(-wide, wide, 4001)
    r = s.evaluate(x, z, fields="sigma_zz")
    a = np.abs(r.sigma_zz)
    assert a.max() == pytest.approx(e.peak, rel=1e-3)
    out = (x < e.lo) | (x > e.hi)
    assert a[out].max() < 0.02 * e.peak
    assert a[~out].max() >= 0.02 * e.peak
    # the window is not set by the slow tail (+-330 at p = 1.001 before)
    assert e.hi - e.lo < 10 * (z + 3)
    assert 0 <= e.tail < 0.02 and (e.tail_x < e.lo or e.tail_x > e.hi)
    assert e.tail_range == (math.inf if p == 1.0 else
                            pytest.approx(float(s._tail_range)))


def test_extent_value_errors():
    s = ResponseSolver("horizontal", 3.0, HH)
    with pytest.raises(ValueError, match=r"fraction must be in \(0, 0.5\]"):
        s.extent(1.0, fraction=0.0)
    with pytest.raises(ValueError, match="z must be >= 0"):
        s.extent(-1.0)


def test_cost_hint():
    """Method and slowness predicted without computing: a cold call at
    p = 1.0001 is not slow any more; a trapezoid grid over a wide x range at
    a narrow load is, and says why."""
    x = np.linspace(-8.0, 8.0, 1000)
    for p, method in ((3.0, "trapezoid"), (1.0001, "graded"), (1.0, "graded")):
        h = ResponseSolver("horizontal", p, HH).cost(x, 1.0)
        assert h.method == method and not h.slow and h.reason == ""
        assert 10 < h.nodes < 5000
    s = ResponseSolver("vertical", 2.0, GaussianLoad({0: 1.0}, 0.01))
    h = s.cost(np.linspace(-3000.0, 3000.0, 2001), np.linspace(0.0, 10.0, 50))
    assert h.slow and "wavenumber nodes" in h.reason


# ---------------------------------------------------------------------------
# Issue 17: a finite correct result or a ValueError naming the range
# ---------------------------------------------------------------------------

def test_huge_amplitudes_scale_exactly():
    """The response is linear in the amplitudes: 1e308 gives 1e308 times the
    unit response (no NaN, no warning), beyond double range a ValueError."""
    import warnings
    x = [0.0, 1.0]
    unit = response("horizontal", 3.0, GaussianLoad({0: 1.0, 1: 1.0}, 0.63), x, 1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        big = response("horizontal", 3.0, GaussianLoad({0: 1e300, 1: 1e300}, 0.63),
                       x, 1.0)
        neg = response("horizontal", 3.0, GaussianLoad({0: -1e308}, 0.63), x, 1.0)
    np.testing.assert_allclose(big.sigma_zz, 1e300 * unit.sigma_zz, rtol=1e-12)
    assert big.force_z == pytest.approx(1e300 * unit.force_z, rel=1e-12)
    assert np.all(np.isfinite(neg.sigma_zz)) and neg.force_z < 0
    with pytest.raises(ValueError, match="amplitudes are too large"):
        response("horizontal", 3.0, GaussianLoad({0: 1.7e308, 1: 1.7e308}, 0.63),
                 x, 0.0)


@pytest.mark.parametrize("kw,match", [
    (dict(x=[1e308, -1e308]), r"x must satisfy \|x\| <= 1e\+09"),
    (dict(z=1e308), r"z must satisfy \|z\| <= 1e\+09"),
    (dict(load=GaussianLoad({0: 1.0}, 1e-320)),
     r"load width must be in \[1e-06, 1e\+06\]"),
    (dict(load=GaussianLoad({0: 1.0}, 1e308)),
     r"load width must be in \[1e-06, 1e\+06\]"),
    (dict(p=0.5), "p must be >= 1"),
])
def test_out_of_range_inputs_name_the_range(kw, match):
    a = dict(star="horizontal", p=3.0, load=HH, x=[0.0, 1.0], z=1.0)
    a.update(kw)
    with pytest.raises(ValueError, match=match):
        response(a["star"], a["p"], a["load"], a["x"], a["z"])


def test_many_depths_in_blocks():
    """Depths beyond one block: the same values as block by block, memory
    bounded by the result (1e6 depths were a 3.8 GiB intermediate)."""
    s = ResponseSolver("horizontal", 3.0, HH)
    z = np.linspace(0.0, 20.0, 2500)
    r = s.evaluate([0.0, 0.5], z, fields="sigma_zz")
    assert r.sigma_zz.shape == (2500, 2) and r.error_estimate.shape == (2500,)
    part = s.evaluate([0.0, 0.5], z[1024:2048], fields="sigma_zz")
    np.testing.assert_array_equal(r.sigma_zz[1024:2048], part.sigma_zz)
    assert np.all(r.error_estimate <= 1e-6)


def test_fields_of_the_wrong_type():
    with pytest.raises(TypeError, match=r"fields must be 'all' or 'sigma_zz' "
                       r"\(a str\); got ndarray"):
        response("horizontal", 3.0, HH, 0.0, 1.0, fields=np.array([1, 2]))
