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
from .star import (Star, Stress, as_star, boltzmann,
                   boltzmann_jacobian)

__all__ = ["SlabProfile", "slab"]

_SQRT3 = math.sqrt(3.0)
_K2 = 4.0 / (3.0 * _SQRT3)          # k at G = 2
_EPS = np.finfo(float).eps
_TINY = np.finfo(float).tiny        # below it (subnormal) digits are lost
_MAX_DENSITY = 1e100
_LINEAR_THRESHOLD = _SQRT3 / 2.0
_BRENT = dict(xtol=1e-15, rtol=4 * _EPS, maxiter=500)     # log variables
_BRENT_ANGLE = dict(xtol=1e-300, rtol=4 * _EPS, maxiter=500)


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

@dataclass(frozen=True)
class _Linear:
    a: float
    b: float
    d: float
    G: float
    message: str

    def evaluate(self, z):
        c = 2.0 * self.G / _SQRT3
        P13 = np.empty((2,) + np.shape(z))
        np.multiply(c, z, out=P13[0])
        P13[0] += self.a
        np.multiply(c, self.d - z, out=P13[1])
        P13[1] += self.b
        return _assemble(P13, P13[0] + P13[1])


def _resonance_gap(d):
    """``1 - 2 d / sqrt 3`` to full relative accuracy, also at the
    resonance ``d ~ sqrt(3)/2``: ``sqrt 3 - 2 d`` is the exact difference
    ``fl(sqrt 3) - 2 d`` (Sterbenz) plus ``sqrt 3 - fl(sqrt 3)``."""
    sq, err = _two_product(_SQRT3, _SQRT3)
    rest = (3.0 - sq - err) / (2.0 * _SQRT3)     # sqrt 3 - fl(sqrt 3)
    return ((_SQRT3 - 2.0 * d) + rest) / _SQRT3


def _linear_closed(a, b, d):
    """``dP1/dz = 2G/sqrt 3 = -dP3/dz``, ``P2 = P1 + P3 = G`` (no fusion)."""
    den = _resonance_gap(d)
    if abs(den) <= 4 * _EPS:
        raise ValueError("depth must differ from sqrt(3)/2 in the linear "
                         "theory (fusion=False): at d = sqrt(3)/2 its slab "
                         "problem has no solution (resonance); got a depth "
                         "within rounding of it")
    G = (a + b) / den
    msg = ""
    if d > _LINEAR_THRESHOLD and a + b > 0:
        msg = ("linear theory (fusion=False): for d > sqrt(3)/2 it gives "
               f"G = {G:.6g} < 0 and negative outgoing densities "
               f"P3(0) = {G - a:.6g}, P1(d) = {G - b:.6g}: unphysical")
    return _Linear(a, b, d, G, msg)


def _assemble(P13, P2):
    """The six densities from the rows ``(P1, P3)`` and ``P2``:
    ``P0 = P1``, ``P4 = P3``, ``P5 = P2``."""
    n = P13.shape[1]
    P = np.empty((6, n))
    V = P.reshape(2, 3, n)          # (P0, P1, P2), (P3, P4, P5): views
    V[:, :2] = P13[:, None]
    V[:, 2] = P2
    return P


# ---------------------------------------------------------------------------
# Closed form, horizontal symmetric (Eq. solns)
# ---------------------------------------------------------------------------

_SPLIT = 134217729.0                # 2**27 + 1 (Veltkamp splitting)


def _two_product(x, y):
    """``x y = p + e`` exactly (Dekker), elementwise, for ``|x|, |y| <=
    1e100`` (the splitting cannot overflow); also used by the response's
    exact chirp phases."""
    p = x * y
    c = _SPLIT * x
    xh = c - (c - x)
    xl = x - xh
    c = _SPLIT * y
    yh = c - (c - y)
    yl = y - yh
    return p, ((xh * yh - p) + xh * yl + xl * yh) + xl * yl


def _product_minus_one(x, y):
    """``x y - 1`` rounded once (``math.fsum`` of the exact pieces).

    Where ``e`` underflows, ``x y < 1e-290`` and there is nothing to cancel.
    """
    p, e = _two_product(x, y)
    return math.fsum((p, -1.0, e))


class _Data(NamedTuple):
    """Boundary data ordered so that ``M = P1(0) >= m = P3(d)``."""

    a: float                # original P1(0)
    b: float                # original P3(d)
    d: float
    M: float
    m: float
    swapped: bool
    Mm1: float              # M - 1
    one_m: float            # 1 - m
    Bm1: float              # M m - 1
    tmab: float             # 2 - M - m
    Mmm: float              # M - m

    @classmethod
    def of(cls, a, b, d):
        M, m = (a, b) if a >= b else (b, a)
        # A single IEEE subtraction is rounded once already; the sums of
        # three terms go through math.fsum (correctly rounded).
        return cls(a=a, b=b, d=d, M=M, m=m, swapped=a < b,
                   Mm1=M - 1.0, one_m=1.0 - m,
                   Bm1=_product_minus_one(M, m),
                   tmab=math.fsum((2.0, -M, -m)), Mmm=M - m)


