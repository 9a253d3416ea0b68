"""Horizontally uniform slab profiles (Sec. 3, Figs. soln and solnv).

The slab ``0 <= z <= d`` is loaded uniformly: the densities of the chains
that *enter* it are given (directions ``star.top`` at ``z = 0``,
``star.bottom`` at ``z = d``); the outgoing densities are found.  With
``d/dx = 0`` Eq. discretemaster becomes ``vz_n dP_n/dz = R_n(P)``; for the
lateral (``vz = 0``) directions of the horizontal star it is algebraic,
``R_l = 0``, and is linear in ``P_l``, so ``P_l`` is eliminated explicitly
(for the symmetric case this is Eq. hp2).

Closed form (horizontal star, ``P0 = P1`` at the top, ``P3 = P4`` at the
bottom)
-------------------------------------------------------------------------
``G = P1 + P3`` is constant and ``dP1/dz = k (1 - P1 P3) = -dP3/dz`` with
``k = 2 G / ((1 + G) sqrt 3)`` (Eq. hp13).  With ``a = P1(0)``,
``b = P3(d)``, ``B = a b``, ``M = max(a, b)``, ``m = min(a, b)`` and the roots
``s >= 1/s`` of ``P^2 - G P + 1`` (``G = s + 1/s``, ``gamma = (s - 1/s)/2``),
the solutions of Eq. solns are selected by

* ``B > 1``: tanh branch (type I), ``s`` in ``(M, inf)``;
* ``B < 1``, ``M > 1``: coth branch (type II), ``s`` in ``[max(1, s0), M)``
  with ``s0 + 1/s0 = a + b``; when ``a + b < 2`` and ``d`` is below
  ``tau2 = (1/(M - 1) - 1/(1 - m)) / k(2)``, ``k(2) = 4/(3 sqrt 3)``, the
  tan branch (``G < 2``) instead, and the rational ``G = 2`` solution at
  ``d = tau2``;
* ``M <= 1``, ``B < 1``: tan branch (type III), ``G`` in ``(a + b, 2)``,
  ``G -> 2`` like ``2 - (pi/(k(2) d))^2`` (or with ``pi/2`` when ``M = 1``);
* ``B = 1``: the uniform fixed point ``(a, 1/a)`` at every depth.

``kind`` is the paper's classification of the boundary data (I: ``B >= 1``,
II: ``B < 1 < M``, III: ``B < 1``, ``M <= 1``); ``branch`` says which
expression of Eq. solns (or which limit) the profile is.

The depth equation ``2 k gamma d = ln[(a - 1/s)(b - 1/s)/((a - s)(b - s))]``
is solved by bracketed root finding in a variable that keeps every factor a
sum of terms of one sign: ``eta = ln|s - M|`` for tanh and deep coth (so
``s - M ~ exp(-2 k gamma d)`` may underflow without loss), ``ln(s - 1)`` with
the atanh form ``ln ratio = log1p(2 gamma Y/(X - gamma Y))`` near ``G = 2``
in the coth branch, and ``G = 2 cos(theta)`` / ``G = 2 sin(phi)`` with
``k g d = atan2(g Y, X)`` (``X = u0 u1 + g^2``, ``Y = G - a - b``,
``u0 = a - G/2``, ``u1 = G/2 - b``) in the tan branch.  ``a b - 1``,
``a - 1``, ``2 - a - b`` and ``M - m`` are rounded once from their exact
values (one IEEE subtraction; ``math.fsum``; Dekker's exact product), so
``B = 1 +- 1e-9`` and ``G = 2 +- 1e-9`` lose nothing.  The brackets start
from the deep-slab asymptotes (``eta`` from ``s = M``; ``theta`` from
``k2 d theta + atan(theta/(1 - M)) + atan(theta/(1 - m)) = pi``), which
for deep slabs are the roots to a few digits or to rounding: a secant step
brackets the root and Brent's method needs 2-8 evaluations.  For tiny data,
``(a + b)/(1 - 2 d/sqrt 3) < 1e-150``, ``G`` is the linear theory's (the
fusion terms are ``~G^2``).

The profile is evaluated from the Riccati initial-value solution anchored at
the boundary from which the flow contracts,
``P(t) = [c + r R] / [1 + R]``, ``r = 1/s``,
``R = (s - c) expm1(2 k gamma t) / (2 gamma)`` formed as
``exp(ln(s - c) + 2 k gamma t - ln(2 gamma)) (1 - exp(-2 k gamma t))`` with
the exponent clipped to ``[-700, 700]`` (so ``s - c`` may underflow; the
clipping changes ``P`` by a relative ``< 1e-100``): ``P1`` from the top
and ``P3`` from the bottom (tanh; the smaller of the two is kept, the
larger is ``G`` minus it), ``P3`` from the bottom and ``P1 = G - P3``
(coth); in the tan branch
``P1 = sin(theta1) / cos(theta1 - beta) = T / (g + T G/2)``,
``T = tan(theta1)``, ``theta1 = theta1(0) + k g z``, ``sin beta = G/2``,
``cos beta = g``, up to ``theta1 = beta`` (``P1 = G/2``, ``z = C``) and the
mirror formula for ``P3`` beyond.  All terms
are positive, so densities from ``1e-8`` to ``1e8`` come out to a relative
accuracy of about ``1e-14`` (tests: ``<= 1e-12`` against 30+ digit mpmath),
except where the float ``z`` or ``d`` itself is ill-conditioned (a
transition of width ``1/(2 k gamma)`` placed at ``z ~ d/2``).  The
distances from both faces, ``z`` and ``d - z``, are formed once from the
given ``z`` (a density ``~ k z`` next to its face evaluated at
``d - (d - z)`` had the relative error ``ulp(d)/z``: 0.8 at ``a = 0``,
``b = 1e-8``, ``d = 1e4``, ``z = 1e-12``).

``error_estimate`` is the a priori rounding bound ``32 eps (1 + phase)``
(``phase = 2 k gamma d`` or ``k g d``), raised, at the very depths returned,
to four times the a posteriori defect of the exact Mobius flow map of
Eq. hp13 between neighbouring depths (P1 forwards, P3 backwards), which is a
lower bound of the true error independent of how ``P`` was evaluated; it is
0 for correct profiles, and reported 0.45 for the old ``d - (d - z)``
evaluation whose true error was 0.82.  It costs as much as the profile, so
it is computed on first access (as are the stresses); ``physical`` needs it
only when some density is negative (non-negative densities are physical
whatever the estimate), and then computes it at once.

Speed: a closed-form profile at 201 depths costs ~25 small-array NumPy
operations (~1 us each: ~20 us even as one bare sequence of NumPy calls),
the root finding in plain floats (a statement-for-statement port of
:func:`scipy.optimize.brentq`'s loop: the same roots, without its ~1 us per
evaluation of call overhead; 2-11 evaluations of ~1 us), and the input
checks: 50-65 us in all (was 95-110 us with the eager estimate and
stresses).

Limits of positive data: ``a = b = 0`` has the zero solution for
``d <= sqrt(3)/2`` and, beyond it, the limit of ``a, b -> 0+``, a
self-sustained network with ``G > 0`` (``P = 0`` also solves the equations
there; it is the ``d < sqrt 3/2`` continuation).  Densities are capped at
``1e100`` so that no product can overflow.

Numerical solution (all other cases)
------------------------------------
A two-point boundary value problem, solved by collocation
(:func:`scipy.integrate.solve_bvp`, 4th-order Lobatto IIIA, analytic
Jacobian) for the non-lateral densities.  Symmetries of the data are built
in: for ``x -> -x`` symmetric data (horizontal and vertical stars) only one
density of each mirror pair is an unknown, which also removes the marginal
tilt mode of the fixed set along which Newton's method otherwise drifts into
sheared states; for ``z -> d - z`` symmetric data (Fig. solnv) the half slab
``[0, d/2]`` is solved with ``P_n = P_{n'}`` at the mid-plane (``n'`` the
mirror image of ``n``, ``theta -> pi - theta``), which pins the
transition at ``d/2`` (its position is otherwise exponentially sensitive to
the data in deep slabs: it sits ~``ln(1/epsilon)/(2 k gamma)`` from a
boundary when the data break the symmetry by ``epsilon``).  The solution is
reached by a homotopy in the boundary data from the isotropic fixed point
``P = 1`` -- an exact solution at every depth -- to the requested data
(step length adapted), which follows the positive branch; continuation in
depth from small data can end on the linear theory's negative branch.  The
final solve at ``tol`` is preceded by one at ``30 tol``; ``error_estimate``
is their largest componentwise relative difference (floored at ``1e-12`` of
the largest density), i.e. the error of the coarser solution, an
over-estimate of the returned one's (tests: true errors are 10-100 times
smaller).  Collocation preserves linear invariants, so ``sigma_zz`` and
``sigma_xz`` are constant to rounding.  If collocation fails (e.g. entering
densities ~1e3, whose layers of width ~1e-3 need more than the 50000-node
limit), the last solution is returned with ``converged=False``,
``error_estimate=inf`` and a message.

Paper vs computation
--------------------
The paper's Sec. 3 states the linear theory's ``P3(d) < 0`` for
``d > sqrt(3)/2`` when ``P1(0), P3(0)`` are given.  With the slab's own
boundary data (``P1(0) = a``, ``P3(d) = b``) the linear theory gives
``G = (a + b) / (1 - 2 d / sqrt 3)``, negative for ``d > sqrt(3)/2``: then
both outgoing densities ``P3(0) = G - a`` and ``P1(d) = G - b`` are negative,
and at ``d = sqrt(3)/2`` there is no solution at all (resonance).

The paper says of type II (e.g. ``P3(d) = 0``) that, followed up from the
bottom, the densities approach their fixed-point values "like 1/z".  The
closed form gives an exponential approach, ``1/s - P3 ~ exp(-2 k gamma
(d - z))``: for ``P1(0) = 3``, ``P3(d) = 0``, ``d = 20`` the logarithmic
decrement per unit depth is 2.3686 = ``2 k gamma`` (``G = 10/3``).  The
``1/z`` law belongs to ``G = 2``, i.e. to type III (and type II with
``P1(0) -> 1``).

``C`` (the centre of the tanh / coth / tan form) behaves like ``1/gamma``
near ``G = 2`` and is ill-conditioned there (relative error up to
``eps G^2/|G^2 - 4|``); the profile itself is not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from functools import cached_property
from numbers import Integral
from typing import Any, Callable, Mapping, NamedTuple, Optional

import numpy as np
from scipy.integrate import solve_bvp

from ._checks import real_array, real_scalar
from ._floats import EPS as _EPS
from ._floats import two_product as _two_product  # noqa: F401 (re-export)
from ._slab_closed import closed_form as _closed_form
from ._slab_closed import linear_closed as _linear_closed
from .star import (Star, Stress, as_star, boltzmann,
                   boltzmann_jacobian)

__all__ = ["SlabProfile", "slab"]

_MAX_DENSITY = 1e100


# ---------------------------------------------------------------------------
# Result
# ---------------------------------------------------------------------------

class _Deferred:
    """A field value computed on first access, ``fn(*args)``."""

    __slots__ = ("fn", "args")

    def __init__(self, fn, *args):
        self.fn, self.args = fn, args


class _LazyField:
    """Data descriptor of a dataclass field that may hold a :class:`_Deferred`.

    The value lives in the instance ``__dict__`` under the field's own name
    (a data descriptor takes precedence over it); a deferred one is computed
    and stored on first access, so ``dataclasses.replace``, ``==`` and
    ``repr`` see the computed value.  Accessed on the class it raises
    ``AttributeError``: the field has no default.
    """

    def __set_name__(self, owner, name):
        self.name = name

    def __get__(self, obj, cls=None):
        if obj is None:
            raise AttributeError(self.name)
        value = obj.__dict__[self.name]
        if type(value) is _Deferred:
            value = obj.__dict__[self.name] = value.fn(*value.args)
        return value

    def __set__(self, obj, value):
        obj.__dict__[self.name] = value


@dataclass(frozen=True)
class SlabProfile:
    """Depth profile of a horizontally uniform slab.

    Attributes
    ----------
    star : Star
    depth : float
        ``d``.
    top, bottom : dict
        Entering densities ``{direction: P_n}`` at ``z = 0`` and ``z = d``.
    z : ndarray, shape (nz,)
        Evaluation depths.
    P : ndarray, shape (6, nz)
        Chain densities (read-only: the stresses and the closed form's
        ``error_estimate`` are computed from it on first access).
    sigma_zz, sigma_xx, sigma_xz : ndarray, shape (nz,)
        Stress (Eq. stresstensor); ``sigma_zz`` and ``sigma_xz`` are constant
        in ``z`` (force balance).  Computed (all three) on first access.
    G, C : float or None
        Constants of Eq. solns (``P1 + P3`` and the centre of the tanh / coth /
        tan form; ``C`` is ``None`` for the fixed point and the zero solution);
        ``G`` is also given for the linear theory; ``None`` otherwise.
    kind : {"I", "II", "III"} or None
        Paper's type of the boundary data (closed-form case only).
    branch : str or None
        ``"tanh"``, ``"coth"``, ``"tan"``, ``"rational"`` (``G = 2``),
        ``"fixed"`` (``B = 1``), ``"zero"`` or ``"linear"``.
    method : str
        ``"closed form"``, ``"collocation"`` or ``"linear closed form"``.
    fusion : bool
    tol : float
        Requested tolerance.
    error_estimate : float
        Estimated largest relative error of ``P``.  For the closed form it
        is computed on first access (the a posteriori check costs as much as
        the profile itself); the value is the same.
    converged : bool
    physical : bool
        All densities non-negative (to within ``error_estimate``, at most
        ``1e-6``, of the largest density, so that rounding of a density
        that should be exactly 0 does not count).
    message : str
    """

    star: Star
    depth: float
    top: dict
    bottom: dict
    z: np.ndarray
    P: np.ndarray
    sigma_zz: np.ndarray = _LazyField()
    sigma_xx: np.ndarray = _LazyField()
    sigma_xz: np.ndarray = _LazyField()
    G: Optional[float]
    C: Optional[float]
    kind: Optional[str]
    branch: Optional[str]
    method: str
    fusion: bool
    tol: float
    error_estimate: float = _LazyField()
    converged: bool
    physical: bool
    message: str
    _evaluate: Callable = field(repr=False, compare=False, default=None)
    _estimate: Optional[Callable] = field(repr=False, compare=False,
                                          default=None)

    def __eq__(self, other):
        """Field by field, arrays by value (two separately computed
        profiles compare equal when every number is the same)."""
        if other.__class__ is not self.__class__:
            return NotImplemented
        for f in fields(self):
            if not f.compare:
                continue
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
                if not np.array_equal(a, b):
                    return False
            elif a != b:
                return False
        return True

    __hash__ = None     # mutable-looking array fields: not hashable

    @classmethod
    def _from_fields(cls, fields):
        """The instance ``cls(**fields)`` (every field given) without the
        generated ``__init__``'s 22 frozen ``object.__setattr__`` calls,
        which took a tenth of a closed-form profile's time."""
        self = object.__new__(cls)
        self.__dict__.update(fields)
        return self

    def __call__(self, z):
        """Densities ``P`` (shape ``(6, nz)``) at new depths, no re-solve."""
        return self._evaluate(_check_z(z, self.depth))

    def at(self, z):
        """The same solution evaluated at the depths ``z`` (no re-solve)."""
        z = _check_z(z, self.depth)
        P = self._evaluate(z)
        P.flags.writeable = False       # the deferred fields read it later
        err = self.error_estimate if self._estimate is None else \
            _Deferred(self._estimate, z, P)
        return replace(self, z=z, P=P, error_estimate=err,
                       **_stress_fields(self.star, P))


