"""Tests of dfcn.spectrum: kappa(q), the low-q form, the decaying modes.

References: closed forms (Eq. hab, Eq. vab, nu2 of Sec. 5.1) and an
independent mpmath computation (40 digits) of the eigenvalues of the reduced
matrix of Eq. linearh, built from the exact fixed point with the horizontal
rows eliminated in mpmath.
"""

import importlib

import mpmath as mp
import numpy as np
import pytest

import dfcn
from dfcn.fixed import fixed_point, poisson_ratios
from dfcn.linear import fourier_operator
from dfcn import _charpoly, _deflation, _polyroots
from dfcn.spectrum import (DecayingModes, LowQ, decaying_modes, low_q,
                           spectrum)
from dfcn.star import Star
from _mpjac import mp_jacobian

# (dfcn.spectrum is the function; the module is reached by importlib.)
spectrum_module = importlib.import_module("dfcn.spectrum")
# The accurate path (batched eig + structured polishing), the reference the
# fast path is compared with.
_roots, _sort_rows = _deflation._roots, _deflation._sort_rows
_bivariate = _charpoly._bivariate

DPS = 40
P_GRID = [1 + 1e-6, 1.001, 1.1, 2.0, 3.0, 10.0, 1e3]
Q_GRID = [1e-8, 1e-6, 1e-3, 0.1, 1.0, 10.0, 1e3]
STARS = ["horizontal", "vertical", -0.3]
_EPS = np.finfo(float).eps


# --------------------------------------------------------------------------
# Independent mpmath reference
# --------------------------------------------------------------------------

def _mp_fixed(fp, p):
    """Exact (mp) densities and direction cosines of the fixed point."""
    star = fp.star
    phi = -mp.pi / 6 if star.is_horizontal else mp.mpf(star.phi)
    th = [n * mp.pi / 3 + phi for n in range(6)]
    if p is not None and star.symmetric:
        p = mp.mpf(p)
        P = ([p, p, 1, 1 / p, 1 / p, 1] if star.is_horizontal
             else [p * p, p, 1 / p, 1 / (p * p), 1 / p, p])
        P = [mp.mpf(x) for x in P]
    else:   # the family P_n = exp(A cos(theta_n - alpha)) is exact
        A, al = mp.mpf(fp.anisotropy), mp.mpf(fp.tilt)
        P = [mp.exp(A * mp.cos(t - al)) for t in th]
    tiny = mp.mpf(10) ** (-DPS + 5)
    vz = [mp.cos(t) if abs(mp.cos(t)) > tiny else mp.mpf(0) for t in th]
    vx = [mp.sin(t) for t in th]
    return P, vz, vx


def mp_eigs(fp, qs, p=None, vectors=False):
    """Eigenvalues (and right eigenvectors) of M(q) in mpmath."""
    with mp.workdps(DPS):
        P, vz, vx = _mp_fixed(fp, p)
        J = mp_jacobian(P)
        act = [n for n in range(6) if vz[n] != 0]
        lat = [n for n in range(6) if vz[n] == 0]
        out = []
        for q in qs:
            q = mp.mpf(q)
            A = J.copy()
            for i in range(6):
                A[i, i] -= 1j * q * vx[i]

            def sub(r, c):
                return mp.matrix([[A[i, j] for j in c] for i in r])
            Arr = sub(act, act)
            if lat:
                X = -mp.inverse(sub(lat, lat)) * sub(lat, act)
                Arr = Arr + sub(act, lat) * X
            k = len(act)
            M = mp.matrix(k, k)
            for i in range(k):
                for j in range(k):
                    M[i, j] = Arr[i, j] / vz[act[i]]
            if not vectors:
                out.append(list(mp.eig(M, left=False, right=False)))
                continue
            E, ER = mp.eig(M)
            vecs = []
            for j in range(k):
                vr = [ER[i, j] for i in range(k)]
                full = [mp.mpc(0)] * 6
                for i, a in enumerate(act):
                    full[a] = vr[i]
                if lat:
                    xl = X * mp.matrix(vr)
                    for i, l_ in enumerate(lat):
                        full[l_] = xl[i]
                vecs.append(full)
            out.append((E, vecs))
        return out


def _match_error(row, ref):
    """Largest relative distance from each reference root to its partner."""
    row = [complex(x) for x in row]
    worst = 0.0
    for r in sorted(ref, key=lambda z: -abs(z)):
        d = [abs(mp.mpc(x) - r) for x in row]
        i = min(range(len(d)), key=lambda j: d[j])
        worst = max(worst, float(d[i] / abs(r)))
        row.pop(i)
    return worst


@pytest.mark.parametrize("star", STARS)
@pytest.mark.parametrize("p", P_GRID)
def test_spectrum_matches_mpmath(star, p):
    fp = fixed_point(star, p)
    ours = spectrum(star, p, Q_GRID)
    ref = mp_eigs(fp, Q_GRID, p=p)
    for q, row, rr in zip(Q_GRID, ours, ref):
        err = _match_error(row, rr)
        assert err < 1e-10, (star, p, q, err)
        # moduli, as sorted sets
        assert np.allclose(np.sort(np.abs(row)),
                           np.sort([float(abs(x)) for x in rr]),
                           rtol=1e-10, atol=0)


@pytest.mark.parametrize("star", STARS)
@pytest.mark.parametrize("A, alpha", [(1.3, 0.4), (0.5, -1.0), (2.5, 2.0)])
def test_spectrum_general_fixed_point_matches_mpmath(star, A, alpha):
    fp = fixed_point(star, anisotropy=A, tilt=alpha)
    ours = spectrum(star, None, Q_GRID, anisotropy=A, tilt=alpha)
    ref = mp_eigs(fp, Q_GRID)
    for q, row, rr in zip(Q_GRID, ours, ref):
        assert _match_error(row, rr) < 1e-10, (star, A, alpha, q)


@pytest.mark.parametrize("star, p", [("horizontal", 1e3), ("vertical", 1e3),
                                     (-0.3, 1e3), ("vertical", 1 + 1e-6)])
def test_slow_real_part_full_relative_accuracy(star, p):
    """Re kappa = -D q^2 of the slow pair, far below eps |kappa|."""
    qs = [1e-10, 1e-8]
    fp = fixed_point(star, p)
    ours = spectrum(star, p, qs)
    for row, rr in zip(ours, mp_eigs(fp, qs, p=p)):
        slow_ref = sorted(rr, key=abs)[:2]
        slow = row[np.argsort(np.abs(row))[:2]]
        for r in slow_ref:
            got = slow[np.argmin(np.abs(slow - complex(r)))]
            assert abs(got.real - float(r.real)) < 1e-9 * abs(float(r.real))


# --------------------------------------------------------------------------
# Low-q form: Eq. hab, Eq. vab, c^2 = nu2, slope and curvature
# --------------------------------------------------------------------------

def _hab(p):
    with mp.workdps(DPS):
        p = mp.mpf(p)
        return (float(4 / (mp.sqrt(3) * (p ** 2 - p ** -2))),
                float(1 / mp.sqrt(3)))


def _vab(p):
    with mp.workdps(DPS):
        p = mp.mpf(p)

        def r(n, s):
            return p ** n + s * p ** -n
        D = (6 * (2 * r(4, 1) + r(3, 1) + 8 * r(2, 1) + 9 * r(1, 1) + 14)
             / ((4 * r(1, 1) + 1) ** 2
                * (2 * r(3, -1) + r(2, -1) - 2 * r(1, -1))))
        return float(D), float(mp.sqrt(3 / (4 * r(1, 1) + 1)))


