"""Tests of the n-fold linear theory (appendix, dfcn.nfold)."""

import mpmath as mp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from dfcn import Star, boltzmann
from dfcn.nfold import (nfold_critical_depth, nfold_modes,
                        nfold_most_unstable_mode, nfold_negativity_depth,
                        nfold_slab, nfold_star, nfold_symmetric_block)

PHYSICAL_N = (5, 6, 7, 9, 10, 11, 13, 14)


# ---------------------------------------------------------------- references

def mp_matrix(n, dps=40):
    """Independent high-precision Eq. nfold matrix (diagonal -1/c_j)."""
    with mp.workdps(dps):
        th = 2 * mp.pi / n
        c = [mp.cos(j * th) for j in range(n)]
        g = 1 / (2 * mp.cos(th))
        M = mp.zeros(n, n)
        for j in range(n):
            M[j, j] = -1 / c[j]
            M[j, (j + 1) % n] += g / c[j]
            M[j, (j - 1) % n] += g / c[j]
    return M, c


def mp_slab(n, depth, top, bottom, dps):
    """Slab by shooting with the exact propagator expm(M d) at ``dps`` digits."""
    with mp.workdps(dps):
        M, c = mp_matrix(n, dps)
        E = mp.expm(M * mp.mpf(depth))
        tp = [j for j in range(n) if c[j] > 0]
        bt = [j for j in range(n) if c[j] < 0]
        # F(d)_bot = E[bot, top] top + E[bot, bot] x = bottom
        Ebb = mp.matrix([[E[i, k] for k in bt] for i in bt])
        rhs = mp.matrix([mp.mpf(bottom[a]) - mp.fsum(
            E[i, k] * mp.mpf(top[b]) for b, k in enumerate(tp))
            for a, i in enumerate(bt)])
        x = mp.lu_solve(Ebb, rhs)
        F0 = mp.zeros(n, 1)
        for b, k in enumerate(tp):
            F0[k] = mp.mpf(top[b])
        for a, k in enumerate(bt):
            F0[k] = x[a]
        Fd = E * F0
        return (np.array([float(F0[j]) for j in range(n)]),
                np.array([float(Fd[j]) for j in range(n)]))


# ---------------------------------------------------------------- validation

@pytest.mark.parametrize("n", [4, 8, 12, 2, 1, 0, -6, 6.0, True, "6"])
def test_bad_n_raises_naming_n(n):
    with pytest.raises(ValueError, match="n must be"):
        nfold_star(n)


@pytest.mark.parametrize("ks", [0, 2, (1, 1), (), 1.0])
def test_bad_splittings_raise(ks):
    # n = 7: only k = 1 has angle < 90 degrees.
    with pytest.raises(ValueError, match="splittings"):
        nfold_star(7, splittings=ks)


def test_bad_slab_input_raises():
    with pytest.raises(ValueError, match="depth"):
        nfold_slab(6, 0.0, [1, 0, 0])
    with pytest.raises(ValueError, match="depth"):
        nfold_slab(6, np.inf, [1, 0, 0])
    with pytest.raises(ValueError, match="top must hold 3"):
        nfold_slab(6, 1.0, [1, 0])
    with pytest.raises(ValueError, match="top"):
        nfold_slab(6, 1.0, [1, -1, 0])
    with pytest.raises(ValueError, match="bottom"):
        nfold_slab(6, 1.0, [1, 0, 0], [np.nan, 0, 0])
    with pytest.raises(ValueError, match="critical depth"):
        nfold_slab(6, nfold_critical_depth(6), [1, 0, 0])
    with pytest.raises(ValueError, match="must not all vanish"):
        nfold_negativity_depth(6, [0, 0, 0])
    with pytest.raises(ValueError, match="z must lie"):
        nfold_slab(6, 1.0, [1, 0, 0])(1.5)


# ---------------------------------------------------------------- matrix M