def _k(G):
    return 2.0 * G / ((1.0 + G) * _SQRT3)


# --- G >= 2: the real roots s, 1/s -----------------------------------------

class _Real(NamedTuple):
    """Accurate pieces at a trial ``s`` (G >= 2).

    The ``*_pieces`` functions return them as a plain tuple in this order
    (the root finders' inner loop); the solution's are a ``_Real``.
    """

    s: float
    sm1: float          # s - 1
    Ms1: float          # M s - 1  (> 0)
    ms1: float          # m s - 1  (sign of B - 1)
    log_sM: float       # ln|s - M|
    s_m: float          # s - m  (> 0)
    log_s_m: float      # ln(s - m)

    @property
    def G(self):
        return self.s + 1.0 / self.s

    @property
    def twogam(self):
        return _twogam(self.s, self.sm1)

    @property
    def log_ratio(self):
        """``ln[(M - 1/s)(m - 1/s) / ((M - s)(m - s))]``."""
        return _log_ratio(self.s, self.Ms1, self.ms1, self.log_sM,
                          self.log_s_m)


def _twogam(s, sm1):
    """``2 gamma = s - 1/s``."""
    return sm1 * (s + 1.0) / s


def _log_ratio(s, Ms1, ms1, log_sM, log_s_m):
    return (math.log(Ms1) + math.log(abs(ms1))
            - 2.0 * math.log(s) - log_sM - log_s_m)


def _tanh_pieces(D, eta):
    """tanh branch, ``s = M + exp(eta)``."""
    delta = math.exp(eta) if eta < 709.0 else math.inf
    if not math.isfinite(delta):
        raise OverflowError
    s = D.M + delta
    sm1 = D.Mm1 + delta
    if D.Mmm > 0.0:
        x = math.log(D.Mmm)
        log_s_m = max(x, eta) + math.log1p(math.exp(-abs(x - eta)))
    else:
        log_s_m = eta
    return (s, sm1, D.M * sm1 + D.Mm1, D.Bm1 + D.m * delta, eta,
            D.Mmm + delta, log_s_m)


def _coth_eta_pieces(D, eta):
    """coth branch near ``s = M``: ``s = M - exp(eta)``."""
    e = math.exp(eta)
    s = D.M - e
    sm1 = D.Mm1 - e
    s_m = D.Mmm - e
    return (s, sm1, D.M * sm1 + D.Mm1, D.Bm1 - D.m * e, eta, s_m,
            math.log(s_m))


def _coth_sigma_pieces(D, psi):
    """coth branch near ``s = 1``: ``s = 1 + exp(psi)``."""
    sig = math.exp(psi)
    s = 1.0 + sig
    Ms = D.Mm1 - sig
    s_m = sig + D.one_m
    return (s, sig, D.M * sig + D.Mm1, -(D.one_m - D.m * sig), math.log(Ms),
            s_m, math.log(s_m))


def _F_log(D, p):
    """``ln ratio - 2 k gamma d`` (decreasing in s); ``p`` as ``_Real``."""
    s, sm1, Ms1, ms1, log_sM, _, log_s_m = p
    return (_log_ratio(s, Ms1, ms1, log_sM, log_s_m)
            - _k(s + 1.0 / s) * _twogam(s, sm1) * D.d)


def _F_atanh(D, p):
    """``(ln ratio)/(2 gamma) - k d``, accurate as ``gamma -> 0``.

    ``ln ratio = log1p(2 gamma Y / (X - gamma Y))`` with ``Y = G - a - b``
    and ``X - gamma Y = (s - m)(M - s)``.
    """
    s, sm1, _, _, log_sM, s_m, _ = p
    twogam = _twogam(s, sm1)
    Y = sm1 * sm1 / s + D.tmab                 # (G - 2) + (2 - a - b)
    Pm = s_m * math.exp(log_sM)                # (s - m)(M - s)
    x = twogam * Y / Pm
    if twogam == 0.0:
        return Y / Pm - _k(s + 1.0 / s) * D.d
    return math.log1p(x) / twogam - _k(s + 1.0 / s) * D.d


