"""Horizontally uniform slab profiles (Sec. 3, Figs. soln, solnv, traj).

The slab ``0 <= z <= d`` is loaded uniformly: the densities of the chains
that *enter* it are given (directions ``star.top`` at ``z = 0``,
``star.bottom`` at ``z = d``); the outgoing densities are found.  With
``d/dx = 0`` Eq. discretemaster becomes ``vz_n dP_n/dz = R_n(P)``; the
lateral (``vz = 0``) densities of the horizontal star obey ``R_l = 0``.
``sigma_zz`` and ``sigma_xz`` are constant in ``z`` (force balance).

Methods
-------
* Closed form (horizontal star, ``P0 = P1`` at the top, ``P3 = P4`` at the
  bottom): Eq. hp2, hp13 and solns, exact to rounding at every depth
  (:mod:`dfcn._slab_closed`); the linear theory (``fusion=False``) too.
* Every other slab: multiple shooting (:mod:`dfcn._slab_shooting`).  Deep
  slabs sit on a fixed point ``P_n = exp(A cos(theta_n - alpha))`` of the
  fixed set in the interior, with boundary layers of width ``~ 1/|kappa|``
  at the faces; when that fixed point is hyperbolic the interior is
  replaced by it exactly (two layer problems and ``(A, alpha)`` solved
  together), so the cost does not grow with ``d``.  Data symmetric under a
  reflection ``z -> d - z`` (the mirror of a symmetric star, or the
  rotation by pi of any star) are solved on the half slab with the mirror
  condition at ``z = d/2``.  Thin slabs (``d |kappa| < 1e-8``) use the
  two-term expansion about the entering data.

Accuracy contract
-----------------
``error_estimate`` bounds the largest error of ``P`` relative to
``max(|P_n(z)|, 1e-12 max |P|)`` (``1e-4`` for the linear theory, whose
densities change sign; for its closed form also the error of ``sigma_zz``
relative to itself).  Closed forms: the rounding bound
(tested against 30-60 digit mpmath).  Shooting: the difference between the
solves with ``n`` and ``2 n`` Runge-Kutta steps per segment (8th order:
about 256 times the returned profile's error), required to be ``<= tol``.
A numerical slab that cannot meet ``tol`` raises
:class:`SlabConvergenceError` saying what was reached; it is never
returned, so ``converged`` is always ``True`` (kept for compatibility).

Which data no slab satisfies: with fusion, none was found (the paper's
existence argument, Sec. 3, covers the horizontal star; the shooting
solver converged for every star and datum tested); without fusion, the
linear slab problem is singular at its resonance depths (``d = sqrt(3)/2``
for the horizontal star), which raise ``ValueError``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from numbers import Integral
from typing import Callable, Mapping, Optional

import numpy as np

from ._checks import real_array, real_scalar
from ._floats import EPS as _EPS
from ._slab_closed import closed_form as _closed_form
from ._slab_closed import linear_closed as _linear_closed
from ._slab_shooting import Reduced, SlabConvergenceError, Spec, \
    fixed_spectrum, solve_shooting
from .fixed import fixed_point
from .star import Star, Stress, as_star

__all__ = ["SlabProfile", "SlabConvergenceError", "slab"]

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
class SlabInterior:
    """The interior fixed point of a deep slab and its boundary layers.

    Attributes
    ----------
    star : Star
    anisotropy, tilt : float
        ``A >= 0`` and ``alpha`` of ``P_n = exp(A cos(theta_n - alpha))``
        (the fixed set, Eq. F of :mod:`dfcn.fixed`).
    p : float or None
        ``P1`` where the fixed point lies on the unsheared
        (``sigma_xz = 0``) line of :func:`dfcn.fixed_point`; ``None`` for a
        sheared (tilted) fixed point.
    layer_widths : (float, float)
        ``1/kappa`` of the slowest mode decaying into the interior from the
        top and from the bottom face (``0``: no such mode); the layers
        themselves are a few times wider where the data are far from the
        fixed point.
    deviation : float
        ``max |P(z) / P_fixed - 1|`` at the depth where it was read off.
    """

    star: Star
    anisotropy: float
    tilt: float
    p: Optional[float]
    layer_widths: tuple
    deviation: float

    @property
    def P(self):
        """The fixed point's six densities."""
        return np.exp(self.anisotropy * np.cos(self.star.theta - self.tilt))

    def fixed_point(self):
        """The same fixed point as a :class:`dfcn.FixedPoint`."""
        return fixed_point(self.star, anisotropy=self.anisotropy,
                           tilt=self.tilt)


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
        ``"closed form"``, ``"linear closed form"``, ``"shooting"`` or
        ``"thin slab"`` (the two-term expansion of a thin slab).
    fusion : bool
    tol : float
        Requested tolerance.
    error_estimate : float
        A bound of the largest error of ``P`` relative to
        ``max(|P_n(z)|, 1e-12 max |P|)`` (see the module docstring).  For
        the closed form it is computed on first access (the a posteriori
        check costs as much as the profile itself); the value is the same.
    converged : bool
        Always ``True``: a numerical slab that does not converge raises
        :class:`SlabConvergenceError` instead of returning.
    physical : bool
        All densities non-negative (to within ``error_estimate``, at most
        ``1e-6``, of the largest density, so that rounding of a density
        that should be exactly 0 does not count).
    message : str
    interior : SlabInterior or None
        The fixed point the slab's interior sits on (at ``z = d/4``, the
        upper plateau of z-symmetric data), with the boundary-layer widths;
        ``None`` when no plateau is reached (shallow slabs, ``G < 2``).
        Computed on first access.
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
    interior: Optional["SlabInterior"] = _LazyField()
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
    allowed = ">= 0 and <= 1e100"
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
        the numerical solution the shooting nodes (clustered in the layers,
        where the profile varies) with 201 uniform points.
    tol : float, keyword-only
        Tolerance of the numerical solution (``[1e-11, 1e-3]``): its
        truncation and conditioning error bound (part of
        ``error_estimate``) must not exceed it, otherwise
        :class:`SlabConvergenceError` is raised.  The closed forms are exact
        to rounding and ignore it.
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

    Raises
    ------
    ValueError
        Bad input, naming the parameter and its range; the linear theory
        (``fusion=False``) at a resonance depth.
    SlabConvergenceError
        A numerical slab that does not reach ``tol`` (the message says what
        was reached).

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
                       method="linear closed form", estimate=lin.estimate,
                       converged=True, message=lin.message)
    return _numerical(base, zz)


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
    if "interior" not in fields:
        fields["interior"] = _Deferred(_interior, base["star"], base["depth"],
                                       evaluate, None, base["fusion"])
    fields.update(_stress_fields(base["star"], P), z=z, P=P,
                  physical=physical, message=message, _evaluate=evaluate,
                  _estimate=estimate)
    return SlabProfile._from_fields(fields)


