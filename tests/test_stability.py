"""Stability on hard inputs: a sweep over the edges of every solver's range.

Each case must give finite outputs that satisfy the physics invariants
(force balance, boundary conditions, fixed-point residual, Eq. hp2, the
trace of M(q)) with an error estimate that really bounds the error against
an independent high-precision reference, or a clear ``ValueError`` when the
input is outside the model.  References come from ``benchmarks/references.py``
(mpmath, 40+ digits; no dfcn code inside) and from closed forms evaluated in
mpmath here.
"""

import math
import sys
from pathlib import Path

import mpmath as mp
import numpy as np
import pytest

from dfcn import (GaussianLoad, Star, boltzmann, boltzmann_jacobian, fixed_point, low_q,
                  poisson_ratios, response, slab, spectrum)
from dfcn.linear import fourier_operator

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import references as refs  # noqa: E402


EPS = np.finfo(float).eps
P_HARD = (1 + 1e-9, 1 + 1e-6, 1.001, 1.5, 3.0, 10.0, 1e2, 1e3, 1e4)
DENSITIES = (0.0, 1e-8, 1e-4, 0.5, 1 - 1e-9, 1.0, 1 + 1e-9, 2.0, 1e4, 1e8)
DEPTHS = (1e-4, 1e-2, 1.0, 10.0, 100.0, 1e3, 1e4)
Q_HARD = np.r_[np.geomspace(1e-10, 1e4, 29)]


# ---------------------------------------------------------------------------
# Fixed points
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("orientation", ["horizontal", "vertical", -0.3])
def test_fixed_point_residual_and_null_space(orientation):
    star = Star(orientation)
    for p in P_HARD + tuple(1 / p for p in P_HARD):
        fp = fixed_point(star, p)
        P = fp.P
        assert np.all(np.isfinite(P)) and np.all(P > 0)
        scale = max(1.0, P.max()) ** 2
        assert np.abs(boltzmann(P)).max() <= 1e-14 * scale
        J = boltzmann_jacobian(P)
        nJ = np.abs(J).max()
        # Force balance: vz^T J = vx^T J = 0; the fixed set: J (P v) = 0.
        assert np.abs(star.vz @ J).max() <= 1e-14 * nJ
        assert np.abs(star.vx @ J).max() <= 1e-14 * nJ
        assert np.abs(J @ (P * star.vz)).max() <= 1e-14 * nJ * P.max()
        assert np.abs(J @ (P * star.vx)).max() <= 1e-14 * nJ * P.max()
        assert abs(fp.stress.sigma_xz) <= 1e-13 * fp.stress.sigma_zz


# ---------------------------------------------------------------------------
# Horizontal slab, closed form
# ---------------------------------------------------------------------------
_GL_T, _GL_W = np.polynomial.legendre.leggauss(16)


def _integral_residual(prof, a, b, d):
    """Largest |P1(z2) - P1(z1) - int k (1 - P1 P3) dz| / (allowed), over a
    few short intervals (Eq. hp13 in integral form, dP/dz never formed)."""
    G = prof.G
    k = 2 * G / ((1 + G) * math.sqrt(3))
    h = min(d, 0.05 / (1 + G))
    starts = {0.0, max(0.0, d - h), d / 3}
    if prof.C is not None and 0 <= prof.C - h / 2 <= d - h:
        starts.add(prof.C - h / 2)
    worst = 0.0
    for z1 in sorted(starts):
        z2 = min(d, z1 + h)
        nodes = z1 + (z2 - z1) * (_GL_T + 1) / 2
        P = prof(np.r_[z1, z2, nodes])
        f = k * (1 - P[1, 2:] * P[3, 2:])
        integral = (z2 - z1) / 2 * np.dot(_GL_W, f)
        lhs = P[1, 1] - P[1, 0]
        # Rounding of the depths themselves moves P by |f| * ulp(z).
        # The solver's own error estimate (relative, of P) enters as well.
        rel = max(1e-12, prof.error_estimate)
        allowed = rel * np.abs(P[1]).max() + 8 * EPS * max(z2, 1.0) * np.abs(f).max() \
            + 1e-13 * abs(integral)
        worst = max(worst, abs(lhs - integral) / allowed)
    return worst


