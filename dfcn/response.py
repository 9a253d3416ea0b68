"""Linear response of the semi-infinite slab to a localised load (Secs. 4, 5.1).

A low density of extra chains is injected at the top surface ``z = 0``
along some of the top-entering directions, ``p_i(x, 0) = a_i exp(-(x/w)^2)``
(:class:`GaussianLoad`), and the linearised Eq. discretemaster about a
uniform fixed point (``p >= 1``, the isotropic point ``p = 1`` included) is
solved in the half-plane ``z >= 0`` with all perturbations decaying as
``z -> inf``.

Method
------
Each Fourier mode obeys Eq. linearh; only the ``m = len(star.top)``
decaying eigenmodes may appear, their amplitudes fixed by the entering
components::

    Q(q, z) = V(q) diag(exp(kappa_j(q) z)) c(q),   V_top(q) c(q) = g_top(q),

``g_i(q) = a_i w sqrt(pi) exp(-q^2 w^2 / 4)``, and (Eq. responseform without
assuming the ``x -> -x`` symmetry)

    p(x, z) = (1/pi) Re int_0^inf exp(i q x) Q(q, z) dq.

At ``q = 0`` the decaying subspace is the null space ``span{P vz, P vx}``
plus the fast decaying modes: ``Q(0)`` exactly, hence the forces
``F_z = int sigma_zz dx`` and ``F_x = int sigma_xz dx`` (force balance).
The modes with their coefficients: :mod:`dfcn._loaded_modes`.

Two wavenumber rules (engines beside this module):

* away from ``p = 1`` (``D <= 8``, Eq. hab / Eq. vab): the trapezoid rule
  on the ladder ``h = 2^-k``, ``h`` from the response's extent (peaks at
  ``c_j z`` of variance ``2 D_j z``, Eq. responselargez) and the ``x`` asked
  for; its error is exactly the periodic images (Poisson summation),
  estimated by ``|p_h - p_2h|``; sums by an exact chirp-z transform
  (:mod:`dfcn._trapezoid`, :mod:`dfcn._czt`);
* near and at ``p = 1`` (``D > 8``): composite Gauss-Kronrod panels graded
  geometrically down to ``c / D`` (the scale of the slow pair's change from
  ``-D q^2 + i c q``, Eq. kab, to ``~ -|q|``), with ``|K21 - G10|`` at every
  ``x`` as the quadrature error (:mod:`dfcn._graded`): no images, so the
  slow tails of range ``D / c`` (algebraic at ``p = 1``) cost nothing.

Both cut the integral where the rigorous envelope of the three stresses,
``max_s sum_nm |w_sn V_nm c_m| exp(Re kappa_m z)`` (Eq. stresstensor), has a
tail below the target, checked on samples up to where the load's transform
is ``1e-312`` of its peak.

Accuracy contract
-----------------
``Response.error_estimate`` bounds ``max_x`` of the absolute error of the
three stresses relative to ``max_x |sigma_zz|`` at each depth (quadrature or
images + truncation + rounding); it meets ``rtol`` unless rounding or the
node budget forbid, and then reports what was reached.  Refused with a
``ValueError`` naming the range: ``p < 1`` (no decaying response carries
force), ``0 < A < 1e-7`` (the slow scale is below the eigen-solves'
rounding; ``p = 1`` itself is computed), ``|x|, z > 1e9``, load widths
outside ``[1e-6, 1e6]``.  Findings and the measured costs: ``docs/response.md``.
"""

from __future__ import annotations

import functools
import math
import types
from dataclasses import dataclass

import numpy as np

from . import _graded, _loaded_modes, _trapezoid
from ._checks import real_array, real_scalar
# (_czt_plan_cached is imported so that clearing this module's caches, as
# the benchmarks do for cold timings, clears the chirp-z plans too)
from ._czt import _czt_plan_cached  # noqa: F401
from ._resolve import check_conditioning, resolve_fixed_point
from .fixed import FixedPoint
from ._deflation import low_q_of
from .star import Stress, as_star, stress

__all__ = ["GaussianLoad", "Response", "ResponseSolver", "response",
           "Extent", "CostHint",
           "flamant", "asymptotic_response", "AsymptoticResponse",
           "SlowBranches", "slow_branches"]

_RTOL_RANGE = (1e-12, 1e-1)
_RTOL_POLISH = 1e-8     # below it the eigenvalues are polished (spectrum)
_FIELDS = ("all", "sigma_zz")   # what evaluate computes
_D_GRADED = 8.0          # above it (near p = 1) the graded rule (_graded)
_A_MIN = 1e-7            # 0 < anisotropy < _A_MIN: refused (unresolvable)
_X_MAX = 1e9             # |x|, z beyond: refused (no grid reaches them)
_Z_BLOCK = 1024          # depths evaluated at once
_WIDTH_RANGE = (1e-6, 1e6)   # load widths the solver accepts


# ---------------------------------------------------------------------------
# The load
# ---------------------------------------------------------------------------

