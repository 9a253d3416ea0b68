"""The 6-fold star, Eq. discretemaster, its Jacobian and Eq. stresstensor."""

import mpmath as mp
import numpy as np
import pytest

import dfcn
from dfcn import Star, boltzmann, boltzmann_jacobian, stress

ORIENTATIONS = ["horizontal", "vertical", -0.3, -0.05]
SQ3 = np.sqrt(3.0)


def test_named_orientations_follow_the_paper():
    h = Star("horizontal")
    assert np.allclose(h.theta, (np.arange(6) - 0.5) * np.pi / 3)
    # P1 points down-right, P2 right, P3 up-right (Fig. stars(a)).
    assert np.allclose([h.vx[1], h.vz[1]], [0.5, SQ3 / 2])
    assert h.vx[2] == 1.0 and h.vz[2] == 0.0
    assert np.allclose([h.vx[3], h.vz[3]], [0.5, -SQ3 / 2])
    assert (h.top, h.bottom, h.lateral) == ((0, 1), (3, 4), (2, 5))
    v = Star("vertical")
    assert v.vz[0] == 1.0 and v.vx[0] == 0.0 and v.vz[3] == -1.0
    assert (v.top, v.bottom, v.lateral) == ((0, 1, 5), (2, 3, 4), ())


@pytest.mark.parametrize("phi", [-np.pi / 6, -0.3, -0.1, 0.0])
def test_float_orientation(phi):
    s = Star(phi)
    assert np.allclose(s.theta, np.arange(6) * np.pi / 3 + phi)
    assert np.allclose(s.vx ** 2 + s.vz ** 2, 1.0)
    assert len(s.top) + len(s.bottom) + len(s.lateral) == 6
    assert all(s.vz[i] > 0 for i in s.top) and all(s.vz[i] < 0 for i in s.bottom)


def test_float_endpoints_are_the_named_stars():
    assert Star(-np.pi / 6) == Star("horizontal")
    assert Star(0.0) == Star("vertical")
    assert hash(Star(-np.pi / 6)) == hash(Star("horizontal"))
    assert Star(-0.3).lateral == () and not Star(-0.3).symmetric


def test_mirror_maps_theta_to_minus_theta():
    for name in ("horizontal", "vertical"):
        s = Star(name)
        m = np.array(s.mirror)
        assert np.allclose(np.exp(1j * s.theta[m]), np.exp(-1j * s.theta))


_ORIENTATION = "(a finite angle phi in radians, or 'horizontal' / 'vertical')"


@pytest.mark.parametrize("bad, error, message", [
    ("diagonal", ValueError, "orientation must be 'horizontal', 'vertical' or "
                             "a finite angle phi in radians; got 'diagonal'"),
    (np.nan, ValueError, f"orientation must be finite {_ORIENTATION}; got nan"),
    (np.inf, ValueError, f"orientation must be finite {_ORIENTATION}; got inf"),
    (10 ** 400, ValueError, f"orientation must be finite {_ORIENTATION}; got "
                            "an integer of 401 digits"),
    (None, TypeError, f"orientation must be a real number {_ORIENTATION}; "
                      "got None"),
    (True, TypeError, f"orientation must be a real number {_ORIENTATION}; "
                      "got True"),
])
def test_bad_orientation(bad, error, message):
    with pytest.raises(error) as info:
        Star(bad)
    assert str(info.value) == message


_ANGLES = [-0.3, -0.05, 0.2, 0.45, np.pi / 6 + 1e-3, 1.0, -2.5, 7.0, 1e3, -1e15]


def _given_directions(angle):
    """Unit vectors (vx, vz) of theta_n = n pi/3 + angle, in 40 digits."""
    mp.mp.dps = 40
    th = [n * mp.pi / 3 + mp.mpf(angle) for n in range(6)]
    return (np.array([float(mp.sin(t)) for t in th]),
            np.array([float(mp.cos(t)) for t in th]))


@pytest.mark.parametrize("angle", _ANGLES)
def test_any_angle_is_a_relabelled_or_mirrored_canonical_star(angle):
    """Star(angle) is the canonical star in [-pi/6, 0]: the given direction
    n is the canonical direction relabel[n] (mirrored x -> -x if
    ``mirrored``); the angle round-trips through repr and pickle."""
    import pickle
    s = Star(angle)
    assert -np.pi / 6 <= s.phi <= 0.0 and s.angle == angle
    assert sorted(s.relabel) == list(range(6))
    vx, vz = _given_directions(angle)
    sign = -1.0 if s.mirrored else 1.0
    r = list(s.relabel)
    assert np.allclose(sign * s.vx[r], vx, atol=1e-13)
    assert np.allclose(s.vz[r], vz, atol=1e-13)
    for clone in (eval(repr(s), {"Star": Star}), pickle.loads(pickle.dumps(s))):
        assert clone == s and clone.angle == s.angle
        assert clone.relabel == s.relabel and clone.mirrored == s.mirrored