@pytest.mark.parametrize("p", P_GRID + [0.5, 1 / 3, 1 - 1e-6, 1e-3])
def test_low_q_equals_eq_hab(p):
    D_ref, c_ref = _hab(p)
    D, c = low_q("horizontal", p)
    assert D == pytest.approx(D_ref, rel=1e-12)
    assert c == pytest.approx(c_ref, rel=1e-12)


@pytest.mark.parametrize("p", P_GRID + [0.5, 1 / 3, 1 - 1e-6, 1e-3])
def test_low_q_equals_eq_vab(p):
    D_ref, c_ref = _vab(p)
    res = low_q("vertical", p)
    assert isinstance(res, LowQ)
    D, c = res
    assert D == pytest.approx(D_ref, rel=1e-12)
    assert c == pytest.approx(c_ref, rel=1e-12)
    assert res.D_plus == pytest.approx(res.D_minus, rel=1e-12)
    assert res[0] == D and res[1] == c and len(res) == 2


@pytest.mark.parametrize("star", ["horizontal", "vertical"])
@pytest.mark.parametrize("p", [1.001, 1.1, 2.0, 5.0, 100.0])
def test_c_squared_is_nu2(star, p):
    _, c = low_q(star, p)
    _, nu2 = poisson_ratios(star, p)
    assert c ** 2 == pytest.approx(nu2, rel=1e-12)


@pytest.mark.parametrize("star", STARS)
@pytest.mark.parametrize("p", [1.1, 2.0, 3.0, 10.0])
def test_low_q_matches_spectrum_slope_and_curvature(star, p):
    lq = low_q(star, p)
    q = 1e-4
    row = spectrum(star, p, [q])[0]
    plus = row[np.argmin(np.abs(row - 1j * lq.c_plus * q))]
    minus = row[np.argmin(np.abs(row + 1j * lq.c_minus * q))]
    assert plus.imag / q == pytest.approx(lq.c_plus, rel=1e-6)
    assert -minus.imag / q == pytest.approx(lq.c_minus, rel=1e-6)
    assert -plus.real / q ** 2 == pytest.approx(lq.D_plus, rel=1e-3)
    assert -minus.real / q ** 2 == pytest.approx(lq.D_minus, rel=1e-3)
    # the O(q) correction of -Re kappa / q^2 really is O(q)
    row2 = spectrum(star, p, [q / 10])[0]
    plus2 = row2[np.argmin(np.abs(row2 - 1j * lq.c_plus * q / 10))]
    d1 = abs(-plus.real / q ** 2 - lq.D_plus)
    d2 = abs(-plus2.real / (q / 10) ** 2 - lq.D_plus)
    assert d2 < 0.2 * d1 + 1e-12 * lq.D_plus


def test_rotated_star_branches_differ():
    lq = low_q(-0.3, 2.0)
    assert lq.c_plus != pytest.approx(lq.c_minus, rel=1e-3)
    assert lq.D_plus != pytest.approx(lq.D_minus, rel=1e-3)
    assert lq.D == pytest.approx((lq.D_plus + lq.D_minus) / 2)
    assert lq.c == pytest.approx((lq.c_plus + lq.c_minus) / 2)
    assert np.all(np.abs(lq.mu.imag) < 1e-12 * np.abs(lq.mu.real))


def test_paper_limits_of_eq_vab():
    """The corrected large-p statements (module docstring)."""
    for p in [1e3, 1e4]:   # p <= 1e4: the linear theory's range (max P/min P <= 1e16)
        D, c = low_q("vertical", p)
        assert c == pytest.approx(np.sqrt(3 / (4 * p)), rel=3 / p)
        assert D == pytest.approx(3 / (8 * p), rel=3 / p)
        assert D == pytest.approx(c ** 2 / 2, rel=3 / p)
    eps = 1e-3
    D, c = low_q("vertical", 1 + eps)
    assert D == pytest.approx(1 / (3 * eps), rel=3 * eps)
    assert c == pytest.approx((1 - 2 * eps ** 2 / 9) / np.sqrt(3),
                              rel=eps ** 2)
    assert c == pytest.approx((1 - 2 / (81 * D ** 2)) / np.sqrt(3),
                              rel=eps ** 2)


def test_low_q_p_reciprocal_is_signed():
    for star in STARS:
        a, b = low_q(star, 3.0), low_q(star, 1 / 3)
        assert b.D == pytest.approx(-a.D, rel=1e-12)
        assert b.c == pytest.approx(a.c, rel=1e-12)


def test_low_q_isotropic_point_raises():
    for star in STARS:
        with pytest.raises(ValueError, match="p = 1"):
            low_q(star, 1.0)
    with pytest.raises(ValueError, match="isotropic"):
        low_q("vertical", None, anisotropy=0.0)


# --------------------------------------------------------------------------
# Counting, symmetries, structure
# --------------------------------------------------------------------------

QLOG = np.logspace(-9, 4, 131)


@pytest.mark.parametrize("star", STARS)
@pytest.mark.parametrize("p", [1 + 1e-9, 1.001, 1.5, 3.0, 10.0, 1e3, 1e4,
                               0.5, 1.0])
def test_exactly_m_decaying(star, p):
    m = len(Star(star).top)
    w = spectrum(star, p, QLOG)
    assert np.all(np.isfinite(w))
    assert np.all((w.real < 0).sum(axis=1) == m)
    assert np.all(w.real != 0)
    dm = decaying_modes(fixed_point(star, p), QLOG)
    assert dm.kappa.shape == (QLOG.size, m)
    assert dm.vectors.shape == (QLOG.size, 6, m)
    assert np.all(dm.kappa.real < 0)


def test_horizontal_two_vertical_three():
    assert spectrum("horizontal", 3.0, [1.0]).shape == (1, 4)
    assert spectrum("vertical", 3.0, [1.0]).shape == (1, 6)
    assert decaying_modes(fixed_point("horizontal", 3.0), 1.0).kappa.shape \
        == (1, 2)
    assert decaying_modes(fixed_point("vertical", 3.0), 1.0).kappa.shape \
        == (1, 3)


@pytest.mark.parametrize("star", STARS)
def test_negative_q_is_conjugate(star):
    q = np.array([1e-7, 0.3, 2.0, 50.0])
    a = spectrum(star, 2.0, q)
    b = spectrum(star, 2.0, -q)
    bc = np.conj(b)
    order = np.lexsort((bc.imag, bc.real), axis=-1)
    assert np.allclose(np.take_along_axis(bc, order, axis=1), a, rtol=1e-14,
                       atol=0)


@pytest.mark.parametrize("grid", ["coarse", "dense"])
@pytest.mark.parametrize("star", ["horizontal", "vertical"])
def test_mirror_symmetric_rows_closed_under_conjugation(star, grid):
    """Exact conjugate closure, on the accurate path (131 wavenumbers) and
    on the fast polynomial path (3000 wavenumbers)."""
    w = spectrum(star, 2.0, QLOG if grid == "coarse" else Q_LOG)
    wc = np.conj(w)
    order = np.lexsort((wc.imag, wc.real), axis=-1)
    assert np.array_equal(np.take_along_axis(wc, order, axis=1), w)


def test_rows_sorted_and_permutation_invariant():
    rng = np.random.default_rng(1)
    q = np.concatenate([QLOG, -QLOG[::7], [0.0]])
    perm = rng.permutation(q.size)
    for star in STARS:
        w = spectrum(star, 2.5, q)
        assert np.all(np.diff(w.real, axis=1) >= 0)
        assert np.allclose(spectrum(star, 2.5, q[perm]), w[perm], rtol=1e-13,
                           atol=0)


