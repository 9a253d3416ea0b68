"""Linear response of the 3D icosahedral star to a localised load (Sec. 5.3).

A low density of extra chains is injected at ``z = 0`` along some of the
ten downward directions of :func:`dfcn.icosa.icosa_star`,
``p_n(x, y, 0) = a_n exp(-(x^2 + y^2) / w^2)`` (:class:`GaussianLoad3D`),
and the linearised icosahedral equation (Eq. linearh with the 20 x 20
operator of :func:`dfcn.icosa.icosa_spectrum`) is solved in ``z >= 0`` with
every perturbation decaying as ``z -> inf`` (Eq. responseform in 3D).  The
method, its error control and the derivation of the large-depth form
(the 3D analogue of Eq. responselargez) are in ``docs/icosa_response.md``.

Examples
--------
>>> from dfcn.icosa_response import GaussianLoad3D, icosa_response
>>> import numpy as np
>>> load = GaussianLoad3D({0: 1.0}, width=1.0)
>>> res = icosa_response(2.0, load, np.linspace(-4, 4, 9), [0.0], [1.0],
...                      rtol=1e-4)
>>> res.sigma_zz.shape
(1, 1, 9)
>>> bool(res.error_estimate[0] < 1e-4)
True
>>> round(res.force_z / load.injected_force, 4)   # outgoing chains answer
0.9748
"""

from __future__ import annotations

import math
import numbers
import types
from dataclasses import dataclass

import numpy as np

from . import _icosa_grid as grid
from . import _icosa_largez as largez
from ._checks import _short, real_array, real_scalar
from .icosa import IcosaFixedPoint, icosa_fixed_point, icosa_star

__all__ = ["GaussianLoad3D", "IcosaResponse", "IcosaResponseSolver",
           "icosa_response", "IcosaLargeDepth", "icosa_large_depth"]

_RTOL_RANGE = (1e-10, 1e-1)
_FIELDS = ("sigma_zz", "stress", "all")
_STRESS_NAMES = ("sigma_zz", "sigma_xx", "sigma_yy", "sigma_xy", "sigma_xz",
                 "sigma_yz")