class GaussianLoad:
    """Gaussian injection of chains at the top surface.

    ``p_i(x, 0) = amplitudes[i] * exp(-(x / width)^2)`` on the listed
    top-entering directions ``i``, zero on the other top-entering ones; the
    outgoing directions are free (part of the response).

    Parameters
    ----------
    amplitudes : mapping {int: float}
        Direction index (0..5) -> amplitude.  The indices must enter at the
        top for the star the load is used with; :func:`response` checks.
    width : float
        ``w > 0``.

    Notes
    -----
    Presets (``eps`` the amplitude):

    * :meth:`hhresponse` - horizontal star, ``P0 = P1``, width
      ``sqrt(0.4)``, i.e. the paper's ``a_j = exp(-q^2 / 10)``
      (Fig. hhresponse);
    * :meth:`vertical_p0` - vertical star, ``P0`` alone, width 0.09
      (Eq. vpertchoices, first choice);
    * :meth:`vertical_p1p5` - vertical star, ``P1 = P5 = 2 eps``, width 0.09
      (Eq. vpertchoices, second choice; Fig. hvcontour).
    """

    __slots__ = ("_amps", "width")

    def __init__(self, amplitudes, width):
        try:
            items = dict(amplitudes).items()
        except (TypeError, ValueError):
            raise ValueError("amplitudes must be a mapping {direction index "
                             f"(0..5): amplitude}}; got {amplitudes!r}") from None
        amps = {}
        for key, val in items:
            if (isinstance(key, (bool, np.bool_))
                    or not isinstance(key, (int, np.integer))
                    or not 0 <= int(key) <= 5):
                raise ValueError("amplitudes keys must be direction indices "
                                 f"0..5; got {key!r}")
            amps[int(key)] = real_scalar(f"amplitudes[{int(key)}]", val)
        if not amps or all(v == 0.0 for v in amps.values()):
            raise ValueError("amplitudes must contain at least one nonzero "
                             "amplitude")
        object.__setattr__(self, "_amps", tuple(sorted(amps.items())))
        object.__setattr__(self, "width",
                           real_scalar("width", width, low=0.0, low_open=True,
                                       allowed="> 0"))

    def __setattr__(self, key, value):
        raise AttributeError("GaussianLoad is immutable")

    def __reduce__(self):
        # Rebuilt through __init__ (pickle's default restores the slots by
        # setattr, which an immutable object refuses).
        return type(self), (dict(self._amps), self.width)

    @property
    def amplitudes(self):
        """Read-only mapping {direction: amplitude}."""
        return types.MappingProxyType(dict(self._amps))

    def __eq__(self, other):
        return (isinstance(other, GaussianLoad) and other._amps == self._amps
                and other.width == self.width)

    def __hash__(self):
        return hash(("GaussianLoad", self._amps, self.width))

    def __repr__(self):
        return f"GaussianLoad({dict(self._amps)!r}, width={self.width!r})"

    @classmethod
    def hhresponse(cls, eps=1.0):
        """Fig. hhresponse: horizontal star, ``P0 = P1``, width sqrt(0.4)."""
        return cls({0: eps, 1: eps}, math.sqrt(0.4))

    @classmethod
    def vertical_p0(cls, eps=1.0):
        """Eq. vpertchoices (first): vertical star, ``P0 = eps``, width 0.09."""
        return cls({0: eps}, 0.09)

    @classmethod
    def vertical_p1p5(cls, eps=1.0):
        """Eq. vpertchoices (second): ``P1 = P5 = 2 eps``, width 0.09."""
        return cls({1: 2 * eps, 5: 2 * eps}, 0.09)

    def top_amplitudes(self, star):
        """Amplitudes on ``star.top`` (in that order); checks the indices.

        Raises
        ------
        ValueError
            If a loaded direction does not enter at the top of ``star``.
        """
        star = as_star(star)
        for n, _ in self._amps:
            if n not in star.top:
                raise ValueError(
                    f"load direction {n} does not enter at the top of "
                    f"{star!r}: the top-entering directions are {star.top}")
        amps = dict(self._amps)
        return np.array([amps.get(n, 0.0) for n in star.top])

    def transform(self, star, q):
        """``g_i(q) = a_i w sqrt(pi) exp(-q^2 w^2 / 4)`` on ``star.top``.

        Returns
        -------
        ndarray, shape (len(q), len(star.top))
        """
        return self._transform(self.top_amplitudes(star),
                               np.asarray(q, dtype=float))

    def _transform(self, a, q):
        """:meth:`transform` for amplitudes ``a`` already on ``star.top``."""
        w = self.width
        return (w * math.sqrt(math.pi) * np.exp(-(q * w) ** 2 / 4))[:, None] * a

    def profile(self, star, x):
        """The injected perturbation ``p_n(x, 0)``, shape (6, len(x))."""
        star = as_star(star)
        a = self.top_amplitudes(star)
        x = np.atleast_1d(np.asarray(x, dtype=float))
        out = np.zeros((6, x.size))
        out[list(star.top)] = a[:, None] * np.exp(-(x / self.width) ** 2)
        return out


# ---------------------------------------------------------------------------
# Slow branches (Eq. kab) of a general fixed point
# ---------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class SlowBranches:
    """Low-q form ``kappa_j = -i c_j q - D_j q^2 + O(q^3)`` of the two slow
    decaying branches (Eq. kab; ``c_j`` is the peak slope ``x = c_j z``).

    Attributes
    ----------
    c : ndarray, shape (2,)
        Peak slopes, descending (right-moving first).
    D : ndarray, shape (2,)
        Diffusion constants (> 0 for a decaying response).
    """

    c: np.ndarray
    D: np.ndarray

    def __iter__(self):                 # unpacks as c, D
        return iter((self.c, self.D))