@pytest.mark.parametrize("n", (3,) + PHYSICAL_N)
def test_matrix_entries_match_eq_nfold(n):
    st = nfold_star(n)
    M_ref, c = mp_matrix(n)
    ref = np.array(M_ref.tolist(), dtype=float)
    np.testing.assert_allclose(st.M, ref, rtol=1e-14, atol=1e-14)
    # Diagonal is -1/c_j (the paper prints +1/c_j).
    np.testing.assert_allclose(np.diag(st.M), -1 / st.c, rtol=1e-15)
    assert st.top == tuple(j for j in range(n) if c[j] > 0)
    assert st.physical == (n != 3)


@pytest.mark.parametrize("n", PHYSICAL_N + (3,))
def test_left_null_vectors_exact_to_40_digits(n):
    M, c = mp_matrix(n, dps=50)
    with mp.workdps(50):
        s = [mp.sin(2 * mp.pi * j / n) for j in range(n)]
        C2 = mp.matrix([[cj ** 2 for cj in c]])
        X2 = mp.matrix([[cj * sj for cj, sj in zip(c, s)]])
        assert mp.norm(C2 * M, mp.inf) < mp.mpf(10) ** -40
        assert mp.norm(X2 * M, mp.inf) < mp.mpf(10) ** -40
        # The paper's printed diagonal (+1/c_j) breaks the conservation law.
        Mp = M.copy()
        for j in range(n):
            Mp[j, j] = 1 / c[j]
        assert mp.norm(C2 * Mp, mp.inf) > 1


@pytest.mark.parametrize("n,ks", [(6, 1), (13, (1, 2, 3)), (30, range(1, 6)),
                                  (21, (2,))])
def test_left_null_vectors_float_any_splittings(n, ks):
    st = nfold_star(n, splittings=tuple(ks) if not isinstance(ks, int) else ks)
    assert np.max(np.abs(st.C2 @ st.M)) < 1e-13
    assert np.max(np.abs(st.X2 @ st.M)) < 1e-13
    # sigma_zz, sigma_xz of the stress tuple are these projections.
    F = np.arange(n, dtype=float)
    szz, sxx, sxz = st.stress(F)
    assert szz == pytest.approx(st.C2 @ F) and sxz == pytest.approx(st.X2 @ F)
    assert sxx + szz == pytest.approx(F.sum())


def test_six_fold_is_vertical_star_without_fusion():
    """n = 6: Eq. nfold is Eq. discretemaster (vertical) with fusion dropped."""
    star = Star("vertical")
    st = nfold_star(6)
    np.testing.assert_allclose(star.theta, st.theta, atol=1e-15)
    R = boltzmann(np.eye(6), fusion=False)   # column m: R(e_m)
    np.testing.assert_allclose(R / star.vz[:, None], st.M, atol=1e-14)


# ---------------------------------------------------------------- symmetric block

@pytest.mark.parametrize("n", PHYSICAL_N)
def test_symmetric_block_zero_modes_and_E1(n):
    blk = nfold_symmetric_block(n)
    m = n // 2 + 1
    assert blk.Ms.shape == (m, m)
    scale = np.max(np.abs(blk.eigenvalues))
    assert np.sum(np.abs(blk.eigenvalues) < 1e-6 * scale) == 2
    assert len(blk.nonzero) == m - 2
    assert np.min(np.abs(blk.nonzero)) > 0.1
    np.testing.assert_allclose(blk.Ms @ blk.C, 0, atol=1e-13)
    np.testing.assert_allclose(blk.Ms @ blk.E1, blk.C, atol=1e-12)
    # Closed form b = a (1 + c1): solves M E1 = C; differs from E1 by t C.
    np.testing.assert_allclose(blk.Ms @ blk.E1_closed_form, blk.C, atol=1e-12)
    d = blk.E1_closed_form - blk.E1
    t = d @ blk.C / (blk.C @ blk.C)
    np.testing.assert_allclose(d, t * blk.C, atol=1e-12)
    # Zero-eigenvalue block is a genuine 2x2 Jordan block: rank Ms = m - 1.
    assert np.linalg.matrix_rank(blk.Ms, tol=1e-9) == m - 1