# ---------------------------------------------------------------------------
# Input checks
# ---------------------------------------------------------------------------

def _check_z(z, depth):
    if (type(z) is np.ndarray and z.dtype == np.float64 and z.ndim == 1
            and z.size and 0.0 <= z.min() and z.max() <= depth):
        return z            # fast path (NaN fails the comparisons)
    z = real_array("z", np.atleast_1d(np.asarray(z, dtype=float))
                   if np.ndim(z) == 0 else z, ndim=1,
                   allowed=f"in [0, depth] = [0, {depth:g}]")
    if np.any(z < 0.0) or np.any(z > depth):
        raise ValueError(f"z must lie in [0, depth] = [0, {depth:g}]; got "
                         f"values in [{z.min():g}, {z.max():g}]")
    return z


def _scalar(name, value, *, low, high, low_open=False, allowed):
    """:func:`real_scalar` with a fast path for a plain float in range (NaN
    and inf fail the comparisons and take the checked path)."""
    if type(value) is float and (low < value if low_open else
                                 low <= value) and value <= high:
        return value
    return real_scalar(name, value, low=low, high=high, low_open=low_open,
                       allowed=allowed)


def _stress(star, P):
    """:func:`dfcn.star.stress` of a ``(6, nz)`` float array (no checks)."""
    out = star.stress_weights @ P
    return Stress(out[0], out[1], out[2])