def _slow_branches(fp):
    """Per-branch ``c_j``, ``D_j`` from :func:`dfcn.spectrum.low_q` (exact
    second-order perturbation theory), as peak slopes, descending; ``fp``
    passed :func:`check_conditioning`."""
    lq = low_q_of(fp)
    # low_q's "minus" branch exp(i q (x - c_minus z)) peaks at x = +c_minus z.
    return SlowBranches(c=np.array([lq.c_minus, -lq.c_plus]),
                        D=np.array([lq.D_minus, lq.D_plus]))


def slow_branches(star, p=None, *, anisotropy=None, tilt=None):
    """The two slow branches (Eq. kab) at a fixed point, any star.

    Parameters
    ----------
    star, p, anisotropy, tilt
        As in :func:`dfcn.fixed_point`.

    Returns
    -------
    SlowBranches
        For the symmetric stars ``c = (+c, -c)`` and ``D = (D, D)`` with
        Eq. hab (horizontal) and Eq. vab (vertical).

    Examples
    --------
    >>> b = slow_branches("horizontal", 3.0)         # Eq. hab: c = 1/sqrt(3)
    >>> b.c.round(6), b.D.round(6)
    (array([ 0.57735, -0.57735]), array([0.259808, 0.259808]))
    """
    return _slow_branches(check_conditioning(
        _fixed(star, p, anisotropy, tilt, check=False)))


def _fixed(star, p, anisotropy, tilt, *, check=True):
    """The fixed point of a response: :func:`resolve_fixed_point` plus the
    response's own rule that the upward chains must not dominate (p >= 1)."""
    if check and anisotropy is None and p is not None:
        p = real_scalar("p", p, low=0.0, low_open=True,
                        allowed=">= 1 (P1 at the fixed point)")
        if p < 1.0:
            raise ValueError(
                f"p must be >= 1; got p = {p!r}: for p < 1 the upward chains "
                "dominate and the slow branches grow with depth, so no "
                "decaying response exists")
    fp = resolve_fixed_point(star, p, anisotropy=anisotropy, tilt=tilt,
                             linear=check)
    return _near_isotropic_check(fp) if check else fp


def _near_isotropic_check(fp):
    """Refuse ``0 < A < _A_MIN``: there the slow pair's scale ``c / D ~ A``
    near ``q = 0`` is below the rounding of the eigen-solves (the fields are
    those of ``p = 1`` to ``O(A)``)."""
    if 0.0 < fp.anisotropy < _A_MIN:
        raise ValueError(
            f"the fixed point is too close to the isotropic point to resolve "
            f"(anisotropy A = {fp.anisotropy:.3g}, p = {fp.p!r}): need A = 0 "
            f"(p = 1 exactly) or A >= {_A_MIN:g} (|p - 1| >~ {_A_MIN:g}); the "
            "fields differ from those at p = 1 by O(A)")
    return fp


# ---------------------------------------------------------------------------
# Results
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Response:
    """Linear response to a :class:`GaussianLoad`.

    Attributes
    ----------
    x, z : ndarray
        The points asked for (1-D; a scalar argument gives a 0-d array and
        drops that axis from the fields below).
    P : ndarray, shape (6, len(z), len(x)), or None
        Perturbations ``p_n(x, z)`` of all six chain densities (horizontal
        directions included); ``None`` when only ``sigma_zz`` was asked for
        (``fields="sigma_zz"``), as are ``sigma_xx`` and ``sigma_xz``.
    sigma_zz, sigma_xx, sigma_xz : ndarray, shape (len(z), len(x))
        Stress perturbation (Eq. stresstensor).
    error_estimate : ndarray, shape (len(z),)
        Estimated bound on ``max_x`` of the absolute error of the three stress
        components (of ``sigma_zz`` alone with ``fields="sigma_zz"``),
        relative to ``max_x |sigma_zz|`` at that depth (the max
        over the points asked for and over the estimated support of the
        response).  Sum of the aliasing estimate ``|p_h - p_2h|``, the
        envelope tail beyond ``q_max`` and a rounding term.
    q_step, q_max : ndarray, shape (len(z),)
        The trapezoid grid ``q = 0, h, 2h, ... <= q_max`` used at each depth.
    force_z, force_x : float
        ``int sigma_zz dx`` and ``int sigma_xz dx``, exact from ``Q(q = 0)``
        and independent of depth (force balance).
    fixed_point : FixedPoint
    load : GaussianLoad
    """

    x: np.ndarray
    z: np.ndarray
    P: np.ndarray
    sigma_zz: np.ndarray
    sigma_xx: np.ndarray
    sigma_xz: np.ndarray
    error_estimate: np.ndarray
    q_step: np.ndarray
    q_max: np.ndarray
    force_z: float
    force_x: float
    fixed_point: FixedPoint
    load: GaussianLoad