@pytest.mark.parametrize("star", STARS)
def test_reciprocal_p_is_rotation_by_pi(star):
    """P(1/p) is P(p) rotated by pi: kappa(1/p, q) = -conj(kappa(p, q))."""
    q = np.array([1e-6, 0.1, 1.0, 10.0])
    a = spectrum(star, 3.0, q)
    b = -np.conj(spectrum(star, 1 / 3, q))
    for ra, rb in zip(a, b):
        assert _match_error(rb, [mp.mpc(x) for x in ra]) < 1e-11


def test_q_zero_has_exact_neutral_roots():
    w = spectrum("horizontal", 3.0, [0.0])[0]
    assert np.sum(w == 0) == 2
    w = spectrum("vertical", 2.0, [0.0])[0]
    assert np.sum(w == 0) == 2
    w = spectrum("horizontal", 1.0, [0.0])[0]      # M(0) nilpotent at p = 1
    assert np.all(w == 0)
    w = spectrum("vertical", 1.0, [0.0])[0]
    assert np.sum(w == 0) == 4


@pytest.mark.parametrize("star", ["horizontal", "vertical"])
def test_isotropic_point_linear_slow_branch(star):
    """At p = 1 the two slow decaying roots are -|q| +- (2/9) q^2 (times i
    for the horizontal star) + O(q^3): linear dispersion down to q = 0."""
    for q in [1e-5, 1e-3, 1e-2]:
        for qs in (q, -q):
            row = spectrum(star, 1.0, [qs])[0]
            slow = row[row.real < 0]
            slow = slow[np.argsort(np.abs(slow))[:2]]
            dev = (slow + q) / q ** 2
            assert np.allclose(np.abs(dev), 2 / 9, rtol=0.05)
            if star == "horizontal":
                assert np.allclose(dev.real, 0, atol=0.05)
            else:
                assert np.allclose(dev.imag, 0, atol=1e-6)


# --------------------------------------------------------------------------
# Decaying modes: eigenvectors
# --------------------------------------------------------------------------

def _residual(fp, q, kappa, v):
    J = dfcn.boltzmann_jacobian(fp.P)
    S, C = np.diag(fp.star.vx), np.diag(fp.star.vz)
    T = J[None] - 1j * q[:, None, None] * S - kappa[:, None, None] * C
    return np.linalg.norm(T @ v[:, :, None], axis=(1, 2))


@pytest.mark.parametrize("star", STARS)
@pytest.mark.parametrize("p", [1.001, 3.0, 30.0])
def test_decaying_vectors_are_eigenvectors(star, p):
    fp = fixed_point(star, p)
    q = np.logspace(-6, 3, 40)
    dm = decaying_modes(fp, q)
    assert isinstance(dm, DecayingModes)
    scale = np.abs(fp.P).max() * 8 + q
    for j in range(dm.kappa.shape[1]):
        v = dm.vectors[:, :, j]
        assert np.allclose(np.linalg.norm(v, axis=1), 1.0, rtol=1e-14)
        res = _residual(fp, q, dm.kappa[:, j], v)
        assert np.all(res < 1e-12 * (scale + np.abs(dm.kappa[:, j])))


@pytest.mark.parametrize("star, p", [("horizontal", 3.0), ("vertical", 2.0),
                                     (-0.3, 2.0), ("vertical", 1.001)])
def test_slow_vectors_match_mpmath(star, p):
    """Accurate eigenvectors of the slow pair even at q = 1e-8."""
    fp = fixed_point(star, p)
    qs = [1e-8, 1e-3, 1.0]
    dm = decaying_modes(fp, qs)
    for i, (E, vecs) in enumerate(mp_eigs(fp, qs, p=p, vectors=True)):
        for j in range(dm.kappa.shape[1]):
            kap = dm.kappa[i, j]
            r = min(range(len(E)), key=lambda t: abs(complex(E[t]) - kap))
            ref = np.array([complex(x) for x in vecs[r]])
            ref /= np.linalg.norm(ref)
            overlap = abs(np.vdot(ref, dm.vectors[i, :, j]))
            assert overlap == pytest.approx(1.0, abs=1e-10), (i, j)


def test_decaying_modes_p_below_one_and_isotropic():
    """p < 1 and p = 1 still have m decaying roots (module docstring)."""
    for star in STARS:
        for p in [0.5, 1.0]:
            dm = decaying_modes(fixed_point(star, p), [1e-5, 1.0])
            assert dm.kappa.shape[1] == len(Star(star).top)
    # p < 1: the decaying roots are the fast ones (|kappa| = O(1) as q -> 0)
    dm = decaying_modes(fixed_point("horizontal", 0.5), [1e-6])
    assert np.all(np.abs(dm.kappa) > 0.5)


# --------------------------------------------------------------------------
# Regions A, B, C (Fig. hhspectrum) and Fig. hvspectrum
# --------------------------------------------------------------------------

def _slow_real(star, p, q):
    w = spectrum(star, p, q)
    neg = np.where(w.real < 0, w.real, -np.inf)
    return neg.max(axis=1)          # uppermost decaying real part


def test_regions_abc_horizontal_p_1001():
    p = 1.001
    D, c = low_q("horizontal", p)
    # A: quadratic for q << c / D ~ 1e-3
    qa = np.array([1e-7, 1e-6, 1e-5])
    assert np.allclose(-_slow_real("horizontal", p, qa) / qa ** 2, D,
                       rtol=0.05)
    q_ab = low_q("horizontal", p).q_AB
    assert q_ab == pytest.approx(1e-3, rel=0.01)
    assert np.all(-_slow_real("horizontal", p, [3 * q_ab])
                  < 0.4 * D * (3 * q_ab) ** 2)
    # B: linear between, Re kappa ~ -q (the isotropic -|q|), q ~ 0.03 .. 1
    qb = np.array([0.05, 0.1, 0.3])
    rb = -_slow_real("horizontal", p, qb)
    assert np.allclose(rb / qb, 1.0, atol=0.05)
    # C: a plateau of |Re kappa| at large q
    qc = np.array([100.0, 1000.0, 1e4])
    rc = -_slow_real("horizontal", p, qc)
    assert np.ptp(rc) < 0.01 * rc.mean()
    assert rc.mean() == pytest.approx(np.sqrt(12), rel=0.01)


def test_regions_horizontal_p_3():
    p = 3.0
    D, _ = low_q("horizontal", p)
    q = np.array([1e-3, 1e-2])
    assert np.allclose(-_slow_real("horizontal", p, q) / q ** 2, D, rtol=1e-3)
    # no q > 0 with Re kappa = 0: the uppermost decaying branch stays < 0
    assert np.all(_slow_real("horizontal", p, QLOG) < 0)


def test_hvspectrum_peak_near_2_5():
    """Vertical p = 2: the uppermost real branch has its broad local maximum
    at q ~ 2.5 (Fig. hvcontour), after the pair splits at q ~ 1.95."""
    q = np.linspace(1.0, 6.0, 2001)
    r = _slow_real("vertical", 2.0, q)
    inner = np.flatnonzero((r[1:-1] > r[:-2]) & (r[1:-1] > r[2:])) + 1
    assert inner.size == 1
    q_peak = q[inner[0]]
    assert 2.4 < q_peak < 2.65
    assert r[inner[0]] == pytest.approx(-0.8066, abs=2e-3)
    # p = 1.1 has no such peak near 2.5: Re kappa decreases there
    r11 = _slow_real("vertical", 1.1, np.array([2.0, 2.5, 3.0]))
    assert r11[0] > r11[1] > r11[2]