class GaussianLoad3D:
    """Gaussian injection of chains at the top surface.

    ``p_n(x, y, 0) = amplitudes[n] exp(-(x^2 + y^2) / width^2)`` on the
    listed downward directions ``n`` (indices of :func:`icosa_star`, ordered
    by decreasing ``s_z``: 0 straight down, 1-3 at ``s_z = sqrt5/3``, 4-9 at
    ``s_z = 1/3``), zero on the other downward ones; the upward directions
    10-19 are free (part of the response).

    Parameters
    ----------
    amplitudes : mapping {int: float}
        Direction index (0..9) -> amplitude.
    width : float
        ``w > 0``.

    Raises
    ------
    ValueError
        An upward (10..19) or out-of-range index, no nonzero amplitude, or
        ``width <= 0``.
    """

    __slots__ = ("_amps", "width")

    def __init__(self, amplitudes, width):
        try:
            items = dict(amplitudes).items()
        except (TypeError, ValueError):
            raise TypeError("amplitudes must be a mapping {direction index "
                            f"(0..9): amplitude}}; got {amplitudes!r}") from None
        amps = {}
        for key, val in items:
            if (isinstance(key, (bool, np.bool_))
                    or not isinstance(key, (numbers.Integral, np.integer))):
                raise ValueError("amplitudes keys must be direction indices "
                                 f"0..9 (downward); got {key!r}")
            key = int(key)
            if 10 <= key <= 19:
                raise ValueError(
                    f"amplitudes key {key} is an upward direction (s_z = "
                    f"{icosa_star().sz[key]:.4g} < 0): only the downward "
                    "directions 0..9 can be loaded at the top")
            if not 0 <= key <= 9:
                raise ValueError("amplitudes keys must be direction indices "
                                 f"0..9 (downward); got {key}")
            amps[key] = real_scalar(f"amplitudes[{key}]", val)
        if not amps or all(v == 0.0 for v in amps.values()):
            raise ValueError("amplitudes must contain at least one nonzero "
                             "amplitude (a zero load has no response)")
        object.__setattr__(self, "_amps", tuple(sorted(amps.items())))
        object.__setattr__(self, "width",
                           real_scalar("width", width, low=0.0, low_open=True,
                                       allowed="> 0"))

    def __setattr__(self, key, value):
        raise AttributeError("GaussianLoad3D is immutable")

    def __reduce__(self):
        return type(self), (dict(self._amps), self.width)

    def __eq__(self, other):
        return (isinstance(other, GaussianLoad3D) and other._amps == self._amps
                and other.width == self.width)

    def __hash__(self):
        return hash(("GaussianLoad3D", self._amps, self.width))

    def __repr__(self):
        return f"GaussianLoad3D({dict(self._amps)!r}, width={self.width!r})"

    @property
    def amplitudes(self):
        """Read-only mapping {direction: amplitude}."""
        return types.MappingProxyType(dict(self._amps))

    def top_amplitudes(self):
        """Amplitudes on the downward directions 0..9, shape (10,)."""
        a = np.zeros(10)
        for n, v in self._amps:
            a[n] = v
        return a

    @property
    def injected_force(self):
        """``int sigma_zz(x, y, 0) dx dy`` of the injected chains alone,
        ``pi w^2 sum_n a_n s_zn^2`` (the outgoing chains change the total,
        :attr:`IcosaResponse.force_z`)."""
        sz = icosa_star().sz[:10]
        return float(math.pi * self.width ** 2 * self.top_amplitudes() @ sz ** 2)

    def profile(self, x, y):
        """The injected perturbation ``p_n(x, y, 0)``, shape (20, ny, nx)."""
        x = real_array("x", x, ndim=1, at_least_1d=True)
        y = real_array("y", y, ndim=1, at_least_1d=True)
        g = np.exp(-(x[None, :] ** 2 + y[:, None] ** 2) / self.width ** 2)
        out = np.zeros((20,) + g.shape)
        out[:10] = self.top_amplitudes()[:, None, None] * g
        return out


@dataclass(frozen=True)
class IcosaResponse:
    """Linear response to a :class:`GaussianLoad3D`.

    Attributes
    ----------
    x, y, z : ndarray
        The points asked for (1-D).
    sigma_zz : ndarray, shape (nz, ny, nx)
        Vertical stress perturbation (Eq. stresstensor, ``f = 1``).
    sigma_xx, sigma_yy, sigma_xy, sigma_xz, sigma_yz : ndarray or None
        The other components, shape (nz, ny, nx) (``fields`` "stress" or
        "all"; ``None`` otherwise).
    P : ndarray, shape (20, nz, ny, nx), or None
        The 20 density perturbations (``fields="all"``).
    error_estimate : ndarray, shape (nz,)
        Estimated bound on the absolute error of the stresses computed
        (``sigma_zz`` alone with ``fields="sigma_zz"``), relative to
        ``max |sigma_zz|`` at that depth (over the points asked for and the
        estimated support of the response): aliasing ``|p_h - p_2h|``,
        the envelope tail beyond ``q_max`` and a rounding term.
    q_step, q_max : ndarray, shape (nz,)
        The grid ``q = q_step (i, j)``, ``|q| <= q_max``, of each depth.
    force_z, force_x, force_y : float
        ``int sigma_zz dx dy``, ``int sigma_xz``, ``int sigma_yz``: exact
        from ``Q(q = 0)`` and independent of depth (force balance).
    charges : ndarray, shape (6,)
        The six conserved charges ``phi0`` of the response (coordinates of
        ``Q(0)`` on the kernel ``P w``, ``w`` = ``icosa_star().charges``).
    n_eigen_solves : int
        20 x 20 eigenproblems solved.
    fixed_point : IcosaFixedPoint
    load : GaussianLoad3D
    """

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    sigma_zz: np.ndarray
    sigma_xx: np.ndarray
    sigma_yy: np.ndarray
    sigma_xy: np.ndarray
    sigma_xz: np.ndarray
    sigma_yz: np.ndarray
    P: np.ndarray
    error_estimate: np.ndarray
    q_step: np.ndarray
    q_max: np.ndarray
    force_z: float
    force_x: float
    force_y: float
    charges: np.ndarray
    n_eigen_solves: int
    fixed_point: IcosaFixedPoint
    load: GaussianLoad3D