class _StressOf:
    """``_stress(star, P)``, computed once, for the deferred stress fields."""

    __slots__ = ("star", "P", "value")

    def __init__(self, star, P):
        self.star, self.P, self.value = star, P, None

    def __call__(self, i):
        if self.value is None:
            self.value = _stress(self.star, self.P)
        return self.value[i]


def _stress_fields(star, P):
    """``sigma_zz``, ``sigma_xx``, ``sigma_xz`` of ``P``, deferred."""
    of = _StressOf(star, P)
    return {"sigma_zz": _Deferred(of, 0), "sigma_xx": _Deferred(of, 1),
            "sigma_xz": _Deferred(of, 2)}


def _face(star, name, value, face):
    """Entering densities of one face as ``{direction: float}``."""
    entering = star.entering(face)
    if type(value) is float and 0.0 <= value <= _MAX_DENSITY:
        return dict.fromkeys(entering, value)       # fast path (NaN fails)
    allowed = "finite, >= 0 and <= 1e100"
    if isinstance(value, Mapping):
        out = {}
        for key, v in value.items():
            if isinstance(key, (bool, np.bool_)) or not isinstance(
                    key, (Integral, np.integer)):
                raise ValueError(f"{name}: direction keys must be integers "
                                 f"in {entering}; got {key!r}")
            n = int(key)
            if n not in entering:
                raise ValueError(
                    f"{name}: direction {n} does not enter the slab at the "
                    f"{face} of the {star.name} star (entering directions: "
                    f"{entering})")
            if n in out:
                raise ValueError(f"{name}: direction {n} given twice")
            out[n] = _scalar(f"{name}[{n}]", v, low=0.0,
                             high=_MAX_DENSITY, allowed=allowed)
        missing = [n for n in entering if n not in out]
        if missing:
            raise ValueError(f"{name} must give the density of every entering "
                             f"direction {entering}; missing {missing}")
        return {n: out[n] for n in entering}
    v = _scalar(name, value, low=0.0, high=_MAX_DENSITY,
                allowed=allowed + " (or a mapping {direction: density})")
    return {n: v for n in entering}