# --------------------------------------------------------------------------
# Input validation
# --------------------------------------------------------------------------

_FP = fixed_point("horizontal", 2.0)
_Q = "(finite real wavenumbers, |q| <= 1e100)"


@pytest.mark.parametrize("call, error, message", [
    (lambda: spectrum("horizontal", 2.0, [1.0, np.nan]), ValueError,
     f"q must hold finite values only {_Q}"),
    (lambda: spectrum("horizontal", 2.0, [np.inf]), ValueError,
     f"q must hold finite values only {_Q}"),
    (lambda: spectrum("horizontal", 2.0, [[1.0, 2.0]]), ValueError,
     "q must be a scalar or a 1-dimensional array of real wavenumbers; got "
     "shape (1, 2)"),
    (lambda: spectrum("vertical", 2, [[1, 2], [3]]), TypeError,
     f"q must be an array of real numbers {_Q}; got [[1, 2], [3]]"),
    (lambda: spectrum("vertical", 2, [1 + 1j]), TypeError,
     f"q must be an array of real numbers {_Q}; got [(1+1j)]"),
    (lambda: spectrum("horizontal", 2.0, [1e101]), ValueError,
     "q must satisfy |q| <= 1e100 (the eigenvalues grow like q); got max "
     "|q| = 1e+101"),
    (lambda: spectrum("horizontal", 2.0), ValueError,
     "q (array of real wavenumbers) is required"),
    (lambda: spectrum("diagonal", 2.0, [1.0]), ValueError,
     "orientation must be 'horizontal', 'vertical' or a finite angle phi in "
     "radians; got 'diagonal'"),
    (lambda: spectrum("vertical", 1e5, [1.0]), ValueError,
     "p = 100000.0 is too anisotropic for the linear theory (anisotropy A = "
     "23.025850929940454): the density ratio max P / min P must stay <= "
     "1e16 (1e-8 <= p <= 1e8 for the horizontal star, 1e-4 <= p <= 1e4 for "
     "the vertical one, A <= 18.42)"),
    (lambda: low_q("horizontal"), ValueError,
     "give either p (> 0: P1 on the unsheared fixed line) or anisotropy (>= "
     "0, optionally with tilt in radians), not both; tilt only with "
     "anisotropy"),
    (lambda: low_q("horizontal", None, anisotropy=-1.0), ValueError,
     "anisotropy must be >= 0; got -1.0"),
    (lambda: decaying_modes(_FP, [0.0, 1.0]), ValueError,
     "q must be nonzero: at q = 0 two modes are neutral (kappa = 0, force "
     "balance), so no mode set decays"),
    (lambda: decaying_modes("horizontal", [1.0]), TypeError,
     "fp must be a FixedPoint (see dfcn.fixed_point); got str"),
    (lambda: decaying_modes(_FP, ["a"]), TypeError,
     f"q must be an array of real numbers {_Q}; got ['a']"),
    (lambda: decaying_modes(_FP, [1.0], polish="no"), TypeError,
     "polish must be True or False; got 'no'"),
])
def test_rejected_input_names_parameter_and_range(call, error, message):
    with pytest.raises(error) as info:
        call()
    assert str(info.value) == message
    assert isinstance(info.value, ValueError)   # (TypeErrors too)


def test_spectrum_result_behaves_as_its_array():
    """Spectrum is a result with named fields that callers can still use as
    the array kappa (np.asarray, indexing, shape, arithmetic, ufuncs)."""
    q = np.array([0.1, 1.0, 3.0])
    s = spectrum("vertical", 2.0, q)
    assert isinstance(s, dfcn.Spectrum)
    assert s.q is not None and np.array_equal(s.q, q)
    assert s.fixed_point.p == 2.0 and s.fixed_point.star == Star("vertical")
    k = np.asarray(s)
    assert k is s.kappa and k.shape == s.shape == (3, 6) and len(s) == 3
    assert np.array_equal(s[1], k[1]) and np.array_equal(s[:, 0], k[:, 0])
    assert np.array_equal(s - s, np.zeros_like(k))
    assert np.array_equal(np.conj(s), np.conj(k))
    assert np.array_equal(s.real, k.real) and np.array_equal(s.imag, k.imag)
    assert np.array_equal(np.array([row for row in s]), k)


def test_many_wavenumbers_are_solved_in_blocks(monkeypatch):
    """Beyond the block size the wavenumbers are solved block by block
    (memory bounded); the result is the same to the accuracy contract."""
    q = np.r_[np.geomspace(1e-3, 1e3, 700), -np.linspace(0.01, 10, 300)]
    rng = np.random.default_rng(3)
    q = q[rng.permutation(q.size)]
    whole = spectrum("vertical", 2.0, q)
    modes = decaying_modes(fixed_point("vertical", 2.0), q, polish=False)
    monkeypatch.setattr(spectrum_module, "_CHUNK", 128)
    blocks = spectrum("vertical", 2.0, q)
    assert np.max(_rel_rows(whole.kappa, blocks.kappa)) < 1e-13
    fp = fixed_point("vertical", 2.0)
    mb = decaying_modes(fp, q, polish=False)
    # (blocks below 512 wavenumbers take plain eig: its absolute bound)
    bound = 1e3 * 16 * np.finfo(float).eps * _norm_M(fp, q)
    assert np.all(np.abs(mb.kappa - modes.kappa).max(axis=1) <= bound)
    overlap = np.abs(np.einsum("qnm,qnm->qm", modes.vectors.conj(),
                               mb.vectors))
    assert np.all(np.abs(overlap - 1) < 1e-10)


# --------------------------------------------------------------------------
# Fast path: characteristic polynomial, continuation in q, Newton
# --------------------------------------------------------------------------

Q_LIN = np.linspace(0.01, 10, 3000)
Q_LOG = np.logspace(-8, 3, 3000)


def _accurate(fp, q):
    """The accurate path (batched eig + structured Aberth), rows sorted."""
    return _sort_rows(_roots(fp, np.asarray(q, dtype=float)))


def _rel_rows(a, b):
    return np.max(np.abs(a - b) / np.abs(a), axis=1)


@pytest.mark.parametrize("star, p", [("horizontal", 3.0), ("vertical", 3.0),
                                     (-0.3, 2.0), ("vertical", 1 + 1e-6),
                                     ("horizontal", 1e3), ("vertical", 1e3)])
def test_characteristic_polynomial_is_the_determinant(star, p):
    fp = fixed_point(star, p)
    A, Aabs = _bivariate(fp)
    k = int(np.count_nonzero(fp.star.vz))
    assert A.shape == Aabs.shape == (7, k + 1)
    # force balance: no term of total degree 0 or 1, exactly
    assert A[0, 0] == A[1, 0] == A[0, 1] == 0.0
    if fp.star.symmetric:
        assert np.all(A[1::2] == 0.0)          # even in s = i q
    rng = np.random.default_rng(7)
    J = dfcn.boltzmann_jacobian(fp.P)
    S, C = np.diag(fp.star.vx), np.diag(fp.star.vz)
    a, b = np.arange(7)[:, None], np.arange(k + 1)[None, :]
    for _ in range(6):
        s, kap = rng.normal(size=2) + 1j * rng.normal(size=2)
        ref = np.linalg.det(J - s * S - kap * C)
        val = np.sum(A * s ** a * kap ** b)
        scale = np.sum(Aabs * abs(s) ** a * abs(kap) ** b)
        assert abs(val - ref) < 1e-12 * scale


