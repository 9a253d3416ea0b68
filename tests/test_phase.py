"""The P1-P3 phase portrait (Fig. traj)."""

import numpy as np
import pytest

import dfcn
from dfcn import PhasePortrait, phase_portrait, slab

EPS = np.finfo(float).eps


@pytest.fixture(scope="module")
def pp():
    return phase_portrait(p1_max=4.0, p3_max=3.0, depth=2.0)


def test_fixed_line(pp):
    x, y = pp.fixed_line
    assert np.allclose(x * y, 1.0, rtol=4 * EPS)
    assert x.min() >= 0 and x.max() <= pp.p1_max + 1e-12
    assert y.max() <= pp.p3_max * (1 + 1e-12)
    assert np.all(np.diff(x) > 0)
    tx, ty = pp.tangent_line
    assert np.allclose(tx + ty, 2.0) and np.all(tx >= 0) and np.all(ty >= 0)


def test_trajectories(pp):
    assert len(pp.trajectories) == pp.G.size == pp.above.size
    assert np.any(pp.G == 2.0)
    for seg, g, up in zip(pp.trajectories, pp.G, pp.above):
        x, y = seg
        assert np.allclose(x + y, g, rtol=0, atol=4 * EPS * g)       # slope -1
        assert np.all(x >= 0) and np.all(x <= pp.p1_max * (1 + 1e-15))
        assert np.all(y >= -4 * EPS * g)
        assert np.all(y <= pp.p3_max + 4 * EPS * g)
        # No trajectory crosses the fixed line: interior points on one side.
        t = np.linspace(0.01, 0.99, 25)
        xi = x[0] + t * (x[1] - x[0])
        side = xi * (g - xi) - 1.0
        assert np.all(side > 0) if up else np.all(side <= 0)
    # A G > 2 line inside the window is split at the fixed points s, 1/s.
    segs = [s for s, g in zip(pp.trajectories, pp.G) if g == 3.0]
    assert len(segs) == 3
    ends = sorted({round(v, 12) for s in segs for v in s[0]})
    s = 1.5 + np.sqrt(1.25)
    assert np.isclose(ends[1], 1 / s) and np.isclose(ends[2], s)


def test_arrows_follow_the_flow(pp):
    """Arrows point along dP1/dz = k (1 - P1 P3), dP3/dz = -dP1/dz."""
    x0, y0, x1, y1 = pp.arrows
    assert x0.size == len(pp.trajectories)
    dx, dy = x1 - x0, y1 - y0
    assert np.allclose(dx, -dy)
    xm, ym = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    flow = np.sign(1.0 - xm * ym)
    assert np.all(np.sign(dx) == flow)
    assert np.all(dx[pp.above] < 0) and np.all(dx[~pp.above] > 0)
    # And along an actual profile: above the line P1 decreases with depth.
    # (to rounding: 1 ulp where the evaluation switches anchor at z = C.)
    p = slab("horizontal", 3.0, 3.0, 2.0)
    assert np.all(np.diff(p.P[1]) <= 2 * EPS * p.P[1, :-1])
    assert p.P[1, -1] < p.P[1, 0] - 2
    q = slab("horizontal", 0.5, 0.5, 2.0)
    assert np.all(np.diff(q.P[1]) >= -2 * EPS * q.P[1, :-1])


def _y_min(a, depth):
    return slab("horizontal", a, 0.0, depth, z=[0.0]).P[3, 0]


def test_regions_are_the_admissible_starts(pp):
    sliver, upper = pp.regions
    assert len(pp.region_names) == 2
    n = sliver.shape[1] // 2
    a, lo = sliver[:, :n]
    assert np.allclose(lo, [min(_y_min(ai, 2.0), pp.p3_max) for ai in a])
    env = np.where(a < 1, 2 - a, 1 / np.maximum(a, 1))
    assert np.all(sliver[1, n:][::-1] >= lo)
    assert np.allclose(sliver[1, n:][::-1], np.clip(env, lo, pp.p3_max))
    assert np.allclose(upper[:, -2:], [[pp.p1_max, 0.0], [pp.p3_max] * 2])
    # Every solution starts at U = (P1(0), P3(0)) with P3(0) >= y_min(P1(0)),
    # and the lower boundary itself is reached (b = 0).
    rng = np.random.default_rng(1)
    for _ in range(40):
        ai, bi = rng.uniform(0, 4), rng.uniform(0, 4)
        u3 = slab("horizontal", ai, bi, 2.0, z=[0.0]).P[3, 0]
        assert u3 >= _y_min(ai, 2.0) * (1 - 1e-14)


def test_deep_regions_hug_the_envelope():
    """Deep slabs: sliver ~exp(-2 k gamma d) under the fixed line (P1 > 1),
    ~1/d under the tangent line (P1 < 1) -- the paper's shaded band."""
    deep = phase_portrait(depth=40.0, n_region=41)
    n = deep.regions[0].shape[1] // 2
    a, lo = deep.regions[0][:, :n]
    hi = deep.regions[0][1, n:][::-1]
    big = a > 2.0
    assert np.all(hi[big] - lo[big] < 1e-12)
    small = (a > 0.05) & (a < 0.8)
    w = hi[small] - lo[small]
    assert np.all(w > 1e-4) and np.all(w < 0.2)
    w80 = phase_portrait(depth=80.0, n_region=41).regions[0]
    w80 = (w80[1, n:][::-1] - w80[1, :n])[small]
    assert np.all(w80 < 0.6 * w)                        # ~1/d


def test_trajectory_helper():
    p = slab("horizontal", 2.0, 0.3, 5.0)
    t = PhasePortrait.trajectory(p)
    assert t.shape == (2, p.z.size)
    assert np.allclose(t.sum(axis=0), p.G, rtol=4 * EPS)
    assert np.array_equal(t[0], p.P[1])
    with pytest.raises(ValueError, match="horizontal"):
        PhasePortrait.trajectory(slab("vertical", 1.0, 1.0, 1.0))
    assert dfcn.phase_portrait is phase_portrait


@pytest.mark.parametrize("kw,match", [
    (dict(p1_max=1.0), "p1_max"),
    (dict(p3_max=float("nan")), "p3_max"),
    (dict(depth=0.0), "depth"),
    (dict(G=[1.0, -2.0]), "G"),
    (dict(n_region=3), "n_region"),
    (dict(n_fixed=2.5), "n_fixed"),
])
def test_bad_input(kw, match):
    with pytest.raises(ValueError, match=match):
        phase_portrait(**kw)