# ---------------------------------------------------------------------------
# Public entry point
# ---------------------------------------------------------------------------

def slab(star, top, bottom, depth, z=None, *, tol=1e-10, fusion=True,
         method="auto"):
    """Profile of the horizontally uniform slab ``0 <= z <= depth``.

    Parameters
    ----------
    star : Star or str or float
        The star (``"horizontal"``, ``"vertical"`` or an angle).
    top, bottom : float or mapping
        Densities of the chains entering at ``z = 0`` (directions
        ``star.top``) and at ``z = depth`` (``star.bottom``): one number for
        all entering directions of the face, or ``{direction: density}``
        naming each entering direction exactly once (a missing one is an
        error).  Finite, ``>= 0``, ``<= 1e100``.
    depth : float
        ``d`` in ``(0, 1e15]``.
    z : array_like, optional
        Evaluation depths in ``[0, depth]``.  Default: 201 uniform points
        merged with points clustered (sinh / geometric spacing on the
        profile's own length ``1/(2 k gamma)``, or its power-law scale in the
        tan branch) at the boundary layers and the transition ``z = C``; for
        the numerical solution the adaptive collocation mesh, which is
        clustered where the profile varies.
    tol : float, keyword-only
        Residual tolerance of the numerical solution (``[1e-11, 1e-3]``;
        below ~1e-11 collocation in double precision runs out of nodes);
        its true error is typically 10-100 times smaller, and
        ``error_estimate`` reports it.  The closed forms are exact to
        rounding and ignore it.
    fusion : bool, keyword-only
        ``False`` drops the fusion terms (the linear theory of Sec. 3): its
        solution is returned faithfully, negative densities included, with
        ``physical=False`` and a message.
    method : {"auto", "closed", "bvp"}, keyword-only
        ``"auto"`` uses the closed form whenever it applies (horizontal
        star, ``P0 = P1`` at the top, ``P3 = P4`` at the bottom), ``"bvp"``
        forces the numerical solution.

    Returns
    -------
    SlabProfile

    Notes
    -----
    Closed form: Eq. hp13 and Eq. solns (see the module docstring for the
    branches and how they are evaluated without overflow or cancellation).
    ``P2 = P5 = (G + P1 P3)/(1 + G)`` (Eq. hp2), stresses Eq. hhsigma.

    Examples
    --------
    >>> prof = slab("horizontal", 3.0, 3.0, 10.0)
    >>> prof.kind, prof.branch, round(prof.G, 6)
    ('I', 'tanh', 3.33335)
    """
    star = as_star(star)
    top = _face(star, "top", top, "top")
    bottom = _face(star, "bottom", bottom, "bottom")
    d = _scalar("depth", depth, low=0.0, high=1e15, low_open=True,
                allowed="in (0, 1e15]")
    tol = _scalar("tol", tol, low=1e-11, high=1e-3,
                  allowed="in [1e-11, 1e-3]")
    if not isinstance(fusion, (bool, np.bool_)):
        raise ValueError(f"fusion must be True or False; got {fusion!r}")
    fusion = bool(fusion)
    if method not in ("auto", "closed", "bvp"):
        raise ValueError("method must be 'auto', 'closed' or 'bvp'; got "
                         f"{method!r}")
    zz = None if z is None else _check_z(z, d)
    symmetric = (star.is_horizontal and top[0] == top[1]
                 and bottom[3] == bottom[4])
    if method == "closed" and not symmetric:
        raise ValueError("method='closed' needs the horizontal star with "
                         "P0 = P1 at the top and P3 = P4 at the bottom")
    base = dict(star=star, depth=d, top=top, bottom=bottom, fusion=fusion,
                tol=tol)
    if symmetric and method != "bvp":
        a, b = top[1], bottom[3]
        if fusion:
            sol = _closed_form(a, b, d)
            return _finish(base, zz, sol.grid() if zz is None else zz,
                           sol.evaluate, G=sol.G, C=sol.C, kind=sol.kind,
                           branch=sol.branch, method="closed form",
                           estimate=sol.estimate, converged=True,
                           message=sol.message)
        lin = _linear_closed(a, b, d)
        return _finish(base, zz, np.linspace(0.0, d, 201), lin.evaluate,
                       G=lin.G, C=None, kind=None, branch="linear",
                       method="linear closed form",
                       error_estimate=8 * _EPS, converged=True,
                       message=lin.message)
    return _bvp(base, zz)