@pytest.mark.parametrize("phi", [-0.3, -0.1, -np.pi / 6, 0.0])
@pytest.mark.parametrize("turns", [-3, -1, 1, 2, 6])
def test_star_at_phi_plus_multiples_of_pi_over_3_is_the_same_star(phi, turns):
    s, t = Star(phi), Star(phi + turns * np.pi / 3)
    assert abs(t.phi - s.phi) < 1e-14 and not t.mirrored
    assert t.relabel == tuple((n + turns) % 6 for n in range(6))
    assert t.name == s.name


@pytest.mark.parametrize("angle, name", [(1e-12, "vertical"),
                                         (-1e-12, "vertical"),
                                         (-np.pi / 6 + 1e-12, "horizontal"),
                                         (np.pi / 6 - 1e-13, "horizontal"),
                                         (np.pi / 3 + 5e-13, "vertical")])
def test_angles_near_the_named_stars_snap(angle, name):
    """Regression: fixed_point(1e-12, 3.0) passed the range check unsnapped
    and raised 'no unsheared fixed point bracketed'."""
    assert Star(angle).name == name
    from dfcn import fixed_point
    assert fixed_point(angle, 3.0).P[1] == 3.0


def test_fusion_must_be_a_bool():
    for f in (boltzmann, boltzmann_jacobian):
        with pytest.raises(TypeError) as info:
            f(np.ones(6), fusion="no")
        assert str(info.value) == "fusion must be True or False; got 'no'"
        assert np.array_equal(f(np.ones(6), fusion=np.bool_(False)),
                              f(np.ones(6), fusion=False))


def test_star_is_immutable():
    s = Star("vertical")
    with pytest.raises(AttributeError):
        s.phi = 1.0
    with pytest.raises(ValueError):
        s.vz[0] = 2.0


def test_boltzmann_matches_eq_hmaster():
    rng = np.random.default_rng(1)
    P = rng.uniform(0.1, 3.0, size=6)
    R = boltzmann(P)
    P0, P1, P2, P3, P4, P5 = P
    assert np.isclose(R[1], -P1 + P2 + P0 + (P0 * P2 - P1 * P3 - P1 * P5))
    assert np.isclose(R[2], -P2 + P3 + P1 + (P1 * P3 - P2 * P4 - P2 * P0))
    assert np.isclose(R[3], -P3 + P2 + P4 + (P2 * P4 - P3 * P5 - P3 * P1))
    assert np.allclose(boltzmann(P, fusion=False), -P + np.roll(P, 1) + np.roll(P, -1))


def test_symmetric_reduction_gives_eqs_h1_to_h3():
    # P0 = P1, P5 = P2, P4 = P3 (Sec. 3).
    P1, P2, P3 = 1.7, 0.4, 2.2
    R = boltzmann(np.array([P1, P1, P2, P3, P3, P2]))
    assert np.isclose(R[1], P2 - P1 * P3)
    assert np.isclose(-R[3], -(P2 - P1 * P3))
    assert np.isclose(R[2], P1 + P3 - P2 + P1 * P3 - P2 * (P1 + P3))


@pytest.mark.parametrize("orientation", ORIENTATIONS)
def test_force_balance_identity(orientation):
    """sum_n v_n R_n(P) = 0 for every P: splitting and fusion conserve momentum."""
    s = Star(orientation)
    P = np.random.default_rng(2).uniform(0, 10, size=(6, 50))
    for fusion in (True, False):
        R = boltzmann(P, fusion=fusion)
        scale = np.abs(P).max() ** 2
        assert np.abs(s.vz @ R).max() < 1e-13 * scale
        assert np.abs(s.vx @ R).max() < 1e-13 * scale


def test_jacobian_matches_finite_differences():
    # R is quadratic, so central differences are exact up to rounding.
    P = np.random.default_rng(3).uniform(0.1, 5, size=6)
    h = 1e-3
    for fusion in (True, False):
        J = boltzmann_jacobian(P, fusion=fusion)
        fd = np.empty((6, 6))
        for m in range(6):
            e = np.zeros(6)
            e[m] = h
            fd[:, m] = (boltzmann(P + e, fusion=fusion)
                        - boltzmann(P - e, fusion=fusion)) / (2 * h)
        assert np.allclose(J, fd, rtol=0, atol=1e-11)


def test_jacobian_batched():
    P = np.random.default_rng(4).uniform(0.1, 5, size=(6, 3, 2))
    J = boltzmann_jacobian(P)
    assert J.shape == (6, 6, 3, 2)
    assert np.allclose(J[:, :, 1, 0], boltzmann_jacobian(P[:, 1, 0]))