@pytest.mark.parametrize("star", ["horizontal", "vertical"])
@pytest.mark.parametrize("p", [1 + 1e-6, 1.001, 3.0, 1e3])
def test_characteristic_polynomial_small_coefficients(star, p):
    """The O((p - 1)^2) quadratic part keeps full relative accuracy: its
    pencil gives c of Eq. hab / Eq. vab (c^2 = -A20 / A02)."""
    A, _ = _bivariate(fixed_point(star, p))
    c = np.sqrt(-A[2, 0] / A[0, 2])
    ref = _hab(p)[1] if star == "horizontal" else _vab(p)[1]
    assert c == pytest.approx(ref, rel=1e-12)


def _fast_cases():
    for star in STARS:
        for p in [1.1, 2.0, 3.0, 10.0, 1e3, 0.5]:
            yield star, dict(p=p)
        yield star, dict(anisotropy=1.3, tilt=0.4)


@pytest.mark.parametrize("star, kw", list(_fast_cases()))
def test_fast_path_agrees_with_accurate_path(star, kw):
    fp = fixed_point(star, kw.get("p"), anisotropy=kw.get("anisotropy"),
                     tilt=kw.get("tilt"))
    for q in (Q_LIN, Q_LOG):
        fast = spectrum(star, kw.get("p"), q, anisotropy=kw.get("anisotropy"),
                        tilt=kw.get("tilt"))
        assert np.max(_rel_rows(_accurate(fp, q), fast)) < 1e-12, (star, kw)


@pytest.mark.parametrize("star", ["horizontal", "vertical"])
@pytest.mark.parametrize("p", [1 + 1e-6, 1.001])
def test_fast_path_near_isotropic_point(star, p):
    """Near p = 1 both paths are within 1e-11; where they differ most, the
    fast path is the one that matches mpmath (the accurate path's plain eig
    is 1e-12 off there for the horizontal star)."""
    fp = fixed_point(star, p)
    for q in (Q_LIN, Q_LOG):
        fast = spectrum(star, p, q)
        diff = _rel_rows(_accurate(fp, q), fast)
        assert diff.max() < 1e-11
        worst = np.argsort(diff)[-2:]
        for i, rr in zip(worst, mp_eigs(fp, q[worst], p=p)):
            assert _match_error(fast[i], rr) < 1e-12, (q[i], diff[i])


@pytest.mark.parametrize("star, p", [("horizontal", 1e3), ("vertical", 1e3),
                                     (-0.3, 1e3), ("vertical", 1 + 1e-6),
                                     ("horizontal", 1 + 1e-6)])
def test_fast_path_dense_grid_matches_mpmath(star, p):
    """Every root 1e-10 relative, and Re kappa of the slow pair far below
    eps |kappa| (q = 1e-10), inside a dense continuation grid."""
    fp = fixed_point(star, p)
    picks = [1e-10] + Q_GRID
    q = np.sort(np.r_[picks, np.logspace(-10, 3, 2000)])
    w = spectrum(star, p, q)
    at = np.searchsorted(q, picks)
    ref = mp_eigs(fp, picks, p=p)
    for i, rr in zip(at, ref):
        assert _match_error(w[i], rr) < 1e-10, (star, p, q[i])
    row, rr = w[at[0]], ref[0]
    slow = row[np.argsort(np.abs(row))[:2]]
    for r in sorted(rr, key=abs)[:2]:
        got = slow[np.argmin(np.abs(slow - complex(r)))]
        assert abs(got.real - float(r.real)) < 1e-9 * abs(float(r.real))


def test_fast_path_permutation_sign_zero_and_huge_q():
    rng = np.random.default_rng(3)
    q = np.concatenate([Q_LOG, -Q_LIN, [0.0, 1e16]])
    perm = rng.permutation(q.size)
    for star in STARS:
        w = spectrum(star, 2.5, q)
        assert np.all(np.isfinite(w))
        assert np.array_equal(spectrum(star, 2.5, q[perm]), w[perm])
        neg = spectrum(star, 2.5, -q)
        nz = q != 0
        assert np.array_equal(_sort_rows(np.conj(neg[nz])), w[nz])
        assert np.sum(w[-2] == 0) == 2
        tail = _accurate(fixed_point(star, 2.5), q[-3:])
        assert np.max(_rel_rows(tail[[0, 2]], w[[-3, -1]])) < 1e-12


@pytest.mark.parametrize("call", [
    lambda: spectrum("horizontal", 1e9, [0.1]),
    lambda: spectrum("vertical", 1e5, [0.1]),
    lambda: low_q("horizontal", 1e20),
    lambda: low_q("vertical", 1e20),
    lambda: low_q("vertical", 1e100),
    lambda: spectrum("horizontal", 1e300, [0.1]),
    lambda: spectrum("horizontal", anisotropy=40.0, q=[0.1]),
])
def test_too_anisotropic_fixed_points_are_refused(call):
    """Beyond max P / min P = 1e16 the slow branch is rounding noise."""
    with pytest.raises(ValueError, match="too anisotropic"):
        call()


def test_huge_wavenumbers_are_refused():
    with pytest.raises(ValueError, match="q must satisfy"):
        spectrum("horizontal", 2.0, [1e300])
    assert np.all(np.isfinite(spectrum("horizontal", 2.0, [1e100])))


# --------------------------------------------------------------------------
# Lean path: decaying_modes(..., polish=False)
# --------------------------------------------------------------------------

def _norm_M(fp, q):
    M = fourier_operator(fp, q).M
    return np.sqrt(np.sum(np.abs(M) ** 2, axis=(1, 2)))


@pytest.mark.parametrize("star", STARS)
@pytest.mark.parametrize("p", [1 + 1e-9, 1.001, 1.5, 3.0, 10.0, 1e3, 1e4,
                               0.5, 1.0])
def test_lean_modes_absolute_accuracy(star, p):
    """Plain eig where it is well conditioned: the same modes as the
    accurate path to 1e3 * 16 eps ||M||; near-double roots (isotropic
    cluster) and unresolved signs are polished, so the count is exact."""
    fp = fixed_point(star, p)
    acc = decaying_modes(fp, QLOG)
    lean = decaying_modes(fp, QLOG, polish=False)
    assert lean.kappa.shape == acc.kappa.shape
    assert np.all(lean.kappa.real < 0)
    bound = 1e3 * 16 * np.finfo(float).eps * _norm_M(fp, QLOG)
    assert np.all(np.abs(lean.kappa - acc.kappa).max(axis=1) <= bound)
    overlap = np.abs(np.einsum("qnm,qnm->qm", acc.vectors.conj(),
                               lean.vectors))
    assert np.all(np.abs(overlap - 1) < 1e-10)
    assert np.allclose(np.linalg.norm(lean.vectors, axis=1), 1.0, rtol=1e-14)


@pytest.mark.parametrize("star, p", [("horizontal", 3.0), ("vertical", 1.001),
                                     (-0.3, 1e3)])
def test_lean_modes_match_mpmath(star, p):
    """Against 40-digit mpmath: absolute error of every decaying root below
    1e3 * 16 eps ||M|| (the lean path's promise), also at q = 1e-8."""
    fp = fixed_point(star, p)
    qs = np.array([1e-8, 1e-4, 0.05, 1.0, 30.0])
    dm = decaying_modes(fp, qs, polish=False)
    bound = 1e3 * 16 * np.finfo(float).eps * _norm_M(fp, qs)
    for i, ref in enumerate(mp_eigs(fp, qs, p=p)):
        for kap in dm.kappa[i]:
            d = min(abs(mp.mpc(kap) - r) for r in ref)
            assert float(d) <= bound[i], (qs[i], kap)