def _brent(f, xa, xb, *, xtol, rtol, maxiter):
    """Root of ``f`` in ``[xa, xb]`` (``f(xa) f(xb) <= 0``) by Brent's method.

    The iterates and the termination test (``|step| < (xtol + rtol |x|)/2``)
    of :func:`scipy.optimize.brentq` (its C loop, statement for statement),
    in plain floats: without its per-evaluation wrapper and call overhead,
    which cost more than the few evaluations of these ``F``.
    """
    xpre, xcur = xa, xb
    fpre, fcur = float(f(xpre)), float(f(xcur))
    if fpre == 0.0:
        return xpre
    if fcur == 0.0:
        return xcur
    # Signs by comparison, as the C loop's signbit: the product of two tiny
    # values underflows to -0.0 or 0.0 (then the bracket would be lost).
    if (fpre < 0.0) == (fcur < 0.0):  # pragma: no cover - brackets checked
        raise ValueError("f(a) and f(b) must have different signs")
    xblk = fblk = spre = scur = 0.0
    for _ in range(maxiter):
        if (fpre < 0.0) != (fcur < 0.0):
            xblk, fblk = xpre, fpre
            spre = scur = xcur - xpre
        if abs(fblk) < abs(fcur):
            xpre, xcur, xblk = xcur, xblk, xcur
            fpre, fcur, fblk = fcur, fblk, fcur
        delta = (xtol + rtol * abs(xcur)) / 2.0
        sbis = (xblk - xcur) / 2.0
        if fcur == 0.0 or abs(sbis) < delta:
            return xcur
        if abs(spre) > delta and abs(fcur) < abs(fpre):
            # (A zero or non-finite denominator, where C's IEEE arithmetic
            # makes stry inf or NaN and so bisects, bisects here too.)
            stry = math.inf
            if xpre == xblk:                                # interpolate
                den = fcur - fpre
                if den != 0.0:
                    stry = -fcur * (xcur - xpre) / den
            else:                                           # extrapolate
                dpre = (fpre - fcur) / (xpre - xcur)
                dblk = (fblk - fcur) / (xblk - xcur)
                den = dblk * dpre * (fblk - fpre)
                if den != 0.0 and math.isfinite(den):
                    stry = -fcur * (fblk * dblk - fpre * dpre) / den
            if not math.isfinite(stry):
                stry = math.inf
            if 2.0 * abs(stry) < min(abs(spre), 3.0 * abs(sbis) - delta):
                spre, scur = scur, stry                     # short step
            else:
                spre = scur = sbis                          # bisect
        else:
            spre = scur = sbis                              # bisect
        xpre, fpre = xcur, fcur
        xcur += scur if abs(scur) > delta else (delta if sbis > 0.0
                                                else -delta)
        fcur = float(f(xcur))
    raise RuntimeError(  # pragma: no cover
        f"root finding did not converge in {maxiter} steps; please report")


class _Memo:
    """``F`` remembering its values, so that Brent does not re-evaluate the
    ends of a bracket already found."""

    __slots__ = ("f", "seen")

    def __init__(self, f):
        self.f, self.seen = f, {}

    def __call__(self, x):
        v = self.seen.get(x)
        if v is None:
            v = self.seen[x] = self.f(x)
        return v


def _secant_bracket(F, x0, x1, lo, hi, opts, tries=3):
    """Brent's root from two guesses ``x0, x1`` (in ``[lo, hi]``), or ``None``.

    Secant steps, overshooting by a quarter step, until ``F`` changes sign
    between the last two points; then Brent on that short bracket (a few
    evaluations).  ``None`` (fall back to a wide bracket) if no sign change
    appears within ``tries`` steps or a step leaves ``[lo, hi]``.
    """
    f0, f1 = F(x0), F(x1)
    for _ in range(tries):
        if f1 == 0.0:
            return x1
        if (f0 < 0.0) != (f1 < 0.0):
            if f0 == 0.0:
                return x0
            return _brent(F, min(x0, x1), max(x0, x1), **opts)
        if f1 == f0:
            return None
        x2 = x1 - 1.25 * f1 * (x1 - x0) / (f1 - f0)
        if not lo <= x2 <= hi or x2 == x1:
            return None
        x0, f0, x1, f1 = x1, f1, x2, F(x2)
    return None


def _solve_tanh(D):
    F = _Memo(lambda eta: _F_log(D, _tanh_pieces(D, eta)))
    # At s -> M: F ~ c0 - eta (or - 2 eta when a = b) - 2 k gamma d.
    p0 = _Real(*_tanh_pieces(D, -800.0))
    c = 2.0 if D.Mmm == 0.0 else 1.0
    g0 = p0.log_ratio + c * (-800.0)          # the eta-independent part
    est = (g0 - _k(p0.G) * p0.twogam * D.d) / c
    # Deep slabs: est is the root but for s - M ~ exp(-2 k gamma d); one
    # step with the slope -c (and a margin above F's rounding) brackets it.
    if est < 700.0:
        try:
            f0 = F(est)
            x1 = est + 1.25 * f0 / c + math.copysign(
                64.0 * _EPS * (1.0 + abs(est)), f0)
            eta = _secant_bracket(F, est, x1, -math.inf, 700.0, _BRENT) \
                if x1 < 700.0 else None
        except OverflowError:  # pragma: no cover - guarded by x < 700
            eta = None
        if eta is not None:
            return _Real(*_tanh_pieces(D, eta))
    lo = min(est - 10.0, math.log(D.M) - 1.0)
    while F(lo) <= 0.0:
        lo = 2.0 * lo - 10.0
    hi = max(est + 10.0, math.log(D.M) + 1.0)
    while True:
        try:
            if F(hi) < 0.0:
                break
        except OverflowError:  # pragma: no cover - cannot happen for d > 0
            raise RuntimeError("tanh bracket failed; please report") from None
        hi += 5.0
    eta = _brent(F, lo, hi, **_BRENT)
    return _Real(*_tanh_pieces(D, eta))