#: Largest |x|, |y| (splitting lengths): the window sets the wavevector step.
_MAX_XY = 1e6


def _fixed_point(fixed_point):
    if isinstance(fixed_point, IcosaFixedPoint):
        return fixed_point
    if isinstance(fixed_point, (bool, np.bool_)) or not isinstance(
            fixed_point, (numbers.Real, np.floating, np.integer)):
        raise TypeError("fixed_point must be an IcosaFixedPoint (see "
                        "icosa_fixed_point) or a float p > 1; got "
                        f"{_short(fixed_point)}")
    p = real_scalar("fixed_point", fixed_point, low=1.0, low_open=True,
                    allowed="> 1 (p of icosa_fixed_point; p = 1 is the "
                            "isotropic point, p < 1 has no decaying response)")
    return icosa_fixed_point(p)


def _check(fixed_point, load, x, y, z, rtol, fields, z_low_open=False):
    fp = _fixed_point(fixed_point)
    if not isinstance(load, GaussianLoad3D):
        raise TypeError(f"load must be a GaussianLoad3D; got {_short(load)}")
    if fields not in _FIELDS:
        raise ValueError(f"fields must be one of {_FIELDS}; got {fields!r}")
    rtol = real_scalar("rtol", rtol, low=_RTOL_RANGE[0], high=_RTOL_RANGE[1])
    x = real_array("x", x, ndim=1, at_least_1d=True)
    y = real_array("y", y, ndim=1, at_least_1d=True)
    for name, v in (("x", x), ("y", y)):
        if np.max(np.abs(v)) > _MAX_XY:
            raise ValueError(f"{name} must satisfy |{name}| <= {_MAX_XY:g} "
                             "(splitting lengths); got max "
                             f"|{name}| = {float(np.max(np.abs(v)))!r}")
    z = real_array("z", z, ndim=1, at_least_1d=True, low=0.0, low_open=z_low_open,
                   allowed=("> 0" if z_low_open else ">= 0")
                   + " (depth below the loaded surface)")
    return fp, x, y, z, rtol


def _rows(fields, F):
    """Named fields from the rows of the engine (stresses, then P)."""
    out = dict.fromkeys(_STRESS_NAMES[1:] + ("P",))
    out["sigma_zz"] = F[0]
    if fields != "sigma_zz":
        out.update(zip(_STRESS_NAMES[1:], F[1:6]))
    if fields == "all":
        out["P"] = F[6:]
    return out


def icosa_response(fixed_point, load, x, y, z, *, rtol=1e-6, fields="sigma_zz"):
    """Linear response of the semi-infinite icosahedral medium to a load.

    Parameters
    ----------
    fixed_point : IcosaFixedPoint or float
        Any member of the fixed set (:func:`icosa_fixed_point`, the paper's
        line ``beta = 2`` included) where all six slow branches decay; a
        float ``p > 1`` means ``icosa_fixed_point(p)``.
    load : GaussianLoad3D
    x, y : array_like, 1-D
        Horizontal positions (the fields are on the grid ``y x x``).
    z : array_like, 1-D
        Depths ``>= 0``.
    rtol : float, keyword-only, default 1e-6
        Target of :attr:`IcosaResponse.error_estimate`, in ``[1e-10, 0.1]``.
        Where it cannot be met (rounding floor, node budget) the achieved
        value is reported, never hidden.
    fields : {"sigma_zz", "stress", "all"}, keyword-only
        ``"stress"`` adds the other five stress components, ``"all"`` also
        the 20 densities.

    Returns
    -------
    IcosaResponse

    Raises
    ------
    ValueError
        Bad parameters; a fixed point without a decaying response (``p <=
        1`` on the symmetric lines, the isotropic point, a slow branch with
        ``Re d >= 0``); a wavevector grid over the node budget.

    Notes
    -----
    A thin wrapper over :class:`IcosaResponseSolver` (build one to evaluate
    many depths without repeating eigen-solves).  Each Fourier mode obeys
    Eq. linearh, ``dQ/dz = M(q) Q`` with the
    20 x 20 ``M = diag(1/s_z) (J - i diag(n . q))``; the ten decaying modes
    (one per top-entering direction) are fitted to the load's transform
    ``g_n(q) = a_n pi w^2 exp(-|q|^2 w^2 / 4)`` and summed by the trapezoid
    rule on a square grid in ``q`` (Eq. responseform); step, cut-off and
    the error estimate as in ``docs/icosa_response.md``.

    Examples
    --------
    >>> r = icosa_response(2.0, GaussianLoad3D({0: 1.0}, 2.0), [0.0], [0.0],
    ...                    [0.0, 5.0], rtol=1e-4)
    >>> r.sigma_zz.shape, bool(np.all(r.error_estimate < 1e-4))
    ((2, 1, 1), True)
    """
    return IcosaResponseSolver(fixed_point, load, rtol=rtol,
                               fields=fields).evaluate(x, y, z)