# ---------------------------------------------------------------------------
# Linear theory, horizontal symmetric (Sec. 3)
# ---------------------------------------------------------------------------


# ---------------------------------------------------------------------------
# Numerical slabs (multiple shooting)
# ---------------------------------------------------------------------------

def _reflection(star, top, bottom):
    """Index map ``n -> n'`` of a reflection ``z -> d - z`` under which the
    data are symmetric (``top[n] == bottom[n']``), or ``None``.

    The rotation by pi (``n' = n + 3``, also ``x -> -x``) is a symmetry of
    every star; the mirror ``theta -> pi - theta`` of the symmetric stars.
    """
    maps = [tuple((n + 3) % 6 for n in range(6))]
    if star.is_horizontal:
        maps.append(tuple((4 - n) % 6 for n in range(6)))
    elif star.is_vertical:
        maps.append(tuple((3 - n) % 6 for n in range(6)))
    for m in maps:
        if all(top[n] == bottom[m[n]] for n in star.top):
            return m
    return None


class _Shot:
    """``P(z)`` of a shooting solution on ``[0, d]`` (mirrored below the
    half slab for z-symmetric data), with the entering densities exact at
    their faces.  A module-level class, so that the profile pickles."""

    __slots__ = ("sol", "depth", "half", "perm", "top", "bottom")

    def __init__(self, sol, depth, half, perm, top, bottom):
        self.sol, self.depth, self.half = sol, depth, half
        self.perm = None if perm is None else np.array(perm)
        self.top, self.bottom = top, bottom

    def __call__(self, z, nsteps=None):
        z = np.asarray(z, dtype=float)
        sol = self.sol
        sys = sol.sys
        lower = None if self.half is None else z > self.half
        zr = z if lower is None else np.where(lower, self.depth - z, z)
        y = sol.states(zr, nsteps)
        # the entering densities exactly at their faces (before the lateral
        # ones are formed from them)
        for n, v in self.top.items():
            y[zr == 0.0, sys.pos[n]] = v
        if lower is None:
            for n, v in self.bottom.items():
                y[zr == self.depth, sys.pos[n]] = v
        P = sys.full(y).T
        if lower is not None:
            P = np.where(lower, P[self.perm], P)
        return np.ascontiguousarray(P)