def _solve_coth(D):
    """Root in ``s`` in ``(1, M)``; ``F < 0`` at ``s -> 1`` (d > tau2)."""
    half = 0.5 * D.Mm1
    p_mid = _Real(*_coth_eta_pieces(D, math.log(half)))
    if _F_log(D, p_mid) <= 0.0:
        # Root in s in (s_mid, M): eta-rep, eta in (-inf, ln half].
        F = _Memo(lambda eta: _F_log(D, _coth_eta_pieces(D, eta)))
        hi = math.log(half)
        g0 = _Real(*_coth_eta_pieces(D, -800.0))
        est = g0.log_ratio - 800.0 - _k(g0.G) * g0.twogam * D.d
        lo = min(est - 10.0, hi - 1.0)
        while F(lo) <= 0.0:
            lo = 2.0 * lo - 10.0
        if F(hi) == 0.0:
            return p_mid, "coth"
        eta = _brent(F, lo, hi, **_BRENT)
        return _Real(*_coth_eta_pieces(D, eta)), "coth"
    F = _Memo(lambda psi: _F_atanh(D, _coth_sigma_pieces(D, psi)))
    hi = math.log(half)
    lo = -140.0                                   # s - 1 = 1.6e-61
    if F(lo) >= 0.0:
        return None, "rational"
    psi = _brent(F, lo, hi, **_BRENT)
    return _Real(*_coth_sigma_pieces(D, psi)), "coth"


# --- G < 2: complex roots --------------------------------------------------

class _Complex(NamedTuple):
    """Pieces at a trial ``G < 2`` (a plain tuple in the root finder)."""

    G: float
    g: float            # sqrt(1 - G^2/4)
    h: float            # 1 - G/2
    u0: float           # M - G/2
    u1: float           # G/2 - m
    Y: float            # G - M - m


def _tan_theta(D, th):
    """``G = 2 cos theta``: accurate near G = 2."""
    h = 2.0 * math.sin(0.5 * th) ** 2
    return (2.0 * math.cos(th), math.sin(th), h, D.Mm1 + h, D.one_m - h,
            D.tmab - 2.0 * h)


def _tan_phi(D, ph):
    """``G = 2 sin phi``: accurate for small G."""
    G = 2.0 * math.sin(ph)
    return (G, math.cos(ph), 1.0 - 0.5 * G, D.M - 0.5 * G, 0.5 * G - D.m,
            G - D.M - D.m)


def _F_tan(D, p):
    """``atan2(g Y, X)/g - k d`` with ``X = u0 u1 + g^2`` (increasing in G)."""
    G, g, _, u0, u1, Y = p
    X = u0 * u1 + g * g
    return math.atan2(g * Y, X) / g - _k(G) * D.d