class IcosaResponseSolver:
    """Cached solver of :func:`icosa_response` for one fixed point and load.

    The eigen-data on each grid step are kept and extended as needed, so
    new depths or windows (an app's slider) cost eigen-solves only for
    wavevectors not solved before.

    Parameters
    ----------
    fixed_point, load
        As in :func:`icosa_response`.
    rtol : float, keyword-only
    fields : {"sigma_zz", "stress", "all"}, keyword-only

    Attributes
    ----------
    fixed_point : IcosaFixedPoint
    load : GaussianLoad3D
    force_z, force_x, force_y : float
    charges : ndarray, shape (6,)
    """

    def __init__(self, fixed_point, load, *, rtol=1e-6, fields="sigma_zz"):
        fp, _, _, _, rtol = _check(fixed_point, load, [0.0], [0.0], [0.0],
                                   rtol, fields)
        self.fixed_point, self.load, self.fields = fp, load, fields
        self._solver = grid.GridSolver(fp, load.top_amplitudes(), load.width,
                                       rtol, fields)
        self.force_z, self.force_x, self.force_y = self._solver.force
        self.charges = self._solver.phi0

    def evaluate(self, x, y, z):
        """The response on the grid ``y x x`` at depths ``z`` (1-D each).

        Returns
        -------
        IcosaResponse
            ``n_eigen_solves`` counts all solves of this solver so far.
        """
        _, x, y, z, _ = _check(self.fixed_point, self.load, x, y, z,
                               self._solver.rtol, self.fields)
        F, rel, _, h, qmax = self._solver.evaluate(x, y, z)
        return IcosaResponse(
            x=x, y=y, z=z, **_rows(self.fields, F), error_estimate=rel,
            q_step=h, q_max=qmax, force_z=self.force_z, force_x=self.force_x,
            force_y=self.force_y, charges=self.charges,
            n_eigen_solves=int(self._solver.n_solves),
            fixed_point=self.fixed_point, load=self.load)


@dataclass(frozen=True)
class IcosaLargeDepth:
    """Large-depth form of the response (the 3D Eq. responselargez).

    Attributes
    ----------
    x, y, z : ndarray
    sigma_zz : ndarray, shape (nz, ny, nx)
    sigma_xx, sigma_yy, sigma_xy, sigma_xz, sigma_yz : ndarray or None
    P : ndarray, shape (20, nz, ny, nx), or None
    error_estimate : ndarray, shape (nz,)
        Error of the computed form (not its distance from the response),
        relative to ``max |sigma_zz|``: as :attr:`IcosaResponse.error_estimate`
        for ``form="slow"``, the azimuthal quadrature for ``"closed"``.
    charges : ndarray, shape (6,)
        ``phi0`` of the load (as :attr:`IcosaResponse.charges`).
    force_z : float
        ``int sigma_zz dx dy`` of the form (equal to the response's).
    """

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    sigma_zz: np.ndarray
    sigma_xx: np.ndarray
    sigma_yy: np.ndarray
    sigma_xy: np.ndarray
    sigma_xz: np.ndarray
    sigma_yz: np.ndarray
    P: np.ndarray
    error_estimate: np.ndarray
    charges: np.ndarray
    force_z: float