def test_stress_eq_hhsigma():
    P1, P2, P3 = 2.0, 0.7, 0.3
    s = stress("horizontal", [P1, P1, P2, P3, P3, P2])
    assert np.isclose(s.sigma_zz, 1.5 * (P1 + P3))
    assert np.isclose(s.sigma_xx, 2 * P2 + 0.5 * (P1 + P3))
    assert abs(s.sigma_xz) < 1e-15
    szz, sxx, sxz = s  # unpacks as a tuple
    assert szz == s.sigma_zz


@pytest.mark.parametrize("orientation", ORIENTATIONS)
def test_stress_is_the_sum_of_dyads(orientation):
    st = Star(orientation)
    P = np.random.default_rng(5).uniform(0, 2, size=(6, 4))
    s = stress(st, P)
    for k in range(4):
        sig = sum(P[n, k] * np.outer([st.vz[n], st.vx[n]], [st.vz[n], st.vx[n]])
                  for n in range(6))
        assert np.allclose([s.sigma_zz[k], s.sigma_xx[k], s.sigma_xz[k]],
                           [sig[0, 0], sig[1, 1], sig[0, 1]])
    # Trace = total density (unit vectors).
    assert np.allclose(s.sigma_zz + s.sigma_xx, P.sum(axis=0))


@pytest.mark.parametrize("func", [boltzmann, boltzmann_jacobian,
                                  lambda P: stress("vertical", P)])
def test_direction_axis_must_come_first(func):
    with pytest.raises(ValueError, match="direction axis"):
        func(np.ones((5, 6)))


def test_public_api_is_static_and_complete():
    """``dfcn.__all__`` is a static list (readable without importing), every
    name in it is importable, and the names of the solver modules' own
    ``__all__`` are all reachable from the top level."""
    import ast
    import importlib
    import pathlib
    tree = ast.parse(pathlib.Path(dfcn.__file__).read_text())
    static = [node for node in tree.body if isinstance(node, ast.Assign)
              and any(getattr(t, "id", None) == "__all__" for t in node.targets)]
    assert len(static) == 1
    names = ast.literal_eval(static[0].value)
    assert names == dfcn.__all__ and len(set(names)) == len(names)
    assert not hasattr(dfcn, "__getattr__")
    for name in names:
        assert getattr(dfcn, name).__doc__
    for module in ("star", "fixed", "linear", "spectrum", "slab", "phase",
                   "response", "nfold", "icosa"):
        mod = importlib.import_module(f"dfcn.{module}")
        missing = {n for n in mod.__all__ if n not in names
                   and n not in ("as_star", "check_conditioning")}
        assert not missing, (module, missing)
    for name in ("slow_branches", "SlowBranches", "AsymptoticResponse",
                 "fourier_operator", "Spectrum", "PoissonRatios"):
        assert name in names


@pytest.mark.parametrize("bad", ["abc", [1, 2, "x", 4, 5, 6], None])
def test_non_numeric_P_names_P(bad):
    """Regression: a non-numeric P raised numpy's 'could not convert
    string to float' (or TypeError for None) without naming P."""
    for f in (boltzmann, boltzmann_jacobian, lambda P: stress("vertical", P)):
        with pytest.raises(ValueError, match="^P must"):
            f(bad)


def test_star_pickles_and_copies():
    """Immutable, but picklable (multiprocessing, joblib) and copyable; so
    are the results that hold one."""
    import copy
    import pickle
    from dfcn import fixed_point, slab
    for star in (Star("horizontal"), Star("vertical"), Star(-0.3)):
        for clone in (pickle.loads(pickle.dumps(star)), copy.deepcopy(star)):
            assert clone == star and clone.name == star.name
            assert np.array_equal(clone.vz, star.vz)
    fp = fixed_point("horizontal", 3.0)
    fp2 = pickle.loads(pickle.dumps(fp))
    assert np.array_equal(fp2.P, fp.P) and fp2.star == fp.star
    # Closed form; collocation (z-symmetric data: the mirrored half slab;
    # asymmetric data; no entering chains: the exact zero solution).
    zs = np.array([0.0, 0.3, 0.45, 0.5])
    for prof in (slab("horizontal", 3.0, 3.0, 10.0),
                 slab("vertical", 4.0, 4.0, 2.0),
                 slab("vertical", {0: 4.0, 1: 2.5, 5: 2.5}, 1.0, 2.0),
                 slab("horizontal", 0.0, 0.0, 0.5, method="bvp")):
        prof2 = pickle.loads(pickle.dumps(prof))
        assert prof2 == prof
        assert prof2.error_estimate == prof.error_estimate
        assert np.array_equal(prof2(zs), prof(zs))
        assert prof2.at(zs) == prof.at(zs)
