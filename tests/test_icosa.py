"""Tests of the 3D icosahedral star (Sec. 5.3, dfcn.icosa)."""

from itertools import combinations

import mpmath as mp
import numpy as np
import pytest
from scipy.optimize import least_squares

from dfcn.icosa import (icosa_boltzmann, icosa_boltzmann_jacobian,
                        icosa_fixed_point, icosa_low_q, icosa_poisson_ratios,
                        icosa_spectrum, icosa_star, icosa_stress)

ST = icosa_star()
SQ5 = np.sqrt(5.0)


# ---------------------------------------------------------------- references

def mp_vectors(dps=50):
    """The star in mpmath: exact dodecahedron, same rotation, same order."""
    with mp.workdps(dps):
        phi = (1 + mp.sqrt(5)) / 2
        raw = [mp.matrix([a, b, c]) for a in (1, -1) for b in (1, -1)
               for c in (1, -1)]
        for a in (1, -1):
            for b in (1, -1):
                base = [mp.mpf(0), a / phi, b * phi]
                for r in range(3):
                    raw.append(mp.matrix(base[-r:] + base[:-r] if r else base))
        raw = [v / mp.sqrt(3) for v in raw]
        ez = mp.matrix([1, 1, 1]) / mp.sqrt(3)
        w = min(raw, key=lambda v: abs(mp.fdot(v, ez) - mp.sqrt(5) / 3))
        ex = w - mp.fdot(w, ez) * ez
        ex = ex / mp.norm(ex)
        ey = mp.matrix([ez[1] * ex[2] - ez[2] * ex[1],
                        ez[2] * ex[0] - ez[0] * ex[2],
                        ez[0] * ex[1] - ez[1] * ex[0]])
        rot = [mp.matrix([mp.fdot(v, ex), mp.fdot(v, ey), mp.fdot(v, ez)])
               for v in raw]
        # Match to the module's order.
        out = [None] * 20
        for v in rot:
            fv = np.array([float(x) for x in v])
            k = int(np.argmin(np.linalg.norm(ST.vectors - fv, axis=1)))
            assert np.linalg.norm(ST.vectors[k] - fv) < 1e-14
            out[k] = v
        assert all(v is not None for v in out)
        return out


def events_reference(P, vectors, *, fusion_weight=0.5, ctx=np):
    """R_n by enumerating every event of every tetrahedron (independent).

    Tetrahedra are found afresh from the dot products; splitting of a chain
    along ``n`` on a tetrahedron ``T`` containing ``-n`` (rate P_n / 2)
    removes ``n`` and adds ``T \\ {-n}``; fusion of ``T \\ {d}`` into ``-d``
    (rate ``fusion_weight * prod``) removes the three and adds ``-d``.
    """
    n = len(vectors)
    dot = [[sum(vectors[i][k] * vectors[j][k] for k in range(3))
            for j in range(n)] for i in range(n)]
    inv = [min(range(n), key=lambda j: abs(dot[i][j] + 1)) for i in range(n)]
    tets = [q for q in combinations(range(n), 4)
            if all(abs(dot[i][j] + mp.mpf(1) / 3) < 1e-9
                   for i, j in combinations(q, 2))]
    R = [0 * P[0] for _ in range(n)]
    for T in tets:
        for d in T:
            rest = [t for t in T if t != d]
            # splitting of the chain along -d (its arm is d) into `rest`
            rate = P[inv[d]] / 2
            R[inv[d]] -= rate
            for t in rest:
                R[t] += rate
            # fusion of `rest` into -d
            rate = fusion_weight * P[rest[0]] * P[rest[1]] * P[rest[2]]
            R[inv[d]] += rate
            for t in rest:
                R[t] -= rate
    return R, tets


# ---------------------------------------------------------------- geometry