def _concat(parts, x_in, zz_only):
    """One :class:`Response` from depth blocks (1-D ``z``)."""
    first = parts[0]
    cat = lambda name, axis: None if getattr(first, name) is None else \
        np.concatenate([getattr(r, name) for r in parts], axis=axis)  # noqa: E731
    ax = 0
    return Response(
        x=first.x, z=cat("z", 0),
        P=None if zz_only else np.concatenate([r.P for r in parts], axis=1),
        sigma_zz=cat("sigma_zz", ax), sigma_xx=cat("sigma_xx", ax),
        sigma_xz=cat("sigma_xz", ax), error_estimate=cat("error_estimate", 0),
        q_step=cat("q_step", 0), q_max=cat("q_max", 0), force_z=first.force_z,
        force_x=first.force_x, fixed_point=first.fixed_point, load=first.load)


@dataclass(frozen=True)
class Extent:
    """Where the response at one depth is significant (for choosing a view).

    Attributes
    ----------
    z : float
        The depth.
    lo, hi : float
        The smallest interval holding every ``x`` where
        ``|sigma_zz| >= fraction * peak`` (the far field is 0: the load is
        localised): the window to plot.
    peak : float
        ``max_x |sigma_zz|`` at that depth.
    x_peak : float
        Where it is reached.
    fraction : float
        The threshold used.
    tail, tail_x : float
        ``max |sigma_zz|`` outside ``[lo, hi]`` relative to ``peak``, and
        where, on 48 points out to ``tail_reach`` beyond the window: the
        slow tail, to report separately.
    tail_reach : float
        ``min(max(3 D / c, hi - lo), 8 (hi - lo))``.
    tail_range : float
        The range ``D / c`` of the slow tail near ``p = 1`` (``inf`` at
        ``p = 1``, where the tails are algebraic).
    """

    z: float
    lo: float
    hi: float
    peak: float
    x_peak: float
    fraction: float
    tail: float
    tail_x: float
    tail_reach: float
    tail_range: float


@dataclass(frozen=True)
class CostHint:
    """What an :meth:`ResponseSolver.evaluate` call will cost, before it runs.

    Attributes
    ----------
    method : str
        ``"trapezoid"`` (alias-controlled trapezoid rule with chirp-z sums)
        or ``"graded"`` (graded Gauss-Kronrod panels, near and at ``p = 1``).
    nodes : int
        Estimated wavenumber nodes (eigen-solves) of the deepest-costing
        depth.
    work : float
        Estimated node-point products (``nodes * len(x)`` summed over the
        depths for the graded rule, ``(nodes + len(x)) log`` for the
        trapezoid rule).
    slow : bool
        Whether the call is expected to take more than about 0.2 s.
    reason : str
        Why (empty when not slow).
    """

    method: str
    nodes: int
    work: float
    slow: bool
    reason: str


_SLOW_WORK = 2e7         # CostHint.slow above this estimated work