def _solve_tan(D):
    """Root in ``G`` in ``(a + b, 2)``; ``F_tan`` increases with ``G``.

    ``None`` when there is no root (only ``a = b = 0`` at ``d <= sqrt 3/2``),
    ``"rational"`` when it lies within rounding of ``G = 2``.  If rounding
    puts the sign change at the ``G = a + b`` end (``k d`` below the
    rounding of ``Y/X``), that end is the root to working precision.
    """
    quarter = 0.25 * math.pi
    F_ph = _Memo(lambda ph: _F_tan(D, _tan_phi(D, ph)))
    F_th = _Memo(lambda th: _F_tan(D, _tan_theta(D, th)))
    ph_lo = math.asin(min(1.0, 0.5 * (D.M + D.m)))   # G = a + b
    if ph_lo < quarter and F_ph(quarter) >= 0.0:
        # phi-rep, G = 2 sin(phi) <= sqrt 2.
        # From G = a + b itself (G ~ (a + b)/(1 - 2 d/sqrt 3) for tiny
        # data, so no fixed floor such as 1e-200 may cut it off), with an
        # absolute tolerance far below it.
        lo = ph_lo if ph_lo > 0.0 else (1e-200 if D.M == 0.0 else 5e-324)
        den = _resonance_gap(D.d)
        if D.M > 0.0 and den > 0.0 and (D.M + D.m) / den < 1e-150:
            # Tiny data: the fusion terms are ~G^2, and the linear theory's
            # G = (a + b)/(1 - 2 d/sqrt 3) is exact to a relative ~1e-150
            # (also for subnormal data, where Brent cannot converge).
            return _Complex(*_tan_phi(D, 0.5 * ((D.M + D.m) / den)))
        if F_ph(lo) >= 0.0:
            return None if D.M == 0.0 else _Complex(*_tan_phi(D, lo))
        opts = dict(_BRENT_ANGLE, xtol=min(1e-300, max(lo * _EPS, 5e-324)))
        return _Complex(*_tan_phi(D, _brent(F_ph, lo, quarter, **opts)))
    # theta-rep, G = 2 cos(theta) >= sqrt 2; G = a + b at
    # 1 - G/2 = 2 sin^2(theta/2) = (2 - a - b)/2, exactly rounded.
    th_hi = quarter if ph_lo < quarter else 2.0 * math.asin(
        math.sqrt(0.25 * D.tmab))
    th_lo = 1e-60
    if D.Mm1 < 0.0:
        # Type III: theta ~ pi / (k2 d + 1/(1 - M) + 1/(1 - m)) for deep
        # slabs; three Newton steps on k2 d t + atan(t/(1 - M))
        # + atan(t/(1 - m)) = pi (the G -> 2 limit of F) refine it to
        # O(theta^2), and a secant bracket of F itself finishes.
        u, v, kd = -D.Mm1, D.one_m, _K2 * D.d
        t = math.pi / (kd + 1.0 / u + 1.0 / v)
        for _ in range(3):
            t -= (kd * t + math.atan(t / u) + math.atan(t / v) - math.pi) / (
                kd + u / (u * u + t * t) + v / (v * v + t * t))
        if th_lo < t < th_hi:
            th = _secant_bracket(F_th, t, t * (1.0 + t * t), th_lo, th_hi,
                                 _BRENT_ANGLE)
            if th is not None:
                return _Complex(*_tan_theta(D, th))
    if F_th(th_lo) <= 0.0:
        return "rational"
    if F_th(th_hi) >= 0.0:
        return _Complex(*_tan_theta(D, th_hi))
    return _Complex(*_tan_theta(D, _brent(F_th, th_lo, th_hi,
                                          **_BRENT_ANGLE)))


# --- the assembled closed form ----------------------------------------------