# --------------------------------------------------------------------------
# Short batches of quartics (Ferrari seeds) and the lean vectors
# --------------------------------------------------------------------------

@pytest.mark.parametrize("p", [1 + 1e-6, 1.001, 1.1, 2.0, 3.0, 10.0, 1e3,
                               0.5])
def test_direct_quartic_path_agrees_with_accurate_path(p):
    """Up to _DIRECT_MAX wavenumbers the horizontal star's quartic is seeded
    by Ferrari's formulas (no continuation): the same roots as the accurate
    path, also at q = 1e-8 and near the isotropic point."""
    fp = fixed_point("horizontal", p)
    tol = 1e-11 if p < 1.01 else 1e-12
    for q in (Q_LIN[::3], Q_LOG[::3], np.array([1e-8, 0.3, 5.0])):
        assert q.size <= spectrum_module._DIRECT_MAX
        fast = spectrum("horizontal", p, q)
        assert np.max(_rel_rows(_accurate(fp, q), fast)) < tol, (p, q.size)
        if fp.star.symmetric:
            # exact conjugate pairs
            assert np.array_equal(_sort_rows(np.conj(fast)), fast)


def test_quartic_seeds_random_polynomials():
    """Ferrari's formulas and Newton recover the roots of random monic
    quartics (complex coefficients, and real ones with conjugate pairs)."""
    rng = np.random.default_rng(11)
    roots = rng.normal(size=(4, 300)) + 1j * rng.normal(size=(4, 300))
    roots[:, :100] = np.stack([roots[0, :100], roots[0, :100].conj(),
                               roots[2, :100].real + 0j,
                               roots[3, :100].real + 0j])
    e = np.stack([np.poly(r)[::-1][:4] for r in roots.T], axis=1)
    z = _polyroots._quartic(e)
    it = _polyroots._newton(e, z, blind=2, extra=6)
    habs = np.abs(e)
    habs = np.concatenate([habs, np.ones((1, habs.shape[1]))])
    _, _, ok = _polyroots._trusted(e, habs, it)
    z = it.z
    assert ok.mean() > 0.99
    for j in np.flatnonzero(ok):
        dist = np.abs(z[:, j, None] - roots[None, :, j])
        # every root found, none twice
        assert np.array_equal(np.sort(dist.argmin(axis=0)), np.arange(4))
        assert dist.min(axis=0).max() < 1e-12 * np.abs(roots[:, j]).max()


def _random_monic(rng, k, n, real_pairs=False):
    roots = rng.normal(size=(k, n)) + 1j * rng.normal(size=(k, n))
    if real_pairs:
        roots[1] = roots[0].conj()
        roots[2:] = roots[2:].real
    e = np.stack([np.poly(r)[::-1][:k] for r in roots.T], axis=1)
    return roots, e


@pytest.mark.parametrize("k", [4, 6])
def test_newton_one_step_acceptance(k):
    """A root is accepted after a step whose relative correction is below
    sqrt(eps / (4 k (k - 1))): what the step leaves is then below the
    rounding bound b (C = |z g''/(2 g')| <= k (k - 1) b / (2 eps)).  Seeds
    1e-10 off pass in one step, to rounding; seeds 1e-6 off do not."""
    rng = np.random.default_rng(5)
    roots, e = _random_monic(rng, k, 400)
    habs = np.concatenate([np.abs(e), np.ones((1, e.shape[1]))])
    for delta, passes in ((1e-10, True), (1e-6, False)):
        seed = roots * (1 + delta * np.exp(2j * np.pi * rng.random(roots.shape)))
        it = _polyroots._newton(e, seed.copy(), blind=1, extra=0)
        if not passes:
            assert not it.ok.any()
            continue
        assert it.ok.mean() > 0.95
        good, trusted, _ = _polyroots._trusted(e, habs, it)
        sel = it.ok & trusted
        assert sel.mean() > 0.9
        # rounding bound b of each root, as in _trusted
        az = np.abs(it.z)
        h = sum(habs[j] * az ** j for j in range(k + 1))
        b = _EPS * h / (az * np.sqrt(it.d2))
        err = np.abs(it.z - roots) / az
        assert np.all(err[:, sel] <= np.maximum(4 * b[:, sel], 4 * _EPS))


@pytest.mark.parametrize("k", [4, 6])
def test_newton_one_step_threshold(k):
    """At the threshold itself: seeds 0.99 of the largest accepted relative
    correction off the exact roots (mpmath, of the rounded coefficients) are
    all accepted after one step, and what the step leaves (the exact Newton
    step, in mpmath) is below b / 8, the whole error below b; seeds 1.2 times
    as far are refused."""
    rng = np.random.default_rng(8)
    _, e = _random_monic(rng, k, 30)
    habs = np.concatenate([np.abs(e), np.ones((1, e.shape[1]))])
    with mp.workdps(50):
        exact = [mp.polyroots([1] + [mp.mpc(complex(c)) for c in e[::-1, j]],
                              maxsteps=200, extraprec=200)
                 for j in range(e.shape[1])]
    roots = np.array([[complex(r) for r in col] for col in exact]).T
    edge = np.sqrt(_EPS / (4 * k * (k - 1)))
    phase = np.exp(2j * np.pi * rng.random(roots.shape))
    far = _polyroots._newton(e, roots * (1 + 1.2 * edge * phase),
                                  blind=1, extra=0)
    assert not far.ok.any()
    seed = roots * (1 + 0.99 * edge * phase)
    it = _polyroots._newton(e, seed.copy(), blind=1, extra=0)
    assert it.ok.all()
    az = np.abs(it.z)
    b = _EPS * sum(habs[j] * az ** j for j in range(k + 1)) / (
        az * np.sqrt(it.d2))
    with mp.workdps(50):
        for j in range(e.shape[1]):
            coef = [mp.mpc(complex(c)) for c in e[:, j]] + [mp.mpf(1)]
            for i in range(k):
                z0 = mp.mpc(seed[i, j])
                g = mp.polyval(coef[::-1], z0)
                dg = mp.polyval([c * n for n, c in enumerate(coef)][:0:-1], z0)
                z1 = z0 - g / dg                      # the exact step
                r = min(exact[j], key=lambda x: abs(x - z1))
                assert abs(z1 - r) / abs(r) <= b[i, j] / 8
                assert abs(mp.mpc(it.z[i, j]) - r) / abs(r) <= b[i, j]