@pytest.mark.parametrize("n", PHYSICAL_N)
def test_paper_E1_coefficient_is_wrong(n):
    st = nfold_star(n)
    c1, c2 = np.cos(2 * np.pi / n), np.cos(4 * np.pi / n)
    a = c1 / (c1 - c2)
    paper = a * (1 - c1) - a * st.C2
    ours = a * (1 + c1) - a * st.C2
    assert np.max(np.abs(st.M @ ours - st.c)) < 1e-12
    assert np.max(np.abs(st.M @ paper - st.c)) > 0.5


def test_E1_closed_form_in_mpmath():
    n = 7
    M, c = mp_matrix(n, dps=45)
    with mp.workdps(45):
        c1, c2 = c[1], mp.cos(4 * mp.pi / n)
        a = c1 / (c1 - c2)
        E1 = mp.matrix([a * (1 + c1) - a * cj ** 2 for cj in c])
        assert mp.norm(M * E1 - mp.matrix(c), mp.inf) < mp.mpf(10) ** -40


@pytest.mark.parametrize("n", [6, 10, 14, 18, 22])
def test_even_n_eigenvalues_paired(n):
    blk = nfold_symmetric_block(n)
    assert blk.paired
    lam = np.sort(blk.nonzero)
    np.testing.assert_allclose(lam, -lam[::-1], rtol=1e-10)


@pytest.mark.parametrize("n", [5, 7, 9, 11, 13])
def test_odd_n_eigenvalues_not_paired(n):
    blk = nfold_symmetric_block(n)
    assert not blk.paired


def test_symmetric_block_eigenvalues_against_mpmath():
    # n = 5: the single nonzero eigenvalue is exactly -5; n = 6: +-3.
    np.testing.assert_allclose(nfold_symmetric_block(5).nonzero, [-5.0], rtol=1e-12)
    np.testing.assert_allclose(nfold_symmetric_block(6).nonzero, [-3.0, 3.0],
                               rtol=1e-12)
    for n in (7, 9, 11):
        M, c = mp_matrix(n, dps=30)
        m = n // 2 + 1
        with mp.workdps(30):
            Ms = mp.zeros(m, m)
            for i in range(m):
                for j in range(n):
                    Ms[i, min(j, n - j)] += M[i, j]
            ev = sorted(float(mp.re(e)) for e in mp.eig(Ms)[0])
        ev = [e for e in ev if abs(e) > 1e-8]
        np.testing.assert_allclose(nfold_symmetric_block(n).nonzero, ev,
                                   rtol=1e-10)


def test_n3_is_degenerate():
    blk = nfold_symmetric_block(3)
    assert blk.E1 is None and blk.E1_closed_form is None
    np.testing.assert_allclose(blk.nonzero, [3.0], rtol=1e-12)
    modes = nfold_modes(3)
    assert modes.partners.shape == (3, 0)
    assert not nfold_star(3).physical


# ---------------------------------------------------------------- modes

@pytest.mark.parametrize("n,ks", [(5, 1), (6, 1), (11, 1), (26, (1, 2, 3, 4))])
def test_modes_span_solution_space(n, ks):
    md = nfold_modes(n, splittings=ks)
    M = md.star.M
    np.testing.assert_allclose(M @ md.null, 0, atol=1e-13)
    np.testing.assert_allclose(M @ md.partners, md.null, atol=1e-11)
    np.testing.assert_allclose(M @ md.vectors, md.vectors * md.eigenvalues,
                               atol=1e-10 * np.max(np.abs(md.eigenvalues)))
    assert len(md.eigenvalues) == n - 4
    assert np.all(np.abs(md.eigenvalues) > 0.1)
    B = md.basis(0.3, 1.0)[:, :, 0]
    assert np.linalg.cond(B) < 1e8


# ---------------------------------------------------------------- slab

@pytest.mark.parametrize("n,depth,dps", [(7, 1.3, 30), (6, 0.9, 30),
                                         (10, 4.5, 40), (5, 2.0, 30),
                                         (6, 30.0, 80), (11, 12.0, 80)])