def _finish(base, zz, grid, evaluate, *, message, estimate=None, **fields):
    z = grid if zz is None else zz
    P = evaluate(z)
    P.flags.writeable = False           # the deferred fields read it later
    # NaN propagates through min and max, so one pair checks finiteness.
    lo, hi = float(P.min()), float(P.max())
    if not (math.isfinite(lo) and math.isfinite(hi)):  # pragma: no cover
        raise RuntimeError("slab produced non-finite densities; please report")
    # Non-negative to within the solution's own accuracy: a density that
    # should be exactly 0 (an entering one, say) may come out -1e-20.  The
    # error estimate of these very P(z) (closed form) is computed on first
    # access, here only if some density is negative.
    physical = lo >= 0.0
    if estimate is not None:
        fields["error_estimate"] = estimate(z, P) if not physical else \
            _Deferred(estimate, z, P)
    if not physical:
        err = fields["error_estimate"]
        slack = (min(err, 1e-6) if math.isfinite(err) else 0.0) + 64 * _EPS
        physical = lo >= -slack * max(hi, -lo)
        if not physical and not message:
            message = "negative densities: unphysical solution"
    fields.update(base)
    fields.update(_stress_fields(base["star"], P), z=z, P=P,
                  physical=physical, message=message, _evaluate=evaluate,
                  _estimate=estimate)
    return SlabProfile._from_fields(fields)