def test_star_components_and_counts():
    v = ST.vectors
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0, rtol=1e-15)
    expected = [1.0] + [SQ5 / 3] * 3 + [1 / 3] * 6 + [-1 / 3] * 6 \
        + [-SQ5 / 3] * 3 + [-1.0]
    assert list(ST.sz) == expected          # exact (snapped) values
    np.testing.assert_array_equal(v[ST.inverse], -v)
    assert ST.top == tuple(range(10)) and ST.bottom == tuple(range(10, 20))
    dots = np.unique(np.round(v @ v.T, 12))
    np.testing.assert_allclose(dots, [-1, -SQ5 / 3, -1 / 3, 1 / 3, SQ5 / 3, 1],
                               atol=1e-12)
    # Isotropy of the star: sum n n^T = (20/3) I.
    np.testing.assert_allclose(v.T @ v, 20 / 3 * np.eye(3), atol=1e-14)


def test_tetrahedra_exact_in_mpmath():
    vm = mp_vectors()
    assert ST.tetrahedra.shape == (10, 4)
    counts = np.bincount(ST.tetrahedra.ravel(), minlength=20)
    assert np.all(counts == 2)
    tset = {tuple(t) for t in ST.tetrahedra}
    assert all(tuple(sorted(ST.inverse[t])) in tset for t in ST.tetrahedra)
    with mp.workdps(50):
        for T in ST.tetrahedra:
            s = vm[T[0]] + vm[T[1]] + vm[T[2]] + vm[T[3]]
            assert mp.norm(s) < mp.mpf(10) ** -45
            for i, j in combinations(T, 2):
                assert abs(mp.fdot(vm[i], vm[j]) + mp.mpf(1) / 3) < mp.mpf(10) ** -45
    # Each pair at angle arccos(-1/3) lies in exactly one tetrahedron.
    d = ST.vectors @ ST.vectors.T
    for i, j in zip(*np.nonzero(np.abs(d + 1 / 3) < 1e-12)):
        assert sum(i in T and j in T for T in ST.tetrahedra) == 1


# ---------------------------------------------------------------- equation

def test_boltzmann_matches_event_enumeration():
    rng = np.random.default_rng(3)
    P = rng.uniform(0.0, 3.0, (20, 4))
    R_ref, tets = events_reference(list(P), list(ST.vectors))
    assert len(tets) == 10
    np.testing.assert_allclose(icosa_boltzmann(P), np.array(R_ref),
                               rtol=1e-13, atol=1e-13)
    # Linear theory: splitting only.
    R_lin, _ = events_reference(list(P), list(ST.vectors), fusion_weight=0.0)
    np.testing.assert_allclose(icosa_boltzmann(P, fusion=False),
                               np.array(R_lin), rtol=1e-13, atol=1e-13)


def test_force_balance_and_extra_conservation_laws():
    rng = np.random.default_rng(5)
    P = rng.uniform(0.0, 4.0, (20, 50))
    for fusion in (True, False):
        R = icosa_boltzmann(P, fusion=fusion)
        scale = np.abs(R).max()
        np.testing.assert_allclose(ST.vectors.T @ R, 0, atol=1e-13 * scale)
        np.testing.assert_allclose(ST.charges.T @ R, 0, atol=1e-13 * scale)
    W = ST.charges
    np.testing.assert_allclose(W.T @ W, np.eye(6), atol=1e-14)
    # The first three charges are force balance; the other three are not
    # linear functions of n.
    lin = ST.vectors / np.linalg.norm(ST.vectors, axis=0)
    np.testing.assert_allclose(W[:, :3], lin, atol=1e-14)
    np.testing.assert_allclose(lin.T @ W[:, 3:], 0, atol=1e-14)
    # Every charge is odd and sums to zero over each tetrahedron.
    np.testing.assert_allclose(W[ST.inverse], -W, atol=1e-14)
    np.testing.assert_allclose(W[ST.tetrahedra].sum(axis=1), 0, atol=1e-14)


def test_force_balance_in_mpmath():
    vm = mp_vectors(40)
    with mp.workdps(40):
        rng = np.random.default_rng(11)
        P = [mp.mpf(float(x)) for x in rng.uniform(0.1, 3.0, 20)]
        R, _ = events_reference(P, [list(v) for v in vm])
        for k in range(3):
            assert abs(mp.fsum(vm[n][k] * R[n] for n in range(20))) < mp.mpf(10) ** -35