def test_slab_against_mpmath_propagator(n, depth, dps):
    st = nfold_star(n)
    rng = np.random.default_rng(n)
    top = rng.uniform(0.2, 2.0, len(st.top))
    bottom = rng.uniform(0.0, 1.0, len(st.bottom))
    sol = nfold_slab(n, depth, top, bottom)
    F0_ref, Fd_ref = mp_slab(n, depth, top, bottom, dps)
    F = sol(np.array([0.0, depth]))
    scale = np.max(np.abs(F0_ref))
    np.testing.assert_allclose(F[:, 0], F0_ref, rtol=1e-9, atol=1e-11 * scale)
    np.testing.assert_allclose(F[:, 1], Fd_ref, rtol=1e-9, atol=1e-11 * scale)


def test_slab_matches_boltzmann_vertical_star_ivp():
    """Integrate dfcn.boltzmann(P, fusion=False) from the slab's F(0)."""
    star = Star("vertical")
    d = 1.0
    sol = nfold_slab(6, d, [1.0, 0.3, 0.5], [0.2, 0.0, 0.1])
    zs = np.linspace(0, d, 11)
    ivp = solve_ivp(lambda z, P: boltzmann(P, fusion=False) / star.vz,
                    (0, d), sol(0.0)[:, 0], t_eval=zs, rtol=1e-12, atol=1e-13,
                    method="DOP853")
    np.testing.assert_allclose(ivp.y, sol(zs), rtol=1e-9, atol=1e-10)
    # The boundary conditions hold.
    np.testing.assert_allclose(sol(0.0)[list(star.top), 0], [1.0, 0.3, 0.5][:1]
                               + [0.3, 0.5], rtol=1e-13)
    np.testing.assert_allclose(sol(d)[list(star.bottom), 0], [0.2, 0.0, 0.1],
                               atol=1e-13)


@pytest.mark.parametrize("n", PHYSICAL_N)
def test_slab_conserves_sigma_zz_and_sigma_xz(n):
    st = nfold_star(n)
    top = np.linspace(1.0, 2.0, len(st.top))
    sol = nfold_slab(st, 0.7 * nfold_critical_depth(st), top,
                     np.linspace(0.1, 0.4, len(st.bottom)))
    z = np.linspace(0, sol.depth, 50)
    szz, sxx, sxz = st.stress(sol(z))
    np.testing.assert_allclose(szz, sol.sigma_zz, rtol=1e-11)
    np.testing.assert_allclose(sxz, sol.sigma_xz, atol=1e-11 * abs(sol.sigma_zz))
    # sigma_xx is not conserved.
    assert np.ptp(sxx) > 1e-3


def test_deep_slab_does_not_overflow():
    for n in (6, 7, 14):
        st = nfold_star(n)
        sol = nfold_slab(st, 5000.0, np.ones(len(st.top)))
        F = sol(np.linspace(0, 5000.0, 101))
        assert np.all(np.isfinite(F))
        np.testing.assert_allclose(F[list(st.top), 0], 1.0, rtol=1e-12)
        np.testing.assert_allclose(F[list(st.bottom), -1], 0.0,
                                   atol=1e-9 * np.max(np.abs(F)))
        # Beyond the critical depth the theory yields negative densities.
        assert F.min() < 0


def test_symmetric_load_gives_symmetric_solution():
    st = nfold_star(10)
    sol = nfold_slab(st, 2.0, [1.0, 0.5, 0.2, 0.2, 0.5])
    F = sol(np.linspace(0, 2, 7))
    np.testing.assert_allclose(F, F[(-np.arange(10)) % 10], atol=1e-12)
    assert abs(sol.sigma_xz) < 1e-12


# ---------------------------------------------------------------- negative densities

CRITICAL = {5: "0.4969951669678696437", 6: "1.1563651471738758523",
            7: "1.7765973229228399775", 10: "4.5833652091299560138"}


def mp_critical_depth(n, guess):
    M, c = mp_matrix(n, 30)
    bot = [j for j in range(n) if c[j] < 0]
    with mp.workdps(30):
        def f(d):
            E = mp.expm(M * d)
            return mp.det(mp.matrix([[E[i, k] for k in bot] for i in bot]))
        return mp.findroot(f, guess)


