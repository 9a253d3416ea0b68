"""Property tests (hypothesis): the physics invariants on random inputs.

The same invariants as tests/test_stability.py - force balance, boundary
conditions, the fixed-point residual, Eq. hp2, the trace of M(q), the
mirror / conjugate symmetry - drawn at random over the models' ranges.
"""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from dfcn import (GaussianLoad, Star, boltzmann, boltzmann_jacobian, fixed_point, low_q,
                  poisson_ratios, response, slab, spectrum)
from dfcn.linear import fourier_operator

SETTINGS = settings(max_examples=40, deadline=None, derandomize=True)
FEW = settings(max_examples=12, deadline=None, derandomize=True)


def log_uniform(lo, hi):
    return st.floats(math.log10(lo), math.log10(hi)).map(lambda e: 10.0 ** e)


phis = st.floats(-math.pi / 6, 0.0)
p_above_1 = log_uniform(1e-6, 1e3).map(lambda t: 1.0 + t)


@SETTINGS
@given(phi=phis, A=st.floats(0.0, 8.0), alpha=st.floats(-math.pi, math.pi))
def test_fixed_set_is_a_zero_with_force_balance(phi, A, alpha):
    star = Star(phi)
    fp = fixed_point(star, anisotropy=A, tilt=alpha)
    P = fp.P
    assert np.abs(boltzmann(P)).max() <= 4e-15 * max(1.0, P.max()) ** 2
    J = boltzmann_jacobian(P)
    nJ = np.abs(J).max()
    assert np.abs(star.vz @ J).max() <= 1e-14 * nJ
    assert np.abs(star.vx @ J).max() <= 1e-14 * nJ
    assert np.abs(J @ (P * star.vz)).max() <= 1e-14 * nJ * P.max()


@SETTINGS
@given(phi=phis, P=st.lists(log_uniform(1e-3, 1e3), min_size=6, max_size=6))
def test_splitting_and_fusion_conserve_momentum(phi, P):
    """sum_n v_n R_n(P) = 0 for every P (the origin of force balance)."""
    star = Star(phi)
    P = np.array(P)
    R = boltzmann(P)
    scale = np.abs(P).max() ** 2 + np.abs(P).max()
    assert abs(star.vz @ R) <= 1e-13 * scale
    assert abs(star.vx @ R) <= 1e-13 * scale


@SETTINGS
@given(a=log_uniform(1e-6, 1e6), b=log_uniform(1e-6, 1e6), d=log_uniform(1e-3, 1e3))
def test_horizontal_slab_invariants(a, b, d):
    prof = slab("horizontal", a, b, d)
    P, G = prof.P, prof.G
    assert prof.converged and np.all(np.isfinite(P)) and np.all(P > 0)
    assert P[1, 0] == a and P[3, -1] == b
    assert np.array_equal(P[0], P[1]) and np.array_equal(P[4], P[3])
    assert np.abs(P[1] + P[3] - G).max() <= 1e-12 * G
    hp2 = (G + P[1] * P[3]) / (1 + G)                      # Eq. hp2
    assert np.abs(P[2] - hp2).max() <= 1e-12 * hp2.max()
    assert np.ptp(prof.sigma_zz) <= 1e-12 * prof.sigma_zz.max()
    assert np.abs(prof.sigma_xz).max() <= 1e-15 * prof.sigma_zz.max()
    # Type and monotonicity (Sec. 3): above the fixed line P1 falls with
    # depth, below it rises; the trajectory never crosses P1 P3 = 1.
    B = a * b
    side = np.sign(P[1] * P[3] - 1)
    if abs(B - 1) > 1e-6:
        assert prof.kind == ("I" if B > 1 else ("II" if max(a, b) > 1 else "III"))
        assert np.all(side[np.abs(P[1] * P[3] - 1) > 1e-9] == np.sign(B - 1))


@SETTINGS
@given(a=log_uniform(1e-3, 1e3), b=log_uniform(1e-3, 1e3), d=log_uniform(1e-2, 1e2),
       zs=st.lists(st.floats(0.0, 1.0), min_size=1, max_size=8))
def test_slab_reevaluation_matches(a, b, d, zs):
    """prof.at(z) evaluates the same solution as a solve on those depths."""
    prof = slab("horizontal", a, b, d)
    z = np.sort(np.array(zs) * d)
    again = slab("horizontal", a, b, d, z)
    assert np.allclose(prof.at(z).P, again.P, rtol=1e-13, atol=0)
    assert np.allclose(prof(z), again.P, rtol=1e-13, atol=0)