# ---------------------------------------------------------------------------
# Linear theory, horizontal symmetric (Sec. 3)
# ---------------------------------------------------------------------------

# ---------------------------------------------------------------------------
# Numerical two-point boundary value problem
# ---------------------------------------------------------------------------

def _z_mirror(star):
    """Index map of the reflection ``z -> d - z`` (``theta -> pi - theta``)."""
    if star.is_horizontal:
        return tuple((4 - n) % 6 for n in range(6))
    if star.is_vertical:
        return tuple((3 - n) % 6 for n in range(6))
    return None


class _System:
    """``vz_n dP_n/dz = R_n(P)`` reduced to independent non-lateral densities.

    ``P = E y``: with ``x_mirror`` the unknowns ``y`` are one representative
    of each orbit of the reflection ``x -> -x`` (symmetric data give a
    symmetric solution; solving the reduced system also removes the
    marginal tilt mode of the fixed set, along which Newton's method can
    otherwise drift into sheared states).  Lateral (``vz = 0``) densities
    are eliminated from ``R_l = 0``, which is linear in ``P_l``.
    """

    def __init__(self, star, fusion, x_mirror=False):
        self.star = star
        self.fusion = fusion
        active = [int(n) for n in np.flatnonzero(star.vz != 0.0)]
        rep = {n: n for n in range(6)}
        if x_mirror:
            rep = {n: min(n, star.mirror[n]) for n in range(6)}
        self.reps = np.array(sorted({rep[n] for n in active}))
        pos = {n: i for i, n in enumerate(self.reps)}
        self.pos = {n: pos[rep[n]] for n in active}
        self.E = np.zeros((6, self.reps.size))
        for n in active:
            self.E[n, self.pos[n]] = 1.0
        self.lateral = np.array(star.lateral, dtype=int)
        self.inv_vz = 1.0 / star.vz[self.reps]

    def full(self, y):
        """All six densities; lateral ones from ``R_l = 0`` (linear in P_l)."""
        P = np.tensordot(self.E, y, axes=(1, 0))
        for l in self.lateral:
            up, dn = P[(l + 1) % 6], P[(l - 1) % 6]
            num = up + dn
            den = 1.0
            if self.fusion:
                num = num + up * dn
                den = 1.0 + P[(l + 2) % 6] + P[(l - 2) % 6]
            P[l] = num / den
        return P

    def rhs(self, z, y):
        R = boltzmann(self.full(y), fusion=self.fusion)
        return R[self.reps] * self.inv_vz[:, None]

    def jac(self, z, y):
        P = self.full(y)
        J = boltzmann_jacobian(P, fusion=self.fusion)     # (6, 6, n)
        l = self.lateral
        if l.size:
            # dP_l/dP_m = -J_lm / J_ll for the non-lateral m.
            others = np.setdiff1d(np.arange(6), l)
            dPl = -J[l][:, others] / J[l, l][:, None, :]
            J = J.copy()
            J[:, others] += np.einsum("iln,ljn->ijn", J[:, l], dPl)
            J[:, l] = 0.0
        Jr = np.einsum("imn,mj->ijn", J[self.reps], self.E)
        return Jr * self.inv_vz[:, None, None]