@pytest.mark.parametrize("d", DEPTHS)
def test_horizontal_slab_sweep(d):
    for a in DENSITIES:
        for b in DENSITIES:
            prof = slab("horizontal", a, b, d)
            P, z = prof.P, prof.z
            where = f"a={a!r} b={b!r} d={d!r}"
            assert prof.converged and prof.method == "closed form", where
            assert np.all(np.isfinite(P)) and np.all(P >= 0), where
            assert z[0] == 0 and z[-1] == d and np.all(np.diff(z) >= 0), where
            assert np.isfinite(prof.error_estimate) and prof.error_estimate >= 0, where
            # Symmetric entering data stays symmetric: P0 = P1, P4 = P3, P5 = P2.
            assert np.array_equal(P[0], P[1]) and np.array_equal(P[4], P[3]), where
            assert np.array_equal(P[5], P[2]), where
            # Boundary conditions.
            assert P[1, 0] == pytest.approx(a, rel=1e-14, abs=0), where
            assert P[3, -1] == pytest.approx(b, rel=1e-14, abs=0), where
            if a == b == 0 and prof.G == 0:
                continue
            G = prof.G
            assert G > 0, where
            # G = P1 + P3 constant, Eq. hp2, sigma_zz constant (force balance).
            assert np.abs(P[1] + P[3] - G).max() <= 1e-12 * G, where
            hp2 = (G + P[1] * P[3]) / (1 + G)
            assert np.abs(P[2] - hp2).max() <= 1e-12 * hp2.max(), where
            szz = prof.sigma_zz
            assert np.ptp(szz) <= 1e-12 * szz.max(), where
            assert _integral_residual(prof, a, b, d) <= 1, where


@pytest.mark.parametrize("d", [100.0, 1e3, 1e4])
def test_deep_type_I_plateaus_are_fixed_points(d):
    """Deep symmetric slabs sit on the fixed line P1 P3 = 1 over most of the
    depth (Fig. soln(a)): the Boltzmann residual there vanishes to rounding."""
    # (a near 1 is not "deep": the relaxation length 1/(2 k gamma) ~ 1/(a - 1).)
    for a in (2.0, 3.0, 1e3):
        prof = slab("horizontal", a, a, d)
        # Away from the faces and from the transition at d/2.
        zz = np.array([0.02, 0.1, 0.2, 0.8, 0.9, 0.98]) * d
        P = prof(zz)
        assert np.abs(boltzmann(P)).max() <= 1e-13 * P.max() ** 2
        assert np.abs(P[1] * P[3] - 1).max() <= 1e-13
        assert np.ptp(P[1, :3]) <= 1e-14 * P[1, 0]       # flat, not noisy


SLAB_REF_CASES = [
    # kind, a, b, d: hard corners of Eq. solns (mpmath with the digits
    # exp(2 k gamma d) needs; see benchmarks/references.py)
    ("I", 3.0, 3.0, 1e3),
    ("I", 1 + 1e-9, 1 + 1e-9, 100.0),
    ("I", 50.0, 2.0, 30.0),
    ("I", 100.0, 0.05, 1.0),
    ("I", 2.0, 2.0, 1e-4),
    ("III", 1e-8, 1e-8, 1e4),
    ("III", 1 - 1e-9, 1 - 1e-9, 100.0),
    ("III", 0.999, 1e-6, 1e-4),
    ("III", 0.5, 0.25, 1e4),
    ("III", 1e-12, 1e-8, 1e4),
    ("III", 1e-12, 0.5, 1e3),
]


@pytest.mark.parametrize("kind,a,b,d", SLAB_REF_CASES)
def test_slab_error_estimate_bounds_true_error(kind, a, b, d):
    # Uniform depths plus points close to the top, where small densities live.
    z = np.union1d(refs.slab_z(d, 41), [v for v in (1e-6, 1e-3, 0.1) if v < d])
    ref = refs.slab_reference(kind, a, b, d, z)
    prof = slab("horizontal", a, b, d, z)
    assert prof.kind == kind
    assert prof.G == pytest.approx(ref["G"], rel=1e-12)
    err = max(np.max(np.abs(prof.P[n] - ref[key]) / np.abs(ref[key]))
              for n, key in ((1, "P1"), (2, "P2"), (3, "P3")))
    assert err <= 1e-12
    assert err <= prof.error_estimate