def test_hermite_matches_permuted_rows_and_refuses_ambiguous_ones():
    """The cubic Hermite seeds between two parents whose rows are in
    different orders: matched, accurate to O(h^4); an interval where two
    roots at the far end are closer than the prediction error is refused."""
    k, m = 4, 50
    rng = np.random.default_rng(2)
    a = rng.normal(size=(k, 1)) + 1j * rng.normal(size=(k, 1))
    b = rng.normal(size=(k, 1)) + 1j * rng.normal(size=(k, 1))

    def f(q):                          # roots and their slopes
        return a * np.exp(b * q), a * b * np.exp(b * q)

    qa = np.linspace(0.0, 1.0, m)
    h = np.full(m, 0.02)
    perm = rng.permuted(np.tile(np.arange(k)[:, None], (1, m)), axis=0)
    za, ma = f(qa)
    zb, mb = (np.take_along_axis(v, perm, axis=0) for v in f(qa + h))
    zt = f(qa + 0.3 * h)[0]
    coef, valid = _polyroots._hermite(za, ma, zb, mb, h)
    assert valid.all()
    seed = np.polynomial.polynomial.polyval(0.3, coef)   # coef (4, k, m)
    err = np.max(np.abs(seed - zt) / np.abs(zt))
    assert err < 1e-6
    # ... O(h^4): a tenth of the width, 1e-4 of the error
    coef, _ = _polyroots._hermite(za, ma, *(np.take_along_axis(
        v, perm, axis=0) for v in f(qa + 0.1 * h)), 0.1 * h)
    zt = f(qa + 0.03 * h)[0]
    seed = np.polynomial.polynomial.polyval(0.3, coef)
    assert np.max(np.abs(seed - zt) / np.abs(zt)) < 3e-4 * err
    zb2 = zb.copy()
    zb2[1] = zb2[0] + 1e-9 * np.abs(zb2[0])
    _, valid = _polyroots._hermite(za, ma, zb2, mb, h)
    assert not valid.any()
    # Two predictions clearly nearest the same root (each 16 times nearer
    # it than any other): refused by the permutation check.
    za3 = np.array([[0.0], [1.0], [10.0], [20.0]]) + 0j
    zb3 = np.array([[0.5], [100.0], [10.0], [20.0]]) + 0j
    zero = np.zeros_like(za3)
    _, valid = _polyroots._hermite(za3, zero, zb3, zero, np.ones(1))
    assert not valid.any()
    _, valid = _polyroots._hermite(za3, zero, za3[::-1], zero, np.ones(1))
    assert valid.all()


def test_fast_path_rounding_bound_keeps_1e_12():
    """The vertical star at p = 7 .. 16, q ~ 0.1 .. 0.3: polynomial roots
    whose first-order rounding bound is 3e-13 .. 1e-12 can be 1.3e-12 off
    (p = 14.941984...); the fast path sends them to the accurate path
    (bound 3e-13)."""
    q = np.linspace(-5.0, 5.0, 4097)
    q = q[q != 0]
    worst = 0.0
    for p in np.r_[np.linspace(7.0, 16.0, 19), 7.596491149293396,
                   12.443842185921614, 14.941984392446447]:
        fast = spectrum("vertical", p, q)
        acc = _accurate(fixed_point("vertical", p), np.abs(q))
        acc[q < 0] = _sort_rows(np.conj(acc[q < 0]))
        worst = max(worst, np.max(_rel_rows(acc, fast)))
    assert worst < 6e-13