@pytest.mark.parametrize("n", sorted(CRITICAL))
def test_critical_depth_against_mpmath(n):
    d = nfold_critical_depth(n)
    assert d == pytest.approx(float(CRITICAL[n]), rel=1e-12)
    assert abs(mp_critical_depth(n, d) - mp.mpf(CRITICAL[n])) < 1e-15


@pytest.mark.parametrize("n", [5, 6, 7, 9, 11])
def test_negativity_depth_equals_critical_depth_for_any_load(n):
    st = nfold_star(n)
    dc = nfold_critical_depth(st)
    rng = np.random.default_rng(7 * n)
    k = len(st.top)
    loads = [(np.eye(k)[0], None),                       # vertical load
             (rng.uniform(0, 1, k), None),               # asymmetric
             (np.ones(k), rng.uniform(0, 1, len(st.bottom)))]
    for top, bottom in loads:
        d = nfold_negativity_depth(st, top, bottom)
        assert d == pytest.approx(dc, abs=1e-9)
        # Just below: nonnegative everywhere; just above: negative somewhere.
        below = nfold_slab(st, dc - 1e-4, top, bottom)(np.linspace(0, dc - 1e-4, 400))
        above = nfold_slab(st, dc + 1e-4, top, bottom)(np.linspace(0, dc + 1e-4, 400))
        assert below.min() > -1e-13 * np.abs(below).max()
        assert above.min() < -1.0


def test_critical_depth_grows_with_n_and_exceeds_horizontal_bound():
    ds = [nfold_critical_depth(n) for n in PHYSICAL_N]
    assert np.all(np.diff(ds) > 0)
    # The paper's sqrt(3)/2 is the horizontal star's bound; the vertical
    # 6-fold star fails later.
    assert nfold_critical_depth(6) > np.sqrt(3) / 2 + 0.28


def test_n3_goes_negative_immediately():
    assert nfold_critical_depth(3) == np.inf
    assert nfold_negativity_depth(3, [1.0]) == 0.0


# ---------------------------------------------------------------- anisotropy

def test_most_unstable_mode_peaks_near_horizontal():
    modes = [nfold_most_unstable_mode(n) for n in (18, 30, 54, 102)]
    gaps = [abs(abs(m.peak) - np.pi / 2) for m in modes]
    assert all(g <= 2 * np.pi / m.star.n for g, m in zip(gaps, modes))
    assert np.all(np.diff(gaps) < 0)
    assert np.all(np.diff([m.eigenvalue for m in modes]) > 0)
    assert modes[-1].star.splittings == tuple(range(1, 18))
    for m in modes:
        np.testing.assert_allclose(m.star.M @ m.vector, m.eigenvalue * m.vector,
                                   atol=1e-9 * m.eigenvalue)
    # The weight is concentrated on the near-horizontal directions.
    v = modes[-1].vector
    near = np.abs(np.cos(modes[-1].star.theta)) < 0.1
    assert np.sum(v[near] ** 2) > 0.9 * np.sum(v ** 2)


def test_most_unstable_mode_bad_input():
    with pytest.raises(ValueError, match="max_angle"):
        nfold_most_unstable_mode(30, max_angle=np.pi / 2)
    with pytest.raises(ValueError, match="max_angle"):
        nfold_most_unstable_mode(6, max_angle=0.5)


def test_boundary_matrices_match_basis_and_search_range():
    from dfcn.nfold import _boundary_matrices
    md = nfold_modes(9)
    st = md.star
    for d in (0.3, 7.0, 300.0):
        B = _boundary_matrices(md, d)[0]
        k = len(st.top)
        np.testing.assert_allclose(B[:k], md.basis(0.0, d)[list(st.top), :, 0])
        np.testing.assert_allclose(B[k:], md.basis(d, d)[list(st.bottom), :, 0])
        assert np.max(np.abs(B[:, 2 + md.partners.shape[1]:])) <= 1.0
    assert nfold_critical_depth(14, max_depth=5.0) == np.inf
    assert nfold_negativity_depth(14, np.eye(7)[0], max_depth=5.0) == np.inf