# ---------------------------------------------------------------------------
# Numerical slab (vertical star, asymmetric horizontal data)
# ---------------------------------------------------------------------------
NUMERICAL_CASES = [
    ("vertical", {0: 4.0, 1: 2.5, 5: 2.5}, {3: 4.0, 2: 2.5, 4: 2.5}, 1e-4),
    ("vertical", {0: 4.0, 1: 2.5, 5: 2.5}, {3: 4.0, 2: 2.5, 4: 2.5}, 1.0),
    ("vertical", 1e-8, 1e-8, 1.0),
    ("vertical", 1e3, 1.0, 1.0),
    ("horizontal", {0: 3.0, 1: 1.0}, {3: 2.0, 4: 0.5}, 1.0),
    (-0.3, 2.0, 2.0, 1.0),
]


def _check_numerical(orientation, top, bottom, d, tol):
    star = Star(orientation)
    try:
        prof = slab(star, top, bottom, d, tol=tol)
    except ValueError as exc:        # outside the model: must say which input
        assert any(w in str(exc) for w in ("top", "bottom", "depth", "tol"))
        return
    assert np.all(np.isfinite(prof.P))
    if not prof.converged:
        # An honest failure: reported, never a silent wrong answer.
        assert not prof.error_estimate <= tol and prof.message
        return
    P = prof.P
    top_d = top if isinstance(top, dict) else {n: top for n in star.top}
    bot_d = bottom if isinstance(bottom, dict) else {n: bottom for n in star.bottom}
    for n, v in top_d.items():
        assert P[n, 0] == pytest.approx(v, rel=10 * tol, abs=10 * tol * P.max())
    for n, v in bot_d.items():
        assert P[n, -1] == pytest.approx(v, rel=10 * tol, abs=10 * tol * P.max())
    szz = prof.sigma_zz
    assert np.ptp(szz) <= 10 * tol * np.abs(szz).max()
    assert np.ptp(prof.sigma_xz) <= 10 * tol * np.abs(szz).max()
    assert 0 <= prof.error_estimate <= 10 * tol
    assert np.all(P >= -10 * tol * P.max())


@pytest.mark.parametrize("orientation,top,bottom,d", NUMERICAL_CASES)
def test_numerical_slab_hard_cases(orientation, top, bottom, d):
    _check_numerical(orientation, top, bottom, d, 1e-8)


@pytest.mark.parametrize("d", [10.0, 100.0])
def test_numerical_slab_deep(d):
    _check_numerical("vertical", {0: 4.0, 1: 2.5, 5: 2.5},
                     {3: 4.0, 2: 2.5, 4: 2.5}, d, 1e-6)