def test_continuation_strides():
    """Anchors dense enough for the roots' scale, levels dividing each other
    by at most 16; small batches are all anchors."""
    for q in (np.geomspace(1e-3, 1e3, 10_000), np.linspace(0.01, 10, 3000),
              np.geomspace(1e-3, 1e3, 129), np.logspace(-8, 3, 3000),
              np.full(5000, 2.0), np.geomspace(1e-3, 1e3, 100)):
        st = _polyroots._strides(q)
        assert st[-1] == 1
        assert all(a % b == 0 and 1 < a // b <= 16 for a, b in zip(st, st[1:]))
        s = st[0]
        if q.size <= _polyroots._ANCHOR_ALL:
            assert st == [1]
            continue
        lo, hi = q[:-1:s], q[np.minimum(np.arange(s, q.size - 1 + s, s),
                                         q.size - 1)]
        assert np.all(hi - lo <= 0.5 * np.maximum(lo, 1.0))
    assert _polyroots._strides(np.geomspace(1e-3, 1e3, 10_000)) == \
        [256, 16, 1]


@pytest.mark.parametrize("n", [5, 100, 129, 1000, 3001])
@pytest.mark.parametrize("star", STARS)
def test_fast_path_any_batch_size(star, n):
    q = np.geomspace(1e-3, 1e3, n)
    fast = spectrum(star, 2.0, q)
    assert np.max(_rel_rows(_accurate(fixed_point(star, 2.0), q), fast)) < 1e-12


def test_fast_path_dense_through_root_collisions(monkeypatch):
    """Vertical p = 2: the slow pair splits into two real roots near
    q = 1.95 and another pair meets near q = 1.38 and 2.8; a dense grid
    through them (Hermite seeds, refused matches, retries, the fallbacks)
    agrees with the accurate path.  The work is counted too (deterministic),
    so that a broken seed, retry or companion-matrix retry, which would
    only cost time, shows: about 1.2 Horner evaluations per wavenumber
    (Taylor seeds only: ~2), 103 companion-matrix rows (79 anchors; 192
    without the retry), 14 rows of the accurate path (23 without the
    companion-matrix retry)."""
    count = dict(horner=0, anchors=0, roots=0)
    for mod, name, key, size in (
            (_polyroots, "_horner", "horner", lambda a: a[1].shape[1]),
            (_polyroots, "_anchors", "anchors", lambda a: a[0].shape[1]),
            (spectrum_module, "_roots", "roots", lambda a: np.size(a[1]))):
        def wrapped(*a, _f=getattr(mod, name), _k=key, _s=size, **kw):
            count[_k] += _s(a)
            return _f(*a, **kw)
        monkeypatch.setattr(mod, name, wrapped)
    q = np.linspace(1.2, 3.2, 20001)
    fast = spectrum("vertical", 2.0, q)
    monkeypatch.undo()
    assert count["horner"] <= 1.4 * q.size
    assert count["anchors"] <= 150
    assert count["roots"] <= 20
    sub = slice(None, None, 37)
    acc = _accurate(fixed_point("vertical", 2.0), q[sub])
    assert np.max(_rel_rows(acc, fast[sub])) < 1e-11


@pytest.mark.parametrize("star, p", [("horizontal", 3.0), ("horizontal", 1.001),
                                     ("vertical", 2.0), (-0.3, 2.0),
                                     ("vertical", 1e3)])
def test_lean_vectors_polynomial_path(star, p):
    """decaying_modes(polish=False) from the polynomial roots (horizontal
    star always, sextics from 512 wavenumbers) and inverse iteration: the
    accurate path's modes, eigenvector residuals at rounding level."""
    fp = fixed_point(star, p)
    q = np.sort(np.r_[-np.logspace(-6, 2, 300), np.logspace(-7, 3, 300)])
    lean = decaying_modes(fp, q, polish=False)
    acc = decaying_modes(fp, q)
    bound = 1e3 * 16 * np.finfo(float).eps * _norm_M(fp, q)
    assert np.all(np.abs(lean.kappa - acc.kappa).max(axis=1) <= bound)
    overlap = np.abs(np.einsum("qnm,qnm->qm", acc.vectors.conj(),
                               lean.vectors))
    assert np.all(np.abs(overlap - 1) < 1e-10)
    scale = np.abs(fp.P).max() * 8 + np.abs(q)
    for j in range(lean.kappa.shape[1]):
        v = lean.vectors[:, :, j]
        assert np.allclose(np.linalg.norm(v, axis=1), 1.0, rtol=1e-14)
        res = _residual(fp, q, lean.kappa[:, j], v)
        assert np.all(res < 1e-12 * (scale + np.abs(lean.kappa[:, j])))


@pytest.mark.parametrize("star", ["horizontal", "vertical"])
def test_stalled_polish_near_isotropic_point_is_kept(star):
    """p = 1 + 1e-9, q = 1e-5: four roots within 1e-10 of +-q.  Aberth
    stalls at a correction of ~1e-6 but is far closer than plain eig (3.6e-3
    and 5.9e-3 off, which used to be returned); the stalled iterate is kept
    when its correction is smaller than the plain roots' own."""
    p = 1 + 1e-9
    fp = fixed_point(star, p)
    q = np.array([1e-5, 2e-5])
    w = spectrum(star, p, q)
    for i, ref in enumerate(mp_eigs(fp, q, p=p)):
        assert _match_error(w[i], ref) < 1e-5, (star, q[i])


def test_decaying_modes_q_range():
    fp = fixed_point("horizontal", 3.0)
    for q in ([1e-25], [1e16], [-1e20, 1.0]):
        with pytest.raises(ValueError, match="q must satisfy"):
            decaying_modes(fp, q)
    dm = decaying_modes(fp, [1e-20, 1e15], polish=False)
    assert np.all(np.isfinite(dm.kappa)) and np.all(dm.kappa.real < 0)


def _exact_det_terms(B0, Bs, Bk):
    """The 720-term permutation expansion of ``det(B0 + s Bs + kappa Bk)`` in
    exact rational arithmetic (of the doubles given): coefficients ``[a, b]``
    of ``s^a kappa^b`` and the sums of the moduli of the terms, (2, 7, 7)
    arrays of Fractions."""
    import itertools
    from fractions import Fraction
    entries = [[[Fraction(float(B[i, j])) for j in range(6)] for i in range(6)]
               for B in (B0, Bs, Bk)]
    ref = np.empty((2, 7, 7), dtype=object)
    ref[...] = Fraction(0)
    for perm in itertools.permutations(range(6)):
        inv = sum(perm[a] > perm[b] for a in range(6) for b in range(a + 1, 6))
        polys = ({(0, 0): Fraction(-1 if inv % 2 else 1)}, {(0, 0): Fraction(1)})
        for i, j in enumerate(perm):
            c = [entries[t][i][j] for t in range(3)]
            for row, cc in enumerate((c, [abs(v) for v in c])):
                new = {}
                for (a, b), v in polys[row].items():
                    for (da, db), w in zip(((0, 0), (1, 0), (0, 1)), cc):
                        if w:
                            key = (a + da, b + db)
                            new[key] = new.get(key, Fraction(0)) + v * w
                polys[row].clear()
                polys[row].update(new)
        for row in range(2):
            for (a, b), v in polys[row].items():
                ref[row, a, b] += v
    return ref


def test_det_terms_is_the_permutation_expansion():
    """The shared-column Laplace expansion of ``det(B0 + s Bs + kappa Bk)``
    gives the 720-term permutation sum coefficient by coefficient (signed
    and moduli), evaluated exactly in rational arithmetic; its value is the
    determinant at sample points; and for the real blocks of a fixed point
    its coefficients are the exact sums to the expansion's working
    precision (a double expansion misses that by ~1e-16 of the moduli)."""
    spectrum_mod = _charpoly
    rng = np.random.default_rng(7)
    # Small integers over 8: every product and sum of the rational
    # reference is exact, and so are the doubles up to the last grouping.
    B0, Bs, Bk = rng.integers(-9, 10, size=(3, 6, 6)) / 8.0
    B0[:2] = B0[:, :2] = 0.0                 # the force-balance zeros
    got = spectrum_mod._det_terms(B0, Bs, Bk)
    assert np.array_equal(got, _exact_det_terms(B0, Bs, Bk).astype(float))
    for s, kappa in ((0.3, -0.7), (-1.9, 2.2)):
        val = sum(got[0, a, b] * s ** a * kappa ** b
                  for a in range(7) for b in range(7))
        det = np.linalg.det(B0 + s * Bs + kappa * Bk)
        assert abs(val - det) <= 1e-13 * max(1.0, abs(det))
    # Real blocks (the vertical star at p = 2): the coefficients are the
    # exact sums of the terms to the working precision of the expansion
    # (np.longdouble: ~1e-19 of the moduli on x86-64), far inside the
    # double rounding of the moduli row.
    captured = {}
    real_det_terms = spectrum_mod._det_terms

    def spy(B0, Bs, Bk):
        captured["B"] = (B0, Bs, Bk)
        return real_det_terms(B0, Bs, Bk)

    spectrum_mod._bivariate_cached.cache_clear()
    try:
        spectrum_mod._det_terms = spy
        spectrum_mod._bivariate(fixed_point("vertical", 2.0))
    finally:
        spectrum_mod._det_terms = real_det_terms
        spectrum_mod._bivariate_cached.cache_clear()
    got = real_det_terms(*captured["B"])
    ref = _exact_det_terms(*captured["B"])[0].astype(float)
    err = np.abs(got[0] - ref)
    # (plus the last bit of the final rounding to double)
    bound = (64 * float(np.finfo(np.longdouble).eps) * got[1]
             + np.spacing(np.abs(ref)))
    worst = float(np.max(err - bound))
    assert worst <= 0.0, worst


# --------------------------------------------------------------------------
# Any star angle (issue 12): the same physics after relabelling
# --------------------------------------------------------------------------

def _given_star(angle):
    """Direction cosines (vx, vz) of theta_n = n pi/3 + angle (40 digits)."""
    mp.mp.dps = 40
    th = [n * mp.pi / 3 + mp.mpf(angle) for n in range(6)]
    return (np.array([float(mp.sin(t)) for t in th]),
            np.array([float(mp.cos(t)) for t in th]))


@pytest.mark.parametrize("angle", [0.2, -0.3 + np.pi / 3, 1.0, -2.9, 40.0,
                                   -0.3 - 2 * np.pi / 3])
def test_any_angle_gives_the_spectrum_of_its_own_directions(angle):
    """Independent check: the fixed point of Star(angle), relabelled to the
    given directions, is a fixed point there, its stress is the given
    star's, and the eigenvalues of M(q) built directly from the given
    (unreduced) directions are ``spectrum(Star(angle), p, q)`` (at ``-q``
    for a mirrored star: x -> -x)."""
    star, p = Star(angle), 2.0
    fp = fixed_point(star, p)
    vx, vz = _given_star(angle)
    P = fp.P[list(star.relabel)]
    assert np.abs(dfcn.boltzmann(P)).max() < 1e-14 * P.max()
    sig = dfcn.stress(star, fp.P)
    sign = -1.0 if star.mirrored else 1.0
    assert np.isclose(np.sum(vx * vz * P), sign * sig.sigma_xz,
                      rtol=1e-13, atol=1e-14)
    assert np.isclose(np.sum(vz * vz * P), sig.sigma_zz, rtol=1e-13)
    q = np.array([0.1, 0.7, 2.0, 9.0])
    J = dfcn.boltzmann_jacobian(P)
    M = (J[None] - 1j * q[:, None, None] * np.diag(vx)[None]) / vz[None, :, None]
    ref = np.linalg.eigvals(M)
    ours = spectrum(star, p, sign * q)
    for i in range(q.size):
        assert _match_error(ours[i], [mp.mpc(z) for z in ref[i]]) < 1e-11


@pytest.mark.parametrize("phi", [-0.3, -0.1])
def test_star_at_phi_and_phi_plus_pi_over_3_agree(phi):
    a, b = Star(phi), Star(phi + np.pi / 3)
    fa, fb = fixed_point(a, 3.0), fixed_point(b, 3.0)
    assert np.allclose(fa.P, fb.P, rtol=1e-13)
    assert b.relabel == (1, 2, 3, 4, 5, 0)
    q = np.geomspace(1e-3, 1e2, 50)
    assert np.max(_rel_rows(spectrum(a, 3.0, q).kappa,
                            spectrum(b, 3.0, q).kappa)) < 1e-12
    la, lb = low_q(a, 3.0), low_q(b, 3.0)
    assert np.isclose(la.D, lb.D, rtol=1e-12) and np.isclose(la.c, lb.c,
                                                            rtol=1e-12)