def _numerical(base, zz):
    star, d, tol, fusion = base["star"], base["depth"], base["tol"], \
        base["fusion"]
    top, bottom = base["top"], base["bottom"]
    sys = Reduced(star, fusion)
    perm = _reflection(star, top, bottom)
    ti = sys.top
    tv = np.array([top[n] for n in star.top])
    if perm is not None:
        length, half = 0.5 * d, 0.5 * d
        mirror = (ti, np.array([sys.pos[perm[n]] for n in star.top]))
        spec = Spec(ti, tv, None, None, mirror)
    else:
        length, half = d, None
        spec = Spec(ti, tv, sys.bot, np.array([bottom[n]
                                               for n in star.bottom]), None)
    try:
        sol = solve_shooting(sys, spec, length, tol)
    except SlabConvergenceError as exc:
        if not fusion:
            raise ValueError(
                f"depth = {d!r}: the linear slab problem (fusion=False) with "
                "these data has no accurate solution at this depth: it is "
                "singular or nearly so (a resonance of the linear theory, "
                "d = sqrt(3)/2 for the horizontal star) or too deep for the "
                f"numerical solver ({exc})") from None
        data = f"top={top}, bottom={bottom}, depth={d:g}, fusion={fusion}"
        raise SlabConvergenceError(
            f"numerical slab did not converge on the {star.name} star "
            f"({data}): {exc}") from None
    except np.linalg.LinAlgError as exc:    # pragma: no cover - guarded
        raise SlabConvergenceError(f"numerical slab failed: {exc}") from None
    evaluate = _Shot(sol, d, half, perm, top, bottom)
    nodes = sol.nodes()
    if half is not None:
        nodes = np.concatenate([nodes, d - nodes])
    nodes = nodes[::max(1, nodes.size // 2000)]
    grid = np.unique(np.concatenate([nodes, [0.0, d],
                                     np.linspace(0.0, d, 201)]))
    grid = grid[(grid >= 0.0) & (grid <= d)]
    thin = sol.thin is not None
    message = ""
    if sol.error == 0.0:
        message = "no chains enter: P = 0"
    if thin:
        message = "thin slab: two-term expansion about the entering data"
    interior = None if thin else _Deferred(
        _interior, star, d, evaluate, sol.fixed_uv, fusion,
        None if sol.fixed_uv is None else sol.widths)
    prof = _finish(base, zz, grid, evaluate, G=None, C=None, kind=None,
                   branch=None, method="thin slab" if thin else "shooting",
                   error_estimate=sol.error, converged=True,
                   message=message, interior=interior)
    if not fusion and not prof.physical:
        note = "linear theory (fusion=False): negative densities, unphysical"
        prof = replace(prof, message=f"{note}; {message}" if message else note)
    return prof


def _interior(star, depth, evaluate, uv=None, fusion=True, widths=None):
    """:class:`SlabInterior` of a profile, or ``None`` off the fixed set.

    ``uv = (A cos alpha, A sin alpha)`` when the solver found it (a split
    shooting solve); otherwise fitted to ``log P`` at ``z = d/4`` and
    accepted if the densities are within ``1e-6`` of the fixed point.
    """
    if not fusion:
        return None
    sys = Reduced(star, True)
    P = evaluate(np.array([0.25 * depth]))[:, 0]
    if uv is None:
        if not np.all(P > 0.0):
            return None
        basis = np.stack([star.vz, star.vx], axis=1)
        uv, *_ = np.linalg.lstsq(basis, np.log(P), rcond=None)
    A = float(math.hypot(uv[0], uv[1]))
    alpha = float(math.atan2(uv[1], uv[0])) if A > 0.0 else 0.0
    F = np.exp(A * np.cos(star.theta - alpha))
    dev = float(np.max(np.abs(P / F - 1.0)))
    if dev > 1e-6:
        return None
    if widths is None:
        sp = fixed_spectrum(sys, np.asarray(uv, dtype=float))
        widths = (0.0, 0.0) if sp is None else (1.0 / sp[2], 1.0 / sp[3])
    p = None
    if A == 0.0:
        p = 1.0
    else:
        ref = fixed_point(star, anisotropy=A).tilt
        for off in (0.0, math.pi, -math.pi):
            if abs(alpha - ref - off) <= 1e-8:
                p = float(F[1])
    return SlabInterior(star=star, anisotropy=A, tilt=alpha, p=p,
                        layer_widths=tuple(float(w) for w in widths),
                        deviation=dev)