# ---------------------------------------------------------------------------
# Spectrum and the low-q constants
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("orientation", ["horizontal", "vertical", -0.3])
def test_spectrum_hard_grid(orientation):
    star = Star(orientation)
    k = int(np.count_nonzero(star.vz))
    q = np.r_[-Q_HARD[::-1], Q_HARD]
    for p in P_HARD:
        kap = spectrum(star, p, q)
        assert kap.shape == (q.size, k)
        assert np.all(np.isfinite(kap))
        M = fourier_operator(fixed_point(star, p), q).M
        tr = np.trace(M, axis1=1, axis2=2)
        scale = np.abs(np.diagonal(M, axis1=1, axis2=2)).sum(axis=1)
        assert np.all(np.abs(kap.sum(axis=1) - tr) <= 1e-12 * scale), p
        # One decaying root per top-entering direction at every q != 0.
        assert np.all((kap.real < 0).sum(axis=1) == len(star.top)), p
        if star.symmetric:
            # M(-q) = conj(M(q)): the spectrum at -q is the conjugate set.
            pos, neg = kap[q.size // 2:], kap[:q.size // 2][::-1]
            for a_row, b_row in zip(pos, np.conj(neg)):
                a_s = a_row[np.lexsort((a_row.imag, a_row.real))]
                b_s = b_row[np.lexsort((b_row.imag, b_row.real))]
                # Backward-stable accuracy: relative to |kappa| and to the row's
                # largest root (the scale of M(q)).
                tol = 1e-12 * np.abs(a_s) + 32 * EPS * np.abs(a_s).max()
                assert np.all(np.abs(a_s - b_s) <= tol)


@pytest.mark.parametrize("orientation", ["horizontal", "vertical"])
def test_spectrum_against_mpmath_on_hard_points(orientation):
    star = Star(orientation)
    for p in (1 + 1e-6, 1.001, 3.0, 1e3):
        q = np.array([1e-8, 1e-3, 1.0, 1e3])
        kap = spectrum(star, p, q)
        for row, qq in zip(kap, q):
            ref = np.array(refs.mp_spectrum(orientation, p, float(qq)))
            got = row[np.lexsort((row.imag, row.real))]
            # Match each reference root to its nearest computed one.
            near = np.array([got[np.argmin(np.abs(got - r))] for r in ref])
            assert np.all(np.abs(np.abs(near) - np.abs(ref)) <= 1e-10 * np.abs(ref)), (p, qq)
            assert np.all(np.abs(near - ref) <= 1e-9 * np.abs(ref)), (p, qq)


def _mp_low_q(orientation, p):
    """Eq. hab / Eq. vab in mpmath at the exact float p."""
    with mp.workdps(40):
        p = mp.mpf(p)
        r = lambda n, s: p ** n + s * p ** -n  # noqa: E731
        if orientation == "horizontal":
            return float(4 / (mp.sqrt(3) * (p ** 2 - p ** -2))), float(1 / mp.sqrt(3))
        D = 6 * (2 * r(4, 1) + r(3, 1) + 8 * r(2, 1) + 9 * r(1, 1) + 14) / (
            (4 * r(1, 1) + 1) ** 2 * (2 * r(3, -1) + r(2, -1) - 2 * r(1, -1)))
        return float(D), float(mp.sqrt(3 / (4 * r(1, 1) + 1)))


@pytest.mark.parametrize("orientation", ["horizontal", "vertical"])
def test_low_q_hard_p(orientation):
    for p in P_HARD:
        D, c = low_q(orientation, p)
        D_ref, c_ref = _mp_low_q(orientation, p)
        assert D == pytest.approx(D_ref, rel=1e-10)
        assert c == pytest.approx(c_ref, rel=1e-12)
        assert c * c == pytest.approx(poisson_ratios(orientation, p)[1], rel=1e-10)
        # p < 1 is the z -> -z image: the slow pair grows (D < 0).
        D_inv, c_inv = low_q(orientation, 1 / p)
        assert np.isfinite(D_inv) and D_inv < 0
    with pytest.raises(ValueError, match="p"):
        low_q(orientation, 1.0)


# ---------------------------------------------------------------------------
# Response
# ---------------------------------------------------------------------------
def _window(star, p, width, zmax, n):
    D, c = low_q(star, p)
    half = 5 + 10 * width + 1.2 * c * zmax + 8 * math.sqrt(2 * D * zmax)
    return np.linspace(-half, half, n)


RESPONSE_CASES = [
    # star, p, load, depths, number of x points
    ("horizontal", 3.0, GaussianLoad.hhresponse(), (0.0, 1e-3, 1.0, 100.0), 4001),
    ("horizontal", 3.0, GaussianLoad({0: 1.0, 1: 1.0}, 0.01), (0.0, 0.01, 1.0), 8001),
    ("horizontal", 3.0, GaussianLoad({0: 1.0, 1: 1.0}, 10.0), (0.0, 10.0, 1e3), 4001),
    ("horizontal", 1.001, GaussianLoad({0: 1.0}, 0.5), (0.0, 10.0), 4001),
    ("horizontal", 1e4, GaussianLoad({0: 1.0, 1: 1.0}, 1.0), (0.0, 1.0, 100.0), 2001),
    ("vertical", 2.0, GaussianLoad.vertical_p0(), (0.0, 1.0, 100.0), 8001),
    ("vertical", 2.0, GaussianLoad.vertical_p1p5(), (0.0, 1.0, 100.0), 8001),
    (-0.3, 2.0, GaussianLoad({0: 1.0}, 0.3), (0.0, 1.0, 100.0), 4001),
]


@pytest.mark.parametrize("orientation,p,load,depths,nx", RESPONSE_CASES)
def test_response_hard_cases(orientation, p, load, depths, nx):
    star = Star(orientation)
    x = _window(star, p, load.width, max(depths), nx)
    res = response(star, p, load, x, np.array(depths), rtol=1e-8)
    for f in (res.P, res.sigma_zz, res.sigma_xx, res.sigma_xz, res.error_estimate):
        assert np.all(np.isfinite(f))
    assert np.all(res.error_estimate <= 1e-8)
    dx = x[1] - x[0]
    for i, z in enumerate(depths):
        szz, sxz = res.sigma_zz[i], res.sigma_xz[i]
        smax = np.abs(szz).max()
        # Force balance: int sigma_zz dx and int sigma_xz dx at every depth
        # equal the depth-independent totals (trapezoid rule: spectrally
        # accurate for these smooth, decaying fields).
        # The fields have algebraic tails at small depth (near p = 1 above
        # all); the mass beyond the window is ~ |x| |sigma| at its edges.
        edge = max(abs(szz[0]), abs(szz[-1]), abs(sxz[0]), abs(sxz[-1]))
        slack = 2 * x[-1] * (res.error_estimate[i] * smax + 2 * edge) \
            + 1e-10 * abs(res.force_z)
        assert np.trapezoid(szz, dx=dx) == pytest.approx(res.force_z, abs=slack), z
        assert np.trapezoid(sxz, dx=dx) == pytest.approx(res.force_x, abs=slack), z
    # Entering components at z = 0 are the load.
    amps = dict(load.amplitudes)
    if depths[0] == 0.0:
        shape = np.exp(-(x / load.width) ** 2)
        for n in star.top:
            want = amps.get(n, 0.0) * shape
            assert np.abs(res.P[n, 0] - want).max() <= 1e-7 * max(map(abs, amps.values()))
    if orientation == "horizontal" and amps.keys() == {0, 1} and amps[0] == amps[1]:
        # x -> -x symmetry of the P0 = P1 load: sigma_zz even, sigma_xz odd.
        tol = 1e-7 * np.abs(res.sigma_zz).max()
        assert np.abs(res.sigma_zz - res.sigma_zz[:, ::-1]).max() <= tol
        assert np.abs(res.sigma_xz + res.sigma_xz[:, ::-1]).max() <= tol


RESPONSE_REF_CASES = [
    # p, width, z: checked against the fine Gauss-Legendre reference, which
    # agrees with mpmath to ~1e-15 of max |sigma_zz| (benchmarks/run.py).
    pytest.param(3.0, math.sqrt(0.4), 1e4, marks=pytest.mark.slow),
    (1.01, math.sqrt(0.4), 100.0),
    (100.0, 1.0, 10.0),
    (1e3, 0.1, 1.0),
    (3.0, 10.0, 1.0),
]


@pytest.mark.parametrize("p,width,z", RESPONSE_REF_CASES)
@pytest.mark.parametrize("rtol", [1e-4, 1e-8])
@pytest.mark.parametrize("fields", ["all", "sigma_zz"])
def test_response_error_estimate_bounds_true_error(p, width, z, rtol, fields):
    star = Star("horizontal")
    x = _window(star, p, width, z, 401)
    ref = refs.response_reference_double(z, x, width, p=p)
    res = response(star, p, GaussianLoad({0: 1.0, 1: 1.0}, width), x, z,
                   rtol=rtol, fields=fields)
    err = np.abs(res.sigma_zz - ref).max() / np.abs(ref).max()
    # The double-precision reference is good to ~eps ||M|| z (it agrees with
    # mpmath to 5e-13 at z = 1e3): below that the comparison says nothing.
    ref_err = 2e-15 * max(1.0, z)
    assert err <= res.error_estimate + ref_err
    assert res.error_estimate <= rtol


@pytest.mark.slow
@pytest.mark.parametrize("rtol", [1e-6, 1e-8, 1e-10])
def test_response_narrow_load_error_estimate(rtol):
    """Width 0.01 at z = 0.01: q up to ~3e3 (the paper's recipe stops at 10).

    The reference agrees with mpmath (benchmarks/references.py,
    ``response_reference_mp``, 40 digits) to 2e-16 of max |sigma_zz| at
    x = -0.00885 and x = -3.54 (checked once, 90 s; too slow to repeat here).
    """
    star, p, width, z = Star("horizontal"), 3.0, 0.01, 0.01
    x = np.linspace(-3.5, 3.5, 201)
    ref = refs.response_reference_double(z, x, width, p=p)
    res = response(star, p, GaussianLoad({0: 1.0, 1: 1.0}, width), x, z, rtol=rtol)
    err = np.abs(res.sigma_zz - ref).max() / np.abs(ref).max()
    assert err <= res.error_estimate


# ---------------------------------------------------------------------------
# Outside the model: a clear ValueError naming the input
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("call,message", [
    (lambda: slab("horizontal", 1.0, 1.0, 0.0),
     "depth must be in (0, 1e15]; got 0.0"),
    (lambda: slab("horizontal", 1.0, 1.0, math.inf),
     "depth must be finite in (0, 1e15]; got inf"),
    (lambda: slab("horizontal", -1.0, 1.0, 1.0),
     "top must be >= 0 and <= 1e100 (or a mapping {direction: density}); "
     "got -1.0"),
    (lambda: slab("horizontal", 1.0, math.nan, 1.0),
     "bottom must be finite >= 0 and <= 1e100 (or a mapping {direction: "
     "density}); got nan"),
    (lambda: slab("horizontal", {3: 1.0}, 1.0, 1.0),
     "top: direction 3 does not enter the slab at the top of the horizontal "
     "star (entering directions: (0, 1))"),
    (lambda: slab("horizontal", 1.0, 1.0, 1.0, [0.5, 2.0]),
     "z must lie in [0, depth] = [0, 1]; got values in [0.5, 2]"),
    (lambda: slab("diagonal", 1.0, 1.0, 1.0),
     "orientation must be 'horizontal', 'vertical' or a finite angle phi in "
     "radians; got 'diagonal'"),
    (lambda: spectrum("horizontal", 3.0, [1.0, math.nan]),
     "q must hold finite values only (finite real wavenumbers, |q| <= 1e100)"),
    (lambda: spectrum("horizontal", 0.0, [1.0]),
     "p must be > 0 (P1 on the unsheared fixed line); got 0.0"),
    (lambda: spectrum("horizontal", -2.0, [1.0]),
     "p must be > 0 (P1 on the unsheared fixed line); got -2.0"),
    (lambda: response("horizontal", 0.5, GaussianLoad.hhresponse(), [0.0], 1.0),
     "p must be >= 1; got p = 0.5: for p < 1 the upward chains dominate and "
     "the slow branches grow with depth, so no decaying response exists"),
    (lambda: response("horizontal", 3.0, GaussianLoad.hhresponse(), [0.0], -1.0),
     "z must be >= 0 (depth below the loaded surface); got minimum -1.0"),
    (lambda: response("horizontal", 3.0, GaussianLoad.hhresponse(), [math.nan], 1.0),
     "x must hold finite values only (any finite value)"),
    (lambda: response("horizontal", 3.0, GaussianLoad.hhresponse(), [0.0], 1.0,
                      rtol=1e-14),
     "rtol must be in [1e-12, 0.1]; got 1e-14"),
    (lambda: response("horizontal", 3.0, GaussianLoad({2: 1.0}, 1.0), [0.0], 1.0),
     "load direction 2 does not enter at the top of Star('horizontal'): the "
     "top-entering directions are (0, 1)"),
    (lambda: GaussianLoad({0: 1.0}, 0.0), "width must be > 0; got 0.0"),
])
def test_outside_the_model_raises(call, message):
    """The whole message: the parameter, the allowed range, the value."""
    with pytest.raises(ValueError) as info:
        call()
    assert str(info.value) == message