@dataclass(frozen=True)
class _Closed:
    D: _Data
    kind: str
    branch: str
    G: float
    C: Optional[float]
    params: Any
    message: str = ""

    @property
    def error_estimate(self):
        """Rounding error times the phase condition number (tested)."""
        return float(32.0 * _EPS * (1.0 + self._phase))

    @property
    def _phase(self):
        p = self.params
        if self.branch in ("tanh", "coth"):
            return _k(self.G) * p.twogam * self.D.d
        if self.branch == "tan":
            return _k(self.G) * p.g * self.D.d
        if self.branch == "rational":
            return _K2 * self.D.d * (abs(self.D.Mm1) + abs(self.D.one_m))
        return 0.0

    def estimate(self, z, P):
        """``error_estimate`` of the densities ``P`` returned at ``z``.

        The a priori bound :attr:`error_estimate`, raised to the a posteriori
        defect of the exact flow map between neighbouring depths (see
        :meth:`_flow_defect`), which bounds the true error from below
        (times 4: in tests with deliberately mis-evaluated profiles the
        defect was 1/2 to 1 of the true error).
        """
        prior = self.error_estimate
        return max(prior, 4.0 * self._flow_defect(z, P, floor=0.25 * prior))

    def _flow_defect(self, z, P, *, floor=0.0):
        """Largest relative inconsistency of ``P`` with the exact flow map.

        Eq. hp13, ``dP/dz = k (P^2 - G P + 1)`` for ``P = P1`` (and for
        ``P3`` in ``-z``), has the Mobius flow map
        ``Phi(P) = [P + S (1 - G P/2)] / [1 - (P - G/2) S]`` over a step
        ``D``, ``S = tan(k g D)/g`` (``g^2 = 1 - G^2/4``; ``tanh``,
        ``g = i gamma``, for ``G > 2``; ``S = k D`` at ``G = 2``).  For
        neighbours ``z1 < z2`` with relative errors ``e1, e2``,
        ``P(z2) - Phi(P(z1)) = P(z2) e2 - Phi' P(z1) e1``: the defect beyond
        ``Phi``'s own rounding, divided by ``P(z2) + |Phi'| P(z1)``, is a
        lower bound of ``max |e|`` that does not depend on how ``P`` was
        evaluated (it would have caught an argument rounded like
        ``d - (d - z)``).  ``P3`` is checked backwards the same way.  When
        even the unrefined ``|P(z2) - Phi| / (...)`` is ``<= floor`` it is
        returned as it is (an upper bound of the defect; the usual case).
        """
        if self.branch not in ("tanh", "coth", "tan", "rational") or \
                z.size < 2:
            return 0.0
        G, k = self.G, _k(self.G)
        P1, P3 = P[1], P[3]
        step = z[1:] - z[:-1]
        if (step < 0.0).any():
            order = np.argsort(z, kind="stable")
            z, P1, P3 = z[order], P1[order], P3[order]
            step = z[1:] - z[:-1]
        # P1 forwards and P3 backwards over the same steps, in one pass
        # (rows of P0, Pn; the step functions broadcast).
        P0 = np.concatenate((P1[:-1], P3[1:])).reshape(2, -1)
        Pn = np.concatenate((P1[1:], P3[:-1])).reshape(2, -1)
        hG = 0.5 * G
        with np.errstate(all="ignore"):
            if self.branch == "tan":
                g = self.params.g
                x = (k * g) * step
                T = np.tan(x)
                S = T * (1.0 / g)
                cS2 = T * T                         # c S^2, c = g^2
            else:
                if self.branch == "rational":
                    S, cS2 = k * step, 0.0
                else:
                    gam = 0.5 * self.params.twogam
                    T = np.tanh((k * gam) * step)
                    S = T * (1.0 / gam)
                    cS2 = -(T * T)
            hGP = hG * P0
            num = P0 + S * (1.0 - hGP)
            den = 1.0 - (P0 - hG) * S
            phi = num / den
            den2 = den * den
            scale = np.abs(Pn) + np.abs(1.0 + cS2) / den2 * P0
            miss = np.abs(Pn - phi)
            raw = miss / scale
            worst = _finite_max(raw)
            if worst <= floor:          # bounds the defect: nothing to refine
                return worst
            aden = np.abs(den)
            if self.branch == "tan":
                aT = np.abs(T)
                # 1 + condition number of tan, x (1 + T^2)/|T|.
                xcond = 8.0 * _EPS * (1.0 + x * (aT + 1.0 / aT))
            else:
                xcond = 16.0 * _EPS
            aS = np.abs(S)
            # Phi's own rounding: of num and den (terms of both signs), of
            # the quotient, and of S (dPhi/dS = (P0^2 - G P0 + 1)/den^2).
            rnd = (8.0 * _EPS) * (
                (P0 + aS * (1.0 + hGP)) + np.abs(phi) * (1.0 + aS * (P0 + hG))
            ) / aden + np.abs((P0 * (P0 - G) + 1.0) * S) / den2 * xcond \
                + 16.0 * _TINY
            defect = (miss - rnd) / scale
            worst = _finite_max(defect)
        return worst

    def grid(self):
        d = self.D.d
        pts = [np.linspace(0.0, d, 201)]
        if self.branch in ("tanh", "coth"):
            L = 1.0 / (_k(self.G) * self.params.twogam)
            off = L * np.sinh(np.linspace(0.0, math.asinh(60.0), 80))
            pts += [off, d - off]
            if self.C is not None and 0.0 < self.C < d:
                pts += [self.C + off, self.C - off]
        elif self.branch in ("tan", "rational"):
            off = d * np.geomspace(1e-6, 0.5, 80)
            pts += [off, d - off]
            if self.C is not None and 0.0 < self.C < d:
                pts += [self.C + off, self.C - off]
        z = np.concatenate(pts)
        return np.unique(np.clip(z, 0.0, d))

    def evaluate(self, z):
        """Densities ``P`` (shape ``(6, nz)``) at the depths ``z``."""
        z = np.asarray(z, dtype=float)
        if self.branch == "zero":
            return np.zeros((6,) + z.shape)
        if self.branch == "fixed":
            P13 = np.empty((2,) + z.shape)
            P13[...] = self._frame.data
        else:
            # Rows (P1, P3).  The anchored forms work in the frame where
            # P1(0) = M >= P3(d) = m, from the distances to the faces each
            # formed once from z, as (z - face) times a signed scale:
            # d - (d - z) != z would cost a density ~ z near its face the
            # relative error ulp(d)/z.
            P13 = getattr(self, "_eval_" + self.branch)(z)
            # The entering densities exactly at their faces.
            f = self._frame
            np.copyto(P13, f.data, where=(z == f.faces))
        G = self.G
        P2 = P13[0] * P13[1]
        P2 += G
        P2 /= 1.0 + G
        return _assemble(P13, P2)

    @cached_property
    def _frame(self):
        """Columns (rows: the M face, then the m face) for :meth:`evaluate`.

        ``face``: its depth; ``scale``: the phase per unit ``z - face``
        (``-2 k gamma``, ``k g``, ``k2`` times the sign of the distance,
        ``+1`` at ``z = 0``, ``-1`` at ``z = d``); ``start``: the phase at the
        face (``ln(s - c)`` of the Riccati form, the angle ``theta`` of the
        tan form); ``anchor``: the density entering there; ``faces``,
        ``data``: ``(0, d)`` and ``(a, b)`` of the original frame.
        """
        D, p = self.D, self.params
        face, sign = ((D.d, 0.0), (-1.0, 1.0)) if D.swapped else \
            ((0.0, D.d), (1.0, -1.0))
        start = (0.0, 0.0)
        if self.branch in ("tanh", "coth"):
            rate = -_k(self.G) * p.twogam
            start = (p.log_sM, p.log_s_m)
        elif self.branch == "tan":
            rate = _k(p.G) * p.g
            start = (math.atan2(D.M * p.g, D.M * p.h - D.Mm1),
                     math.atan2(D.m * p.g, D.one_m + D.m * p.h))
        else:
            rate = _K2
        cols = np.array([face[0], face[1], rate * sign[0], rate * sign[1],
                         start[0], start[1], D.M, D.m, 0.0, D.d, D.a, D.b])
        return _Frame(*cols.reshape(6, 2, 1))

    # Real roots: anchored Riccati solutions ------------------------------
    def _riccati(self, z, rows):
        """``P' = k (P - s)(P - 1/s)`` from the anchors ``P = c`` at the
        faces (the rows ``rows`` of :attr:`_frame`), in their contracting
        directions: ``x = 2 k gamma |z - face| >= 0``,
        ``P = (c + R/s)/(1 + R)``, ``R = (s - c) expm1(x)/(2 gamma)`` -- all
        terms positive.  ``R = exp(y) (1 - exp(-x))``,
        ``y = [ln(s - c) + x] - ln(2 gamma)`` (the bracket is one exact
        subtraction where it cancels, at the transition of a deep slab), is
        capped at ``y = 700`` (``P`` is then ``1/s`` to a relative
        ``< c s e^-700 < 1e-100``), so ``s - c`` may underflow without loss;
        and raised to ``y = -700``, which only happens for ``c ~ s`` (``y``
        is ``>= ln[(s - c)/(2 gamma)] > 0`` unless ``s - c < 2 gamma``),
        where ``R/s`` is nothing next to ``c``.
        """
        f = self._frame
        nx = np.subtract(z, f.face[rows])
        nx *= f.scale[rows]                      # -x
        p = self.params
        R = np.subtract(f.start[rows], nx)
        R -= math.log(p.twogam)
        # (Raised to -700 also because exp of an underflowing argument is
        # 10-50x slower.)
        np.maximum(R, -700.0, out=R)
        np.minimum(R, 700.0, out=R)
        np.exp(R, out=R)
        R *= np.expm1(nx, out=nx)                # -R
        P = R / p.s
        np.subtract(f.anchor[rows], P, out=P)
        np.subtract(1.0, R, out=R)
        P /= R
        return P

    def _eval_tanh(self, z):
        # P1 from the top and P3 from the bottom in one pass (rows), each
        # exact at its face.  The larger of the two from G - smaller:
        # sigma_zz exactly constant, the smaller one (down to 1/s) keeps its
        # relative accuracy.  (The form 1/s + 2 gamma/(1 + e^phi) centred
        # at C, phi = 2 k gamma (z - C), is 4 array operations cheaper but
        # loses ~eps phi near the far face of a deep slab: 2e-14 at
        # a = 2, b = 0.7, d = 1e4.)
        P = self._riccati(z, slice(None))
        big = P[0] >= P[1]
        out = np.empty_like(P)
        np.minimum(P[0], P[1], out=out[0])
        np.subtract(self.G, out[0], out=out[1])
        out = np.where(big, out[::-1], out)
        return out[::-1] if self.D.swapped else out

    def _eval_coth(self, z):
        # P3 (the smaller, contracting from the bottom) and P1 = G - P3.
        out = np.empty((2,) + z.shape)
        out[1] = self._riccati(z, 1)
        np.subtract(self.G, out[1], out=out[0])
        return out[::-1] if self.D.swapped else out

    # Complex roots: angles ------------------------------------------------
    def _eval_tan(self, z):
        """``P1 = sin(theta) / cos(theta - beta) = T/(g + T G/2)``,
        ``T = tan(theta)``, ``theta = theta1(0) + k g t`` from the M face
        up to ``theta = beta`` (``P1 = G/2``, ``sin beta = G/2``), and the
        mirror formula for the other density beyond it.  (``T`` loses
        relative accuracy near ``theta = pi/2``, where ``P1`` does not
        depend on it: its error enters ``P1`` times ``g/(g + T G/2)``.)"""
        f = self._frame
        p = self.params
        th = np.subtract(z, f.face)
        th *= f.scale
        th += f.start
        top = th[0] <= math.atan2(0.5 * p.G, p.g)
        T = np.tan(np.where(top, th[0], th[1]))
        out = np.empty_like(th)
        den = T * (0.5 * p.G)
        den += p.g
        np.divide(T, den, out=out[0])
        np.subtract(p.G, out[0], out=out[1])
        out = np.where(top, out, out[::-1])
        return out[::-1] if self.D.swapped else out

    def _eval_rational(self, z):
        # G = 2, P' = k2 (P - 1)^2: P3 from the bottom (m < 1 always here),
        # P3 = m + x q^2/(1 + q x), x = k2 u, q = 1 - m.
        f = self._frame
        q = self.D.one_m
        x = np.subtract(z, f.face[1])
        x *= f.scale[1]
        out = np.empty((2,) + z.shape)
        np.multiply(x, q, out=out[0])
        num = out[0] * q
        out[0] += 1.0
        np.divide(num, out[0], out=out[1])
        out[1] += self.D.m
        np.subtract(2.0, out[1], out=out[0])
        return out[::-1] if self.D.swapped else out