@SETTINGS
@given(orientation=st.sampled_from(["horizontal", "vertical"]), p=p_above_1,
       q=st.lists(log_uniform(1e-8, 1e3), min_size=1, max_size=12),
       seed=st.integers(0, 2 ** 16))
def test_spectrum_invariants(orientation, p, q, seed):
    star = Star(orientation)
    q = np.array(q)
    kap = spectrum(star, p, q)
    assert kap.shape == (q.size, int(np.count_nonzero(star.vz)))
    assert np.all(np.isfinite(kap))
    M = fourier_operator(fixed_point(star, p), q).M
    tr = np.trace(M, axis1=1, axis2=2)
    scale = np.abs(np.diagonal(M, axis1=1, axis2=2)).sum(axis=1)
    assert np.all(np.abs(kap.sum(axis=1) - tr) <= 1e-12 * scale)
    assert np.all((kap.real < 0).sum(axis=1) == len(star.top))
    # Rows follow their wavenumbers: order of q does not matter.
    perm = np.random.default_rng(seed).permutation(q.size)
    assert np.allclose(spectrum(star, p, q[perm]), kap[perm], rtol=1e-13, atol=0)
    # M(-q) = conj(M(q)) for the mirror-symmetric stars.
    neg = np.conj(spectrum(star, p, -q))
    for a_row, b_row in zip(kap, neg):
        a_s = np.sort_complex(a_row)
        b_s = np.sort_complex(b_row)
        tol = 1e-12 * np.abs(a_s) + 32 * np.finfo(float).eps * np.abs(a_s).max()
        assert np.all(np.abs(a_s - b_s) <= tol)


@SETTINGS
@given(orientation=st.sampled_from(["horizontal", "vertical"]), p=p_above_1)
def test_low_q_propagation_is_sqrt_nu2(orientation, p):
    """Sec. 5.1: sigma_xx / sigma_zz -> c^2 along the peaks and c^2 = nu2."""
    D, c = low_q(orientation, p)
    assert D > 0 and 0 < c < 1
    assert abs(c * c - poisson_ratios(orientation, p)[1]) <= 1e-10 * c * c


@FEW
@given(p=st.floats(1.2, 20.0), width=log_uniform(0.05, 3.0), z=st.floats(0.0, 300.0),
       amps=st.tuples(st.floats(0.1, 2.0), st.floats(0.1, 2.0)))
def test_response_force_balance_and_load(p, width, z, amps):
    star = Star("horizontal")
    load = GaussianLoad({0: amps[0], 1: amps[1]}, width)
    D, c = low_q(star, p)
    half = 8 + 10 * width + 1.2 * c * z + 8 * math.sqrt(2 * D * z)
    x = np.linspace(-half, half, 2001)
    res = response(star, p, load, x, np.array([0.0, z]), rtol=1e-7)
    assert np.all(np.isfinite(res.P)) and np.all(res.error_estimate <= 1e-7)
    # Entering directions at z = 0 carry the load.
    shape = np.exp(-(x / width) ** 2)
    assert np.abs(res.P[0, 0] - amps[0] * shape).max() <= 1e-6 * max(amps)
    assert np.abs(res.P[1, 0] - amps[1] * shape).max() <= 1e-6 * max(amps)
    # Force balance: the x-integrals are the depth-independent totals.
    dx = x[1] - x[0]
    for i in range(2):
        szz, sxz = res.sigma_zz[i], res.sigma_xz[i]
        edge = max(abs(szz[0]), abs(szz[-1]), abs(sxz[0]), abs(sxz[-1]))
        slack = 2 * half * (res.error_estimate[i] * np.abs(szz).max() + 2 * edge) \
            + 1e-9 * abs(res.force_z)
        assert abs(np.trapezoid(szz, dx=dx) - res.force_z) <= slack
        assert abs(np.trapezoid(sxz, dx=dx) - res.force_x) <= slack
    # Mirror symmetry: swapping the amplitudes of P0 and P1 mirrors x.
    mirrored = response(star, p, GaussianLoad({0: amps[1], 1: amps[0]}, width),
                        x, np.array([0.0, z]), rtol=1e-7)
    tol = 1e-6 * np.abs(res.sigma_zz).max()
    assert np.abs(mirrored.sigma_zz - res.sigma_zz[:, ::-1]).max() <= tol
    assert np.abs(mirrored.sigma_xz + res.sigma_xz[:, ::-1]).max() <= tol