def _boltzmann_critical_depth(orientation):
    """First singular depth of the linear slab built from dfcn.boltzmann.

    Horizontal directions (vz = 0) are algebraic and eliminated; the
    propagator is scipy's expm, independent of dfcn.nfold.
    """
    from scipy.linalg import expm
    from scipy.optimize import brentq

    st = Star(orientation)
    J = boltzmann(np.eye(6), fusion=False)
    lat = list(st.lateral)
    act = [i for i in range(6) if i not in lat]
    Jr = J[np.ix_(act, act)]
    if lat:
        Jr = Jr - J[np.ix_(act, lat)] @ np.linalg.solve(J[np.ix_(lat, lat)],
                                                        J[np.ix_(lat, act)])
    M = Jr / st.vz[act][:, None]
    bot = [k for k, i in enumerate(act) if st.vz[i] < 0]
    f = lambda d: np.linalg.det(expm(M * d)[np.ix_(bot, bot)])  # noqa: E731
    ds = np.arange(0.05, 3.0, 0.05)
    v = np.array([f(d) for d in ds])
    i = np.flatnonzero(np.sign(v[1:]) != np.sign(v[:-1]))[0]
    return brentq(f, ds[i], ds[i + 1], xtol=1e-14)


def test_critical_depth_criterion_reproduces_paper_horizontal_bound():
    # The same criterion gives the paper's sqrt(3)/2 for the horizontal star
    # (Sec. 3) and the n = 6 value of dfcn.nfold for the vertical one.
    assert _boltzmann_critical_depth("horizontal") == pytest.approx(
        np.sqrt(3) / 2, rel=1e-12)
    assert _boltzmann_critical_depth("vertical") == pytest.approx(
        nfold_critical_depth(6), rel=1e-12)


def test_very_deep_slab_is_not_mistaken_for_a_critical_depth():
    """Regression: the secular column (growing like d) made the boundary
    matrix look singular, so d >~ 1e13 was reported as a 'critical depth';
    depths beyond 1e15 are now refused by name."""
    for d in (1e6, 1e14):
        sl = nfold_slab(6, d, [1.0, 0.5, 0.5])
        F = sl(np.linspace(0.0, d, 9))
        assert np.all(np.isfinite(F))
        np.testing.assert_allclose(sl.star.C2 @ F, sl.sigma_zz, atol=1e-9)
        np.testing.assert_allclose(F[:, 0][list(sl.star.top)], [1.0, 0.5, 0.5],
                                   rtol=1e-12)
        np.testing.assert_allclose(F[:, -1][list(sl.star.bottom)], 0.0,
                                   atol=1e-12)
    with pytest.raises(ValueError, match=r"depth must be in \(0, 1e15\]"):
        nfold_slab(6, 1e300, [1.0, 1.0, 1.0])


@pytest.mark.parametrize("kwargs, message", [
    (dict(max_depth=1e8), "max_depth must be in (0, 1e+06] (splitting "
                          "lengths); got 100000000.0"),
    (dict(step=1e-12), "step must be >= max_depth / 1e+06 = 5e-05 (at most "
                       "1e+06 scan points); got step = 1e-12"),
    (dict(max_depth=0.0), "max_depth must be in (0, 1e+06] (splitting "
                          "lengths); got 0.0"),
])
def test_depth_scans_are_bounded(kwargs, message):
    """Regression: max_depth=1e8 tried to allocate 74.5 GiB, step=1e-12
    364 TiB; now the scan has at most 1e6 points."""
    from dfcn import nfold_critical_depth, nfold_negativity_depth
    for f in (lambda: nfold_critical_depth(6, **kwargs),
              lambda: nfold_negativity_depth(6, [1.0, 0.0, 0.0], **kwargs)):
        with pytest.raises(ValueError) as info:
            f()
        assert str(info.value) == message


def test_depth_scan_shorter_than_one_step():
    """Regression: max_depth < step raised IndexError; the scan is then the
    single depth max_depth."""
    from dfcn import nfold_critical_depth
    d = nfold_critical_depth(6)
    assert nfold_critical_depth(6, max_depth=0.001) == float("inf")
    assert nfold_critical_depth(6, max_depth=0.001, step=0.001) == \
        float("inf")
    assert nfold_critical_depth(6, max_depth=2 * d) == d