def icosa_large_depth(fixed_point, load, x, y, z, *, form="slow", rtol=1e-6,
                      fields="sigma_zz"):
    """The large-depth form of :func:`icosa_response` (from :func:`icosa_low_q`).

    At large depth only ``|q| ~ z^-1/2`` matter: the four fast decaying
    modes are gone and the six slow branches (Eq. kab for every azimuth
    ``a`` of the wavevector) act on the load's conserved charges ``phi0``.

    ``form="slow"``: the six-mode second-order theory,
    ``Q(q, z) = G(q) X exp(z (q B1(a) + q^2 B2(a))) phi0`` (``X = P w``,
    ``B1``, ``B2`` the operators of :func:`icosa_low_q`, ``G`` the load's
    Gaussian), summed on the same grid and with the same error control as
    :func:`icosa_response`.

    ``form="closed"``: its ``z -> inf`` limit with the branches decoupled,
    ``kappa_k = c_k q + d_k q^2``, ``c_k = i gamma_k``, the radial integral
    done in closed form (Faddeeva ``w``), leaving a smooth azimuthal
    integral (the 3D analogue of Eq. responselargez)::

        p(r, z) ~ (2 pi)^-2 int_0^2pi da sum_k U_k(a) F(r . e_a + gamma_k z,
                                                      w^2 / 4 - d_k z),
        F(u, beta) = (1 + i sqrt(pi) t w(t)) / (2 beta), t = u / (2 sqrt beta).

    Each branch gives a front on the envelope of the planes
    ``r . e_a = -gamma_k(a) z`` of width ``~ sqrt(D z)``, with algebraic
    tails ``-1/u^2``.  Two branches have slopes within ``0.1`` of each other
    at every azimuth (``p = 2``) and cross at ``a = pi/2``, so the closed
    form needs ``z >> D / (Delta c)^2``; the slow form holds uniformly.
    Derivation and where the response approaches each:
    ``docs/icosa_response.md``.

    Parameters
    ----------
    fixed_point, load, x, y, rtol, fields
        As in :func:`icosa_response`.
    z : array_like, 1-D
        Depths ``> 0``.
    form : {"slow", "closed"}, keyword-only

    Returns
    -------
    IcosaLargeDepth

    Examples
    --------
    >>> f = icosa_large_depth(2.0, GaussianLoad3D({0: 1.0}, 2.0), [0.0], [0.0],
    ...                       [50.0], rtol=1e-4)
    >>> f.sigma_zz.shape, round(f.force_z, 6)        # the response's force
    ((1, 1, 1), 12.250122)
    """
    fp, x, y, z, rtol = _check(fixed_point, load, x, y, z, rtol, fields,
                               z_low_open=True)
    if form not in ("slow", "closed"):
        raise ValueError(f"form must be 'slow' or 'closed'; got {form!r}")
    a = load.top_amplitudes()
    if form == "slow":
        solver = grid.SlowSolver(fp, a, load.width, rtol, fields)
        F, rel, _, _, _ = solver.evaluate(x, y, z)
        phi0, force_z = solver.phi0, solver.force[0]
    else:
        W = grid.stress_weights()
        if fields == "sigma_zz":
            W = W[:1]
        elif fields == "all":
            W = np.concatenate([W, np.eye(20)])
        _, B0, phi0 = grid.zero_fit(fp, a, load.width)
        force_z = float(grid.stress_weights()[0] @ B0.sum(axis=1).real)
        F, err = largez.large_depth(fp, W, phi0, load.width, x, y, z, rtol)
        scale = np.abs(F[0]).reshape(z.size, -1).max(axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = np.where(scale > 0, err / np.where(scale > 0, scale, 1.0),
                           np.inf)
    return IcosaLargeDepth(x=x, y=y, z=z, **_rows(fields, F),
                           error_estimate=rel, charges=phi0, force_z=force_z)