def test_jacobian_exact_central_differences():
    # R is affine in each P_m separately (no squares), so central
    # differences with any step are exact up to rounding.
    rng = np.random.default_rng(2)
    P = rng.uniform(0.0, 2.0, (20, 3))
    J = icosa_boltzmann_jacobian(P)
    assert J.shape == (20, 20, 3)
    h = 0.5
    for m in range(20):
        e = np.zeros((20, 1))
        e[m] = h
        fd = (icosa_boltzmann(P + e) - icosa_boltzmann(P - e)) / (2 * h)
        np.testing.assert_allclose(J[:, m], fd, atol=1e-13)
    Jl = icosa_boltzmann_jacobian(P[:, 0], fusion=False)
    np.testing.assert_allclose(Jl @ P[:, 0], icosa_boltzmann(P[:, 0], fusion=False),
                               atol=1e-14)


def test_stress_tensor():
    rng = np.random.default_rng(4)
    P = rng.uniform(0, 1, (20, 2))
    s = icosa_stress(P)
    assert s.shape == (3, 3, 2)
    np.testing.assert_allclose(s, np.swapaxes(s, 0, 1))
    np.testing.assert_allclose(np.trace(s), P.sum(axis=0), rtol=1e-14)
    ref = sum(np.outer(ST.vectors[n], ST.vectors[n])[:, :, None] * P[n]
              for n in range(20))
    np.testing.assert_allclose(s, ref, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(icosa_stress(np.ones(20)), 20 / 3 * np.eye(3),
                               atol=1e-14)


# ---------------------------------------------------------------- fixed set

@pytest.mark.parametrize("p", [0.2, 1.0, 2.0, 10.0])
@pytest.mark.parametrize("beta", [SQ5, 2.0, 0.0, -1.5, 5.0])
def test_symmetric_fixed_lines(p, beta):
    fp = icosa_fixed_point(p, beta=beta)
    assert np.max(np.abs(fp.residual)) < 1e-12 * np.max(fp.P) ** 3
    assert fp.p == pytest.approx(p, rel=1e-14)
    np.testing.assert_allclose(fp.P * fp.P[ST.inverse], 1.0, rtol=1e-14)
    mid = np.abs(ST.sz - SQ5 / 3) < 1e-12
    np.testing.assert_allclose(fp.P[mid], p ** beta, rtol=1e-13)
    np.testing.assert_allclose(fp.P[np.abs(ST.sz - 1 / 3) < 1e-12], p, rtol=1e-13)
    # Three-fold symmetric: no shear, sigma_xx = sigma_yy.
    s = fp.stress
    assert s[0, 0] == pytest.approx(s[1, 1], rel=1e-13)
    np.testing.assert_allclose([s[0, 1], s[0, 2], s[1, 2]], 0, atol=1e-12 * s[2, 2])


def test_paper_line_and_normalisation_in_mpmath():
    """P = (p^3, p^2, p)/sqrt2, P_-n = 1/(2 P_n) is exact with fusion weight 1."""
    vm = mp_vectors(40)
    with mp.workdps(40):
        for p in (mp.mpf(2), mp.mpf("0.3")):
            ex = {0: 3, 1: 2, 2: 1}
            P = [None] * 20
            for n in range(20):
                sz = vm[n][2]
                cls = 0 if abs(abs(sz) - 1) < 1e-20 else (
                    1 if abs(abs(sz) - mp.sqrt(5) / 3) < 1e-20 else 2)
                if sz > 0:
                    P[n] = p ** ex[cls] / mp.sqrt(2)
            for n in range(20):
                if P[n] is None:
                    P[n] = 1 / (2 * P[int(ST.inverse[n])])
            R, _ = events_reference(P, [list(v) for v in vm], fusion_weight=1)
            assert max(abs(r) for r in R) < mp.mpf(10) ** -35
            # Not a zero with the Sec. 2 normalisation (weight 1/2) ...
            R2, _ = events_reference(P, [list(v) for v in vm])
            assert max(abs(r) for r in R2) > 0.01
            # ... where sqrt2 times it is.
            R3, _ = events_reference([mp.sqrt(2) * x for x in P],
                                     [list(v) for v in vm])
            assert max(abs(r) for r in R3) < mp.mpf(10) ** -35


def test_log_linear_family_exact_in_mpmath():
    vm = mp_vectors(40)
    with mp.workdps(40):
        u = [mp.mpf("0.3"), mp.mpf("-0.7"), mp.mpf("1.1")]
        P = [mp.exp(mp.fdot(v, u)) for v in vm]
        R, _ = events_reference(P, [list(v) for v in vm])
        assert max(abs(r) for r in R) < mp.mpf(10) ** -35
        # K != 1 is not a fixed point.
        R, _ = events_reference([x * mp.mpf("1.1") for x in P], [list(v) for v in vm])
        assert max(abs(r) for r in R) > 0.01


def test_general_fixed_set_is_six_dimensional():
    rng = np.random.default_rng(8)
    for _ in range(3):
        f = ST.charges @ rng.normal(0, 0.7, 6)
        fp = icosa_fixed_point(log_P=f)
        assert np.max(np.abs(fp.residual)) < 1e-12 * np.max(fp.P) ** 3
        J = icosa_boltzmann_jacobian(fp.P)
        sv = np.linalg.svd(J, compute_uv=False)
        assert np.sum(sv < 1e-10 * sv[0]) == 6
        np.testing.assert_allclose(J @ (fp.P[:, None] * ST.charges), 0,
                                   atol=1e-12 * sv[0])
    fp = icosa_fixed_point(u=[0.2, 0.1, -0.4])
    np.testing.assert_allclose(fp.log_P, ST.vectors @ [0.2, 0.1, -0.4], atol=1e-15)
    assert np.max(np.abs(fp.residual)) < 1e-13


def test_newton_from_random_starts_lands_in_fixed_set():
    rng = np.random.default_rng(21)
    W = ST.charges
    for _ in range(4):
        sol = least_squares(lambda x: icosa_boltzmann(np.exp(x)),
                            rng.normal(0, 0.8, 20), xtol=1e-15, ftol=1e-15,
                            gtol=1e-15)
        assert np.max(np.abs(sol.fun)) < 1e-10
        off = sol.x - W @ (W.T @ sol.x)
        assert np.max(np.abs(off)) < 1e-7


# ---------------------------------------------------------------- Poisson ratios

def nu_true(p, b):
    r = lambda a: p ** a + p ** -a  # noqa: E731
    m = lambda a: p ** a - p ** -a  # noqa: E731
    return ((8 * r(1) + 2 * r(b)) / (2 * r(1) + 5 * r(b) + 3 * r(3)),
            (8 * m(1) + 2 * b * m(b)) / (2 * m(1) + 5 * b * m(b) + 9 * m(3)))


def nu_paper(p):
    r = lambda a: p ** a + p ** -a  # noqa: E731
    m = lambda a: p ** a - p ** -a  # noqa: E731
    return ((8 * r(1) + 2 * r(2)) / (2 * r(1) + 10 * r(2) + 3 * r(3)),
            (8 * m(1) + 4 * m(2)) / (2 * m(1) + 20 * m(2) + 9 * m(3)))


@pytest.mark.parametrize("p", [0.3, 1.0001, 1.5, 2.0, 10.0, 60.0])
@pytest.mark.parametrize("beta", [SQ5, 2.0, 3.0])
def test_poisson_ratios_closed_form(p, beta):
    nu1, nu2 = icosa_poisson_ratios(p, beta=beta)
    t1, t2 = nu_true(p, beta)
    assert nu1 == pytest.approx(t1, rel=1e-12)
    assert nu2 == pytest.approx(t2, rel=1e-9)
    # nu2 by finite differences of the stress along the line.
    h = 1e-5
    sp, sm = (icosa_fixed_point(p * np.exp(s * h), beta=beta).stress for s in (1, -1))
    # (rounding: the stress changes by only ~h ln p near p = 1)
    rel = 1e-8 if abs(np.log(p)) > 0.1 else 1e-4
    assert nu2 == pytest.approx((sp[0, 0] - sm[0, 0]) / (sp[2, 2] - sm[2, 2]), rel=rel)


def test_poisson_ratios_isotropic_limit_and_paper_discrepancy():
    for beta in (SQ5, 2.0, 0.0, 4.0):
        nu1, nu2 = icosa_poisson_ratios(1.0, beta=beta)
        assert nu1 == pytest.approx(1.0, rel=1e-14)
        assert nu2 == pytest.approx((16 + 4 * beta ** 2) / (58 + 10 * beta ** 2),
                                    rel=1e-13)
    assert icosa_poisson_ratios(1.0)[1] == pytest.approx(1 / 3, rel=1e-14)
    assert icosa_poisson_ratios(1.0, beta=2.0)[1] == pytest.approx(16 / 49, rel=1e-14)
    # The paper's formulas give 2/3 and 16/69 at p -> 1 and disagree elsewhere.
    assert nu_paper(1 + 1e-7)[0] == pytest.approx(2 / 3, rel=1e-6)
    assert nu_paper(1 + 1e-7)[1] == pytest.approx(16 / 69, rel=1e-6)
    ours = icosa_poisson_ratios(2.0, beta=2.0)
    assert ours == pytest.approx((0.562962962962963, 0.24242424242424243), rel=1e-12)
    assert abs(ours[0] - nu_paper(2.0)[0]) > 0.1
    # Both fall to 0 at large p, slowly: nu1 ~ (2/3) p^(sqrt5 - 3).
    nu1, nu2 = icosa_poisson_ratios(1e6)
    assert nu1 == pytest.approx(2 / 3 * 1e6 ** (SQ5 - 3), rel=1e-3)
    assert 0 < nu2 < nu1 < 1e-4


# ---------------------------------------------------------------- spectrum

def test_spectrum_zero_modes_and_decaying_count():
    fp = icosa_fixed_point(2.0)
    sp = icosa_spectrum(fp, [0.0, 0.1, 1.0, 5.0], azimuth=0.3)
    k0 = sp.kappa[0]
    small = np.sort(np.abs(k0))
    assert np.all(small[:6] < 1e-12) and small[6] > 0.1
    assert np.max(np.abs(k0.imag)) < 1e-10
    assert list(sp.n_decaying[1:]) == [10, 10, 10]
    # kappa are the eigenvalues of M(q).
    for M, k in zip(sp.M, sp.kappa):
        for kk in k:
            assert np.min(np.abs(np.linalg.eigvals(M) - kk)) < 1e-9


@pytest.mark.parametrize("p,az,beta", [(2.0, 0.2, SQ5), (1.3, 0.0, 2.0),
                                       (5.0, 0.5, SQ5), (0.5, 1.0, SQ5)])
def test_low_q_form_against_eigenvalues(p, az, beta):
    fp = icosa_fixed_point(p, beta=beta)
    lq = icosa_low_q(fp, azimuth=az)
    np.testing.assert_allclose(lq.c.real, 0, atol=1e-12)
    np.testing.assert_allclose(lq.d.imag, 0, atol=1e-10)
    # p > 1 (downward chains dominant): every branch broadens, Re d < 0.
    assert np.all(np.sign(lq.d.real) == -np.sign(np.log(p)))
    errs = []
    for q in (1e-3, 1e-2):
        k = icosa_spectrum(fp, q, azimuth=az).kappa[0]
        pred = lq.c * q + lq.d * q ** 2
        errs.append(max(np.min(np.abs(k - x)) for x in pred))
    assert errs[0] < 1e-9
    assert errs[1] / errs[0] > 300       # O(q^3) remainder


def test_isotropic_point_is_defective():
    fp = icosa_fixed_point(1.0)
    with pytest.raises(ValueError, match="defective"):
        icosa_low_q(fp)
    with pytest.raises(ValueError, match="defective"):
        icosa_low_q(icosa_fixed_point(2.0, beta=0.0))
    M0 = icosa_spectrum(fp, 0.0).M[0]
    sv = np.linalg.svd(M0, compute_uv=False)
    sv2 = np.linalg.svd(M0 @ M0, compute_uv=False)
    assert np.sum(sv < 1e-10 * sv[0]) == 6
    assert np.sum(sv2 < 1e-10 * sv2[0]) == 12


# ---------------------------------------------------------------- validation

def test_bad_input_raises():
    with pytest.raises(ValueError, match="length 20"):
        icosa_boltzmann(np.ones(6))
    with pytest.raises(ValueError, match="length 20"):
        icosa_boltzmann_jacobian(np.ones((19, 2)))
    with pytest.raises(ValueError, match="length 20"):
        icosa_stress(np.ones(3))
    with pytest.raises(ValueError, match="p must be"):
        icosa_fixed_point(0.0)
    with pytest.raises(ValueError, match="p must be"):
        icosa_fixed_point(-1.0)
    with pytest.raises(ValueError, match="beta"):
        icosa_fixed_point(2.0, beta=np.nan)
    with pytest.raises(ValueError, match="exactly one"):
        icosa_fixed_point()
    with pytest.raises(ValueError, match="exactly one"):
        icosa_fixed_point(2.0, u=[0, 0, 1])
    with pytest.raises(ValueError, match="u must be a 3-vector"):
        icosa_fixed_point(u=[1.0, 2.0])
    with pytest.raises(ValueError, match="log_P must lie in the fixed set"):
        icosa_fixed_point(log_P=np.arange(20.0))
    with pytest.raises(ValueError, match="log_P must hold 20"):
        icosa_fixed_point(log_P=np.zeros(6))
    with pytest.raises(ValueError, match="e\\^-700"):
        icosa_fixed_point(1e120)
    with pytest.raises(ValueError, match="fp must be"):
        icosa_spectrum(np.ones(20), [0.1])
    with pytest.raises(ValueError, match="q must"):
        icosa_spectrum(icosa_fixed_point(2.0), [np.nan])
    with pytest.raises(ValueError, match="azimuth"):
        icosa_low_q(icosa_fixed_point(2.0), azimuth=np.inf)


def test_low_q_refusal_names_the_anisotropic_case():
    """Regression: p = 1e4 was refused as if it were the isotropic point;
    the message now says that nearly coalescing branches (large p) are
    refused too, and gives the condition number.  p = 1e3 still works."""
    with pytest.raises(ValueError, match="very anisotropic.*coalesce"):
        icosa_low_q(icosa_fixed_point(1e4))
    lq = icosa_low_q(icosa_fixed_point(1e3))
    assert np.all(np.isfinite(lq.c)) and np.all(np.isfinite(lq.d))


def test_spectrum_input_is_bounded():
    """Regression: q = 1e308 gave LinAlgError, 1e6 wavenumbers MemoryError
    (the operators of every q were stored)."""
    fp = icosa_fixed_point(2.0)
    with pytest.raises(ValueError) as info:
        icosa_spectrum(fp, [1e308])
    assert str(info.value) == (
        "q must satisfy |q| <= 1e10 (beyond, the real parts that decide which "
        "modes decay are below the rounding of the eigenvalues); got max |q| "
        "= 1e+308")
    sp = icosa_spectrum(fp, [1e10, -1e10])
    assert np.all(sp.n_decaying == 10) and np.all(np.isfinite(sp.kappa))
    with pytest.raises(TypeError) as info:
        icosa_spectrum(None, [1.0])
    assert str(info.value) == ("fp must be an IcosaFixedPoint (see "
                               "icosa_fixed_point); got NoneType")
    with pytest.raises(TypeError):
        icosa_boltzmann(np.ones(20), fusion="no")