class _Collocated:
    """``P(z)`` of a collocation solution: ``system.full`` of the spline
    ``sol`` (``None``: the exact zero solution), on the half slab
    ``z <= half`` mirrored by ``perm`` (``z -> d - z``) below it when the
    data are z-symmetric (``half`` not ``None``).  A module-level class, so
    that the profile pickles (a closure would not)."""

    __slots__ = ("system", "sol", "depth", "half", "perm")

    def __init__(self, system, sol, depth, half, perm):
        self.system, self.sol, self.depth = system, sol, depth
        self.half = half
        self.perm = None if perm is None else np.array(perm)

    def _full(self, z):
        if self.sol is None:
            return np.zeros((6,) + z.shape)
        return self.system.full(self.sol(z))

    def __call__(self, z):
        z = np.asarray(z, dtype=float)
        with np.errstate(all="ignore"):
            if self.half is None:
                return self._full(z)
            lower = z > self.half
            P = self._full(np.where(lower, self.depth - z, z))
        return np.where(lower, P[self.perm], P)


def _bvp(base, zz):
    star, d, tol = base["star"], base["depth"], base["tol"]
    top, bottom = base["top"], base["bottom"]
    xsym = star.symmetric and all(
        top[n] == top[star.mirror[n]] for n in star.top) and all(
        bottom[n] == bottom[star.mirror[n]] for n in star.bottom)
    zm = _z_mirror(star)
    zsym = zm is not None and all(top[n] == bottom[zm[n]] for n in star.top)
    sysm = _System(star, base["fusion"], x_mirror=xsym)
    nr = sysm.reps.size
    # Boundary conditions: entering densities at the top; at the bottom, or
    # (z-symmetric data) P_n = P_zm(n) at the mid-plane of the half slab.
    tops = sorted({sysm.pos[n]: n for n in star.top}.items())
    bots = sorted({sysm.pos[n]: n for n in star.bottom}.items())
    itop = np.array([i for i, _ in tops])
    vtop = np.array([top[n] for _, n in tops])
    target = {"top": vtop, "bot": None}
    Ja = np.zeros((nr, nr))
    Jb = np.zeros((nr, nr))
    Ja[np.arange(itop.size), itop] = 1.0
    if zsym:
        imid = np.array([sysm.pos[zm[n]] for _, n in tops])
        Jb[itop.size + np.arange(itop.size), itop] = 1.0
        Jb[itop.size + np.arange(itop.size), imid] = -1.0
        length = 0.5 * d

        def bc(ya, yb):
            return np.concatenate([ya[itop] - target["top"],
                                   yb[itop] - yb[imid]])
    else:
        ibot = np.array([i for i, _ in bots])
        vbot = np.array([bottom[n] for _, n in bots])
        Jb[itop.size + np.arange(ibot.size), ibot] = 1.0
        length = d

        def bc(ya, yb):
            return np.concatenate([ya[itop] - target["top"],
                                   yb[ibot] - target["bot"]])

    def bc_jac(ya, yb):
        return Ja, Jb

    def solve(x, y, t):
        with np.errstate(all="ignore"):
            return solve_bvp(sysm.rhs, bc, x, y, fun_jac=sysm.jac,
                             bc_jac=bc_jac, tol=t, max_nodes=50000)

    # Homotopy in the boundary data from the isotropic fixed point P = 1
    # (an exact solution at every depth) to the requested data: entering
    # densities v(lam) = 1 + lam (v - 1) for v < 1 and v**lam for v > 1.
    # The step in lam grows after a success and shrinks after a failure;
    # the last solution is the next initial guess.  This follows the
    # positive branch (a continuation in depth from small data can land on
    # the linear theory's negative one).
    def homotopy(lam):
        def at(v):
            return np.where(v > 1.0, v ** lam, 1.0 + lam * (v - 1.0))
        return at(vtop), None if zsym else at(vbot)

    def solve_at(lam, x, y, t):
        target["top"], target["bot"] = homotopy(lam)
        return solve(x, y, t)

    loose = max(30.0 * tol, 1e-6)
    vmax = max(np.max(vtop), 0.0 if zsym else np.max(vbot))
    x = np.linspace(0.0, length, max(21, min(2001, int(4 * length) + 1)))
    res = solve_at(0.0, x, np.ones((nr, x.size)), loose)
    lam, step = 0.0, 0.25
    while res.status == 0 and lam < 1.0:
        nxt = min(1.0, lam + step)
        trial = solve_at(nxt, res.x, res.y, loose)
        if trial.status == 0:
            res, lam, step = trial, nxt, min(2.0 * step, 1.0)
        elif step > 1e-3:
            step *= 0.25
        else:
            res = trial
    target["top"], target["bot"] = homotopy(1.0)
    # Final solves at 30 tol and at tol: their difference estimates the
    # error of the first, hence (over-)estimates that of the returned one.
    coarse = res
    if res.status == 0 and 30.0 * tol < loose:
        coarse = solve(res.x, res.y, 30.0 * tol)
    if coarse.status == 0:
        res = solve(coarse.x, coarse.y, tol)
    converged = coarse.status == 0 and res.status == 0
    with np.errstate(all="ignore"):
        converged = converged and bool(np.all(np.isfinite(res.y)))
    if not converged and res.status == 0:
        res = coarse
    zero = False
    if converged:
        ymax = float(np.max(np.abs(res.y)))
        zero = ymax < 1e-12 and vmax == 0.0
        # Componentwise relative difference, floored at 1e-12 of the
        # largest density (so densities down to that are relative).
        err = 0.0 if zero else float(np.max(
            np.abs(coarse.sol(res.x) - res.y)
            / np.maximum(np.abs(res.y), 1e-12 * ymax)))
        message = ""
    else:
        err = math.inf
        message = f"collocation did not converge: {res.message}"

    if zero:
        message = "no chains enter: P = 0"
    half, perm = (length, zm) if zsym else (None, None)
    evaluate = _Collocated(sysm, None if zero else res.sol, d, half, perm)
    mesh = np.concatenate([res.x, d - res.x]) if zsym else res.x
    # Default grid: the adaptive mesh (clustered where the profile varies),
    # thinned to at most ~2000 nodes, plus 201 uniform points.
    mesh = mesh[::max(1, mesh.size // 2000)]
    grid = np.unique(np.concatenate([mesh, [d], np.linspace(0.0, d, 201)]))
    prof = _finish(base, zz, grid, evaluate, G=None, C=None, kind=None,
                   branch=None, method="collocation", error_estimate=err,
                   converged=converged, message=message)
    if not base["fusion"] and not prof.physical:
        note = "linear theory (fusion=False): negative densities, unphysical"
        prof = replace(prof, message=f"{note}; {message}" if message else note)
    return prof