class ResponseSolver:
    """Cached spectral solver of the slab response to one load.

    Parameters
    ----------
    star : Star or str or float
    p : float, optional
        ``P1 >= 1`` of the unsheared fixed line (``p = 1``: the isotropic
        point).
    load : GaussianLoad
    rtol : float, default 1e-6
        Target of :attr:`Response.error_estimate`, in ``[1e-12, 1e-1]``.
    anisotropy, tilt : float, optional
        A general fixed point ``P_n = exp(A cos(theta_n - alpha))`` instead
        of ``p`` (see :func:`dfcn.fixed_point`).

    Attributes
    ----------
    fixed_point : FixedPoint
    branches : SlowBranches or None
        Slopes ``c_j`` and diffusion constants ``D_j`` of the two peaks
        (``None`` at the isotropic point, where the low-q form does not
        exist).
    isotropic : bool
        ``p = 1`` (anisotropy 0).
    graded : bool
        Whether the graded Gauss-Kronrod rule is used (near and at
        ``p = 1``, ``D > 8``) rather than the trapezoid rule.
    force_z, force_x : float
        Total forces ``int sigma_zz dx``, ``int sigma_xz dx`` (exact, q = 0).

    Notes
    -----
    The eigen-data ``kappa_j(q)``, ``V(q) c(q)`` depend on the fixed point,
    the load and ``q`` only; they are kept per step ``h = 2^-k`` of the
    nested ladder and extended in ``q`` as needed, so a new depth (the app's
    slider) usually costs only exponentials and one transform.  The
    envelope samples beyond the cut-off (the dyadic ``q = 2^e`` and a few
    geometrically spaced nodes past the end of each grid) are kept too and
    shared with the grids, all wavenumbers being exact dyadic numbers; the
    first evaluation on a step usually needs a single eigen call
    (:mod:`dfcn._trapezoid`; near ``p = 1`` the panels of
    :mod:`dfcn._graded` are shared likewise).
    """

    def __init__(self, star, p=None, load=None, rtol=1e-6, *, anisotropy=None,
                 tilt=None):
        star = as_star(star)
        if not isinstance(load, GaussianLoad):
            raise ValueError(f"load must be a GaussianLoad; got {load!r}")
        self.rtol = real_scalar("rtol", rtol, low=_RTOL_RANGE[0],
                                high=_RTOL_RANGE[1])
        self.load = load
        a = load.top_amplitudes(star)
        # The response is linear in the amplitudes: solved for a / 2^e
        # (exact) and scaled back, so that no amplitude overflows inside.
        self._amp_scale = math.ldexp(1.0, math.frexp(float(np.abs(a).max()))[1] - 1) \
            if np.abs(a).max() > 1e100 else 1.0
        self.amplitudes = a / self._amp_scale
        w = load.width
        if not _WIDTH_RANGE[0] <= w <= _WIDTH_RANGE[1]:
            raise ValueError(
                f"load width must be in [{_WIDTH_RANGE[0]:g}, "
                f"{_WIDTH_RANGE[1]:g}] (in units of the chain length); got "
                f"{w!r}")
        self.fixed_point = fp = _fixed(star, p, anisotropy, tilt)
        self.star = star
        self.top = np.array(star.top)
        # Plain eig's absolute accuracy ~eps ||M|| in kappa costs a relative
        # ~z eps ||M|| in the field: polish only for the tightest tolerances.
        self._polish = self.rtol < _RTOL_POLISH
        # At the isotropic point (A = 0) the low-q form does not exist.
        self.isotropic = fp.anisotropy == 0.0
        self.branches = None if self.isotropic else _slow_branches(fp)
        if not self.isotropic and np.any(self.branches.D <= 0):
            raise ValueError(
                "the slow branches of this fixed point grow with depth "
                f"(D = {self.branches.D}); need the dominant chains pointing "
                "down: p > 1, or tilt with |tilt| small enough")
        if self.isotropic:
            self._tail_range = math.inf
        else:
            c, D = self.branches
            # Range D / c of the slow tail near p = 1 (see TrapezoidRule.support).
            self._tail_range = float(D.max() / max(np.abs(c).max(), 1e-300))
        self._w_sig = star.stress_weights
        self._loaded = _loaded_modes.LoadedModes(
            fp, star, functools.partial(load._transform, self.amplitudes),
            self._polish)
        self._kappa0, self._B0 = self._loaded.zero_mode()
        self._absS0 = self._loaded.moduli(self._B0)
        # Large-q decay rate of the slowest decaying mode: M(q) -> -i q vx/vz
        # + J C^-1 (J_{n, n+3} = 0 couples no two directions of equal
        # vx/vz), so kappa_n -> -i q vx_n/vz_n + J_nn/vz_n, J_nn = -(1 +
        # P_{n+2} + P_{n-2}) (Eq. discretemaster), decaying for vz_n > 0.
        down = np.flatnonzero(star.vz > 0)
        P = fp.P
        self._large_q_rate = float(np.min(
            (1 + P[(down + 2) % 6] + P[(down - 2) % 6]) / star.vz[down]))
        fz, fx = (self._w_sig[[0, 2]] @ self._B0.sum(axis=1)).real
        self._force = (float(fz), float(fx))
        with np.errstate(over="ignore"):
            self.force_z, self.force_x = (float(fz) * self._amp_scale,
                                          float(fx) * self._amp_scale)
        # Beyond q_top the load's transform is below 1e-312 of its peak.
        q_hi = 2 * math.sqrt(720.0) / load.width
        self._e_top = math.ceil(math.log2(q_hi))
        # Near p = 1 (D > _D_GRADED) and at p = 1: the graded rule.
        self.graded = self.isotropic or float(self.branches.D.max()) > _D_GRADED
        if not self.graded:
            self._trapezoid_rule = _trapezoid.TrapezoidRule(
                self._loaded.modes, self._loaded.moduli, self._kappa0,
                self._B0, self._w_sig, self.branches, load.width, self._force,
                self.amplitudes, self._tail_range, self._large_q_rate,
                self._e_top)
        else:
            self._graded_rule = _graded.GradedRule(
                _graded.PanelStore(self._loaded.modes_plain,
                                   self._loaded.moduli),
                self._w_sig,
                0.0 if self.isotropic else 1.0 / self._tail_range,
                self._e_top, self._model_envelope,
                float(np.max(np.abs(star.vx[down] / star.vz[down]))))

    # -- evaluation ---------------------------------------------------------

    def evaluate(self, x, z, *, fields="all"):
        """The response at points ``x`` and depths ``z`` (see :func:`response`)."""
        if not isinstance(fields, str):
            raise TypeError(f"fields must be 'all' or 'sigma_zz' (a str); got "
                            f"{type(fields).__name__}")
        if fields not in _FIELDS:
            raise ValueError(f"fields must be 'all' or 'sigma_zz'; got {fields!r}")
        zz_only = fields == "sigma_zz"
        x_in, z_in = x, z
        x = real_array("x", x_in, ndim=1, at_least_1d=True)
        z = real_array("z", z_in, ndim=1, at_least_1d=True, low=0.0,
                       allowed=">= 0 (depth below the loaded surface)")
        for name, v in (("x", x), ("z", z)):
            if np.abs(v).max() > _X_MAX:
                raise ValueError(
                    f"{name} must satisfy |{name}| <= {_X_MAX:g} (beyond, no "
                    "wavenumber grid resolves the phases q x and the "
                    f"response's extent); got max |{name}| = "
                    f"{np.abs(v).max():g}")
        if z.size > _Z_BLOCK:
            # Depths in blocks: memory grows with len(z) only through the
            # result itself.
            parts = [self.evaluate(x, z[s:s + _Z_BLOCK], fields=fields)
                     for s in range(0, z.size, _Z_BLOCK)]
            return _concat(parts, x_in, zz_only)
        if self.graded:
            return self._evaluate_graded(x, z, x_in, z_in, zz_only)
        P, err, scale, hstep, qmax = self._trapezoid_rule.evaluate(
            x, z, self.rtol, zz_only)
        return self._result(x, z, x_in, z_in, zz_only, P, err, scale, hstep,
                            qmax)

    def _evaluate_graded(self, x, z, x_in, z_in, zz_only):
        """:meth:`evaluate` by the graded rule (near and at ``p = 1``)."""
        def fail(i, nodes):
            raise ValueError(
                f"at depth z = {z[i]:g} with |x| up to {np.abs(x).max():g} the "
                f"graded wavenumber rule would need {nodes:.3g} nodes (limit "
                f"{_graded.MAX_NODES:.0e}); ask for x closer to the load "
                "(|x| + 2 z <= ~1e4) or a larger rtol")

        P, quad, tail, noise, scale, dq, qcut = self._graded_rule.evaluate(
            x, z, self.rtol, zz_only, self._probe_points, fail)
        err = quad + tail + noise
        return self._result(x, z, x_in, z_in, zz_only, P, err, scale, dq, qcut)

    def _probe_points(self, z):
        """x of the scale probes at each depth, (nz, 17): across the core of
        the response (the peaks at ``c_j z`` widened by the load and the
        depth; at ``p = 1`` about ``|x| <= z``)."""
        c = (np.zeros(2) if self.branches is None else self.branches.c)
        half = 3 * self.load.width + 0.5 * z + 1.0
        lo = np.minimum(c.min() * z, 0.0) - half
        hi = np.maximum(c.max() * z, 0.0) + half
        t = np.linspace(0.0, 1.0, 17)
        return lo[:, None] + (hi - lo)[:, None] * t

    def _model_envelope(self, q, z):
        """A priori envelope (nz, nq) of the stresses: ``q = 0`` moduli, the
        load's Gaussian and ``exp(-z min(D q^2, q / 2, r))`` (only a
        first guess of the graded rule's cut-off, checked a posteriori)."""
        w = self.load.width
        D = math.inf if self.branches is None else float(self.branches.D.min())
        r = self._large_q_rate
        A = float(self._absS0.sum(axis=1).max()) + 1e-300
        with np.errstate(invalid="ignore"):
            d = np.minimum(np.minimum(D * q * q, 0.5 * q), r)
        return A * np.exp(-(q * w) ** 2 / 4 - z[:, None] * d[None])

    def _result(self, x, z, x_in, z_in, zz_only, P, err, scale, hstep, qmax):
        """The :class:`Response` (scalar ``x`` or ``z`` drop their axis)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = np.where(scale > 0, err / np.where(scale > 0, scale, 1.0),
                           np.inf)
        iz = slice(None) if np.ndim(z_in) else 0
        ix = slice(None) if np.ndim(x_in) else 0
        if self._amp_scale != 1.0:
            with np.errstate(over="ignore", invalid="ignore"):
                P = P * self._amp_scale
                sig = None if zz_only else stress(self.star, P)
            if not (np.all(np.isfinite(P)) and (sig is None or np.all(
                    np.isfinite([sig.sigma_zz, sig.sigma_xx, sig.sigma_xz])))):
                raise ValueError(
                    "the load's amplitudes are too large: the response "
                    "overflows double precision (need max |amplitude| <~ "
                    f"1e307); got amplitudes {dict(self.load.amplitudes)}")
        if zz_only:
            szz, sig, P = P[0], None, None
        else:
            sig = stress(self.star, P)
            szz, P = sig.sigma_zz, P[:, iz, ix]
        return Response(
            x=x[ix], z=z[iz], P=P, sigma_zz=szz[iz, ix],
            sigma_xx=None if sig is None else sig.sigma_xx[iz, ix],
            sigma_xz=None if sig is None else sig.sigma_xz[iz, ix],
            error_estimate=rel[iz], q_step=hstep[iz], q_max=qmax[iz],
            force_z=self.force_z, force_x=self.force_x,
            fixed_point=self.fixed_point, load=self.load)

    def extent(self, z, fraction=1e-2):
        """Where the response at depth ``z`` is significant (see :class:`Extent`).

        ``sigma_zz`` is evaluated on 801 points across a window about the
        peaks (``c_j z`` widened by the load and the depth), doubled until
        the field at the window's edges is below ``fraction`` of the peak.

        Parameters
        ----------
        z : float
            Depth ``>= 0``.
        fraction : float, default 1e-2
            In ``(0, 0.5]``.

        Returns
        -------
        Extent

        Examples
        --------
        >>> from dfcn.response import GaussianLoad, ResponseSolver
        >>> s = ResponseSolver("horizontal", 1.001, GaussianLoad.hhresponse())
        >>> e = s.extent(1.0)
        >>> print(f"[{e.lo:.1f}, {e.hi:.1f}], slow tail range {e.tail_range:.0f}")
        [-9.2, 9.2], slow tail range 1000
        """
        z = real_scalar("z", z, low=0.0, allowed=">= 0")
        fraction = real_scalar("fraction", fraction, low=0.0, low_open=True,
                               high=0.5, allowed="in (0, 0.5]")
        xp = self._probe_points(np.array([z]))[0]
        lo, hi = float(xp[0]), float(xp[-1])
        for _ in range(8):
            x = np.linspace(lo, hi, 801)
            r = self.evaluate(x, z, fields="sigma_zz")
            a = np.abs(r.sigma_zz)
            peak = float(a.max())
            big = np.flatnonzero(a >= fraction * peak)
            if big[0] > 0 and big[-1] < x.size - 1:
                break
            mid, half = 0.5 * (lo + hi), hi - lo
            lo, hi = mid - half, mid + half
        i0, i1 = max(big[0] - 1, 0), min(big[-1] + 1, x.size - 1)
        lo, hi = float(x[i0]), float(x[i1])
        # The slow tail: 24 points each side, geometric out to 3 D / c
        # (at most 8 windows away).
        reach = min(max(3 * self._tail_range, hi - lo), 8 * (hi - lo))
        d = np.geomspace(1e-2 * (hi - lo), reach, 24)
        xt = np.r_[lo - d[::-1], hi + d]
        at = np.abs(self.evaluate(xt, z, fields="sigma_zz").sigma_zz)
        j = int(np.argmax(at))
        return Extent(z=z, lo=lo, hi=hi, peak=peak,
                      x_peak=float(x[np.argmax(a)]), fraction=fraction,
                      tail=float(at[j] / peak), tail_x=float(xt[j]),
                      tail_reach=float(reach), tail_range=self._tail_range)

    def cost(self, x, z):
        """Estimate the cost of ``evaluate(x, z)`` without computing it.

        Returns
        -------
        CostHint

        Examples
        --------
        >>> import numpy as np
        >>> from dfcn.response import GaussianLoad, ResponseSolver
        >>> s = ResponseSolver("horizontal", 1.0001, GaussianLoad.hhresponse())
        >>> h = s.cost(np.linspace(-8, 8, 1000), 1.0)
        >>> h.method, h.slow
        ('graded', False)
        """
        x = real_array("x", x, ndim=1, at_least_1d=True)
        z = real_array("z", z, ndim=1, at_least_1d=True, low=0.0)
        nx = x.size
        if self.graded:
            rule = self._graded_rule
            k = rule.widths(x, z)
            qe = np.array([rule.a_priori_end(z[i:i + 1], int(k[i]), self.rtol)[0]
                           for i in range(z.size)])
            m0 = np.array([rule.first_level(int(kk)) for kk in k])
            panels = qe * 2.0 ** k + (m0 - k) / 2 + 1
            nodes = 21 * panels
            work = float((nodes * (nx + 17)).sum())
            drivers = "x far from the load (|x| + 2 z large), a narrow load"
        else:
            nodes, work = self._trapezoid_rule.cost(x, z, self.rtol)
            drivers = ("a wide x range or a deep z (a fine step), a narrow "
                       "load (a long q range)")
        n = int(np.max(nodes))
        slow = work > _SLOW_WORK or n > 0.5 * (_graded.MAX_NODES if self.graded
                                               else _trapezoid.MAX_NODES)
        reason = ""
        if slow:
            reason = (f"about {n:.3g} wavenumber nodes at the costliest depth "
                      f"and {z.size} depth(s) x {nx} point(s): {drivers}")
        return CostHint(method="graded" if self.graded else "trapezoid",
                        nodes=n, work=work, slow=slow, reason=reason)

# ---------------------------------------------------------------------------
# Public functions
# ---------------------------------------------------------------------------

def response(star, p, load, x, z, rtol=1e-6, *, anisotropy=None, tilt=None,
             fields="all"):
    """Linear response of the semi-infinite slab to a Gaussian load.

    Parameters
    ----------
    star : Star or str or float
    p : float or None
        ``P1 >= 1`` of the unsheared fixed line (``None`` with
        ``anisotropy``).
    load : GaussianLoad
    x : float or array_like
        Horizontal positions.
    z : float or array_like
        Depths ``>= 0``.
    rtol : float, default 1e-6
        Target error relative to ``max |sigma_zz|`` at each depth, in
        ``[1e-12, 1e-1]``.  Where it cannot be met (the rounding floor
        ``~ eps q_max max|x|`` near 1e-12, or the node budget) the achieved
        value is reported in ``error_estimate``, never hidden.
    anisotropy, tilt : float, optional
        General fixed point (see :func:`dfcn.fixed_point`).
    fields : {"all", "sigma_zz"}, keyword-only
        ``"sigma_zz"`` computes ``sigma_zz`` alone (``P``, ``sigma_xx`` and
        ``sigma_xz`` are then ``None``, and ``error_estimate`` is that of
        ``sigma_zz``): one transform row and one alias row per depth instead
        of nine, for maps of the vertical stress.

    Returns
    -------
    Response

    Notes
    -----
    A thin wrapper over :class:`ResponseSolver` (build one to evaluate many
    depths without repeating eigen-solves).  See the module docstring for
    the method (Eq. linearh, Eq. responseform).
    
    Examples
    --------
    The isotropic point, horizontal star, Fig. hhresponse load, ``z = 10``:

    >>> from dfcn.response import GaussianLoad, response
    >>> r = response("horizontal", 1.0, GaussianLoad.hhresponse(), 0.0, 10.0,
    ...              rtol=1e-8)
    >>> print(f"{float(r.sigma_zz):.7f}")
    0.0036870
    >>> bool(r.error_estimate <= 1e-8), abs(r.force_z) < 1e-14
    (True, True)
    """
    return ResponseSolver(star, p, load, rtol, anisotropy=anisotropy,
                          tilt=tilt).evaluate(x, z, fields=fields)


def flamant(x, z, force=1.0, *, force_x=0.0):
    """Elastic half-plane (Flamant) stresses of a point force at the origin.

    Parameters
    ----------
    x, z : array_like
        Position (x to the right, z > 0 down), broadcast together.
    force : float
        Vertical (downward) force.
    force_x : float
        Horizontal force (toward +x).

    Returns
    -------
    Stress
        ``sigma_zz, sigma_xx, sigma_xz`` (it unpacks as the three):
        ``sigma = (2 / pi) (F_z cos t + F_x sin t) / r  e_r e_r`` with
        ``e_r = (x, z) / r``; for ``force_x = 0``
        ``sigma_zz = (2/pi) F z^3 / r^4``, ``sigma_xx = (2/pi) F x^2 z / r^4``,
        ``sigma_xz = (2/pi) F x z^2 / r^4`` (compression positive, the sign of
        ``sum vx vz P`` for chains pointing down-right at ``x > 0``).

    Examples
    --------
    >>> szz, sxx, sxz = flamant([0.0, 1.0], 1.0)     # 2 z^3 / (pi (x^2 + z^2)^2)
    >>> szz.round(6)
    array([0.63662 , 0.159155])
    """
    force = real_scalar("force", force)
    force_x = real_scalar("force_x", force_x)
    x = real_array("x", x, min_size=1)
    z = real_array("z", z, low=0.0, low_open=True, allowed="> 0", min_size=1)
    x, z = np.broadcast_arrays(x, z)
    # Unit vector and 1/r separately: no r^4 to overflow or underflow.
    r = np.hypot(x, z)
    cx, cz = x / r, z / r
    with np.errstate(over="ignore"):
        radial = (2 / np.pi) * (force * cz + force_x * cx) / r
    if not np.all(np.isfinite(radial)):
        raise ValueError("x, z must not be so close to the origin that the "
                         "Flamant stress ~ force / r overflows (need r > "
                         f"~1e-300 |force|); got min r = {r.min():g}")
    return Stress(sigma_zz=radial * cz * cz, sigma_xx=radial * cx * cx,
                  sigma_xz=radial * cx * cz)


@dataclass(frozen=True, eq=False)
class AsymptoticResponse:
    """Large-depth two-Gaussian form (Eq. responselargez).

    Attributes
    ----------
    sigma_zz, sigma_xx, sigma_xz : ndarray, shape (len(z), len(x))
    c, D : ndarray, shape (2,)
        Slopes and diffusion constants of the two peaks.
    weights : ndarray, shape (2,)
        Forces ``f_j`` carried by the peaks.
    """

    sigma_zz: np.ndarray
    sigma_xx: np.ndarray
    sigma_xz: np.ndarray
    c: np.ndarray
    D: np.ndarray
    weights: np.ndarray


def asymptotic_response(star, p, x, z, force_z, force_x=0.0, *,
                        anisotropy=None, tilt=None):
    """Two-Gaussian large-z response (Eq. responselargez).

    ``sigma_zz = sum_j f_j G_j``, ``sigma_xz = sum_j c_j f_j G_j``,
    ``sigma_xx = sum_j c_j^2 f_j G_j`` with
    ``G_j = exp(-(x - c_j z)^2 / (4 D_j z)) / sqrt(4 pi D_j z)`` and
    ``f_j`` from force balance: ``sum f_j = F_z``, ``sum c_j f_j = F_x``.

    Parameters
    ----------
    star, p, anisotropy, tilt
        The fixed point, as in :func:`response`.
    x, z : array_like
        Positions and depths (``z > 0``).
    force_z, force_x : float
        Total forces (e.g. ``Response.force_z``, ``Response.force_x``).

    Returns
    -------
    AsymptoticResponse

    Examples
    --------
    >>> a = asymptotic_response("horizontal", 3.0, [0.0, 5.7735], 10.0, 1.0)
    >>> a.sigma_zz.round(5)                          # at x = 0 and on a peak
    array([[0.00708, 0.08751]])
    """
    fp = _fixed(star, p, anisotropy, tilt)
    c, D = _slow_branches(fp)
    fz = real_scalar("force_z", force_z)
    fx = real_scalar("force_x", force_x)
    x = real_array("x", x, ndim=1, at_least_1d=True)
    z = real_array("z", z, ndim=1, at_least_1d=True, low=1e-100,
                   allowed="in [1e-100, 1e9] (a large-depth form)")
    if np.any(z > 1e9):
        raise ValueError("z must be in [1e-100, 1e9] (a large-depth form); "
                         f"got maximum {float(z.max())!r}")
    f = np.array([fx - c[1] * fz, c[0] * fz - fx]) / (c[0] - c[1])
    zz = z[:, None, None]
    G = np.exp(-(x[None, :, None] - c * zz) ** 2 / (4 * D * zz)) / np.sqrt(
        4 * np.pi * D * zz)
    return AsymptoticResponse(sigma_zz=G @ f, sigma_xx=G @ (c * c * f),
                              sigma_xz=G @ (c * f), c=c, D=D, weights=f)