class _Frame(NamedTuple):
    """Per-face columns of :meth:`_Closed.evaluate` (shape ``(2, 1)``)."""

    face: np.ndarray
    scale: np.ndarray
    start: np.ndarray
    anchor: np.ndarray
    faces: np.ndarray
    data: np.ndarray


def _finite_max(x):
    """``max(0, largest finite element of x)`` (NaN and inf are skipped)."""
    worst = float(x.max())
    if math.isfinite(worst):    # then no element is NaN or inf
        return max(worst, 0.0)
    return float(np.max(x, where=np.isfinite(x), initial=0.0))


def _kind(D):
    if D.Bm1 >= 0.0:
        return "I"
    return "II" if D.M > 1.0 else "III"


def _closed_form(a, b, d):
    D = _Data.of(a, b, d)
    kind = _kind(D)
    if D.Bm1 == 0.0:
        return _Closed(D, kind, "fixed", G=a + b, C=None, params=None)
    if D.Bm1 > 0.0:
        p = _solve_tanh(D)
        return _real_closed(D, kind, "tanh", p)
    if D.M > 1.0:
        tau2 = 0.0 if D.tmab <= 0.0 else D.tmab / (
            _K2 * D.Mm1 * D.one_m)
        if d > tau2:
            p, branch = _solve_coth(D)
            if branch == "coth":
                return _real_closed(D, kind, "coth", p)
            return _rational(D, kind)
        if d == tau2:
            return _rational(D, kind)
    if D.M == 0.0 and d <= _LINEAR_THRESHOLD:
        return _Closed(D, kind, "zero", G=0.0, C=None, params=None,
                       message="no chains enter and d <= sqrt(3)/2: P = 0")
    p = _solve_tan(D)
    if p == "rational":
        return _rational(D, kind)
    if p is None:  # a = b = 0 at d <= sqrt 3/2 is handled above
        return _Closed(D, kind, "zero", G=0.0, C=None, params=None)
    # C (where P1 = G/2) from the original top value, so no d - C cancels:
    # (beta - theta1(0))/(k g) when P1(0) = M, (beta - theta3(d))/(k g) of
    # the mirrored frame when P1(0) = m.
    kg = _k(p.G) * p.g
    beta = math.atan2(0.5 * p.G, p.g)
    if D.swapped:
        th = math.atan2(D.m * p.g, D.one_m + D.m * p.h)
    else:
        th = math.atan2(D.M * p.g, D.M * p.h - D.Mm1)
    # (kg underflows to 0 only for subnormal data: no resolvable centre.)
    C = (beta - th) / kg if kg != 0.0 else None
    msg = ""
    if D.M == 0.0:
        msg = ("no chains enter, d > sqrt(3)/2: the limit of positive "
               "entering densities (P = 0 also solves the equations)")
    return _Closed(D, kind, "tan", G=p.G, C=C, params=p, message=msg)


def _real_closed(D, kind, branch, p):
    # C from the original P1(0) = a:  ln|(a - 1/s)/(a - s)| / (2 k gamma),
    # with the accurate pieces of a = M or a = m (no d - C cancellation).
    if D.swapped:
        num, den = abs(p.ms1), p.log_s_m
    else:
        num, den = p.Ms1, p.log_sM
    C = (math.log(num) - math.log(p.s) - den) / (_k(p.G) * p.twogam)
    return _Closed(D, kind, branch, G=p.G, C=C, params=p)


def _rational(D, kind):
    # u = P1 - 1 = u0 / (1 - k2 u0 z), pole at C = 1/(k2 u0), u0 = a - 1.
    u0 = -D.one_m if D.swapped else D.Mm1
    C = 1.0 / (_K2 * u0) if u0 != 0.0 else None
    return _Closed(D, kind, "rational", G=2.0, C=C, params=None)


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
