"""The 6-fold star, the discrete Boltzmann equation and the stress tensor.

Conventions (Socolar, Schaeffer & Claudin, Sec. 2.3)
----------------------------------------------------
Lengths are in units of the splitting length lambda and densities in units
where the fusion constant mu = 1 (Sec. 2.2).  The angle ``theta`` of a
direction is measured from the downward vertical ``+z`` toward ``+x``, so the
unit vector of direction ``n`` is ``(v_x, v_z) = (sin theta_n, cos theta_n)``.
Depth ``z`` increases downward from the top surface ``z = 0``.

The star directions are ``theta_n = n pi/3 + phi``:

* ``"horizontal"``: ``phi = -pi/6``, i.e. ``theta_n = (n - 1/2) pi/3``; P1
  points down-right, P2 horizontally right, P3 up-right (Fig. stars(a)).
* ``"vertical"``: ``phi = 0``; P0 points straight down (Fig. stars(b)).
* a float ``phi`` in ``[-pi/6, 0]``: any orientation in between.
* any other finite angle: the same six directions as a star of the range
  above, up to relabelling the directions (``phi -> phi + pi/3``) and, for
  ``phi`` in ``(0, pi/6)`` modulo ``pi/3``, the reflection ``x -> -x``.
  :class:`Star` reduces it to that canonical star and records how
  (``Star.relabel``, ``Star.mirrored``).

The equation (Eq. discretemaster) for the densities ``P_n`` is

    v_n . grad P_n = -P_n + P_{n+1} + P_{n-1}
                     + P_{n+1} P_{n-1} - P_n P_{n+2} - P_n P_{n-2},

indices modulo 6, and is the same for every orientation of the star.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._checks import flag, real_array, real_scalar

__all__ = ["Star", "boltzmann", "boltzmann_jacobian", "stress", "Stress",
           "as_star"]

_PHI = {"horizontal": -np.pi / 6, "vertical": 0.0}
#: Components of the unit vectors below this are set to exact zeros.
_ZERO_COMPONENT = 1e-14      # direction components below it are exactly 0
#: Angles this close to the horizontal or vertical orientation are snapped.
_SNAP = 1e-12
#: pi/3 as the sum of two doubles (Cody-Waite): the reduction modulo pi/3
#: of an angle in (-pi, pi] is then exact to within an ulp of the result.
_PI3_HI = np.pi / 3
_PI3_LO = 1.148364282799222e-16


def _canonical(angle):
    """``(phi, turns, mirrored)`` of the star at the finite ``angle``.

    ``theta_n = n pi/3 + angle`` is the direction ``c_n`` of the star at
    ``phi`` in ``[-pi/6, 0]``, mirrored (``theta -> -theta``) if
    ``mirrored``, with ``c_n = n + turns`` (``-(n + turns)`` if mirrored)
    modulo 6.
    """
    if -np.pi / 6 - _SNAP <= angle <= _SNAP:
        return angle, 0, False
    r = angle
    if abs(r) > np.pi:
        # sin and cos reduce their argument exactly.
        r = math.atan2(math.sin(r), math.cos(r))
    turns = math.floor((r + np.pi / 6) / _PI3_HI)
    psi = (r - turns * _PI3_HI) - turns * _PI3_LO
    if psi >= np.pi / 6 - _SNAP:            # rounding at the upper edge
        turns, psi = turns + 1, psi - _PI3_HI - _PI3_LO
    if psi > _SNAP:
        return -psi, turns, True
    return psi, turns, False


class Star:
    """The six chain directions of the 6-fold star.

    Parameters
    ----------
    orientation : {"horizontal", "vertical"} or float
        The named orientations of the paper, or any finite rotation angle
        ``phi`` (radians) of ``theta_n = n pi/3 + phi``.  Angles outside
        ``[-pi/6, 0]`` are reduced to the equivalent star in that range (see
        ``relabel`` and ``mirrored``); angles within 1e-12 of the horizontal
        or vertical orientation are snapped to it.

    Attributes
    ----------
    phi : float
        Rotation angle of the canonical star, in ``[-pi/6, 0]``; ``-pi/6`` is
        horizontal and ``0`` vertical.  Every solver works on this star, and
        the direction index ``n`` of every result (``P[n]``, ``top``, ...)
        is its direction ``theta_n = n pi/3 + phi``.
    angle : float
        The angle as given (``phi`` for the named orientations).
    relabel : tuple of int
        ``relabel[n]`` is the canonical direction that the given star's
        direction ``n`` (``n pi/3 + angle``) coincides with (or mirrors):
        ``P[list(star.relabel)]`` gives densities in the given labelling.
    mirrored : bool
        Whether the given star is the mirror image (``x -> -x``) of the
        canonical one (``angle`` in ``(0, pi/6)`` modulo ``pi/3``); its
        fields are then the canonical ones at ``-x``, its spectrum
        ``kappa(q)`` the canonical one at ``-q``.
    name : str
        ``"horizontal"``, ``"vertical"`` or ``"phi=<value>"``.
    theta : ndarray, shape (6,)
        Direction angles from the downward vertical toward +x.
    vz, vx : ndarray, shape (6,)
        Components of the unit vectors (``cos theta``, ``sin theta``); exact
        zeros for horizontal directions.
    top, bottom, lateral : tuple of int
        Indices of the directions entering the slab at ``z = 0`` (``vz > 0``),
        entering at the bottom (``vz < 0``) and horizontal (``vz = 0``).
    symmetric : bool
        Whether the star is symmetric under ``x -> -x`` (horizontal and
        vertical orientations).
    stress_weights : ndarray, shape (3, 6)
        Rows ``vz^2, vx^2, vx vz``: the weights of Eq. stresstensor
        (``sigma = stress_weights @ P``, see :func:`stress`).

    Notes
    -----
    Two stars are equal when their canonical stars are (they give the same
    results): ``Star(0.2) == Star(-0.2)``, although the first is the mirror
    image of the second.

    Examples
    --------
    >>> Star("vertical").top
    (0, 1, 5)
    >>> s = Star(0.2)              # the mirror image of Star(-0.2)
    >>> round(s.phi, 12), s.mirrored, s.relabel
    (-0.2, True, (0, 5, 4, 3, 2, 1))
    >>> t = Star(-0.2 + np.pi / 3)  # Star(-0.2), directions relabelled
    >>> round(t.phi, 12), t.mirrored, t.relabel
    (-0.2, False, (1, 2, 3, 4, 5, 0))
    """

    __slots__ = ("phi", "angle", "relabel", "mirrored", "name", "theta",
                 "vz", "vx", "top", "bottom", "lateral", "symmetric",
                 "mirror", "stress_weights")

    def __init__(self, orientation="horizontal"):
        if isinstance(orientation, Star):
            orientation = (orientation.name if orientation.name in _PHI
                           and orientation.angle == orientation.phi
                           else orientation.angle)
        if isinstance(orientation, str):
            key = orientation.strip().lower()
            if key not in _PHI:
                raise ValueError(
                    "orientation must be 'horizontal', 'vertical' or a "
                    f"finite angle phi in radians; got {orientation!r}")
            angle = phi = _PHI[key]
            turns, mirrored = 0, False
        else:
            angle = real_scalar("orientation", orientation,
                                allowed="(a finite angle phi in radians, or "
                                        "'horizontal' / 'vertical')")
            phi, turns, mirrored = _canonical(angle)
            if abs(phi + np.pi / 6) <= _SNAP:
                phi = _PHI["horizontal"]
            elif abs(phi) <= _SNAP:
                phi = 0.0
        if phi == _PHI["horizontal"]:
            name = "horizontal"
        elif phi == 0.0:
            name = "vertical"
        else:
            name = f"phi={phi:.12g}"
        sign = -1 if mirrored else 1
        relabel = tuple(int(sign * (n + turns)) % 6 for n in range(6))
        theta = np.arange(6) * np.pi / 3 + phi
        vz = np.cos(theta)
        vx = np.sin(theta)
        vz[np.abs(vz) < _ZERO_COMPONENT] = 0.0
        vx[np.abs(vx) < _ZERO_COMPONENT] = 0.0
        weights = np.stack([vz ** 2, vx ** 2, vx * vz])
        for arr in (theta, vz, vx, weights):
            arr.flags.writeable = False
        object.__setattr__(self, "phi", float(phi))
        object.__setattr__(self, "angle", float(angle))
        object.__setattr__(self, "relabel", relabel)
        object.__setattr__(self, "mirrored", bool(mirrored))
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "theta", theta)
        object.__setattr__(self, "vz", vz)
        object.__setattr__(self, "vx", vx)
        object.__setattr__(self, "stress_weights", weights)
        object.__setattr__(self, "top", tuple(int(i) for i in np.flatnonzero(vz > 0)))
        object.__setattr__(self, "bottom", tuple(int(i) for i in np.flatnonzero(vz < 0)))
        object.__setattr__(self, "lateral", tuple(int(i) for i in np.flatnonzero(vz == 0)))
        object.__setattr__(self, "symmetric", name in ("horizontal", "vertical"))
        # Index map of the reflection x -> -x (theta -> -theta) for symmetric
        # stars: mirror[n] is the direction that n is mapped onto.
        if name == "horizontal":
            mirror = tuple((1 - n) % 6 for n in range(6))
        elif name == "vertical":
            mirror = tuple((-n) % 6 for n in range(6))
        else:
            mirror = None
        object.__setattr__(self, "mirror", mirror)

    def __setattr__(self, key, value):
        raise AttributeError("Star is immutable")

    def __reduce__(self):
        # pickle / copy rebuild it from its orientation (it is immutable)
        return (Star, (self._given(),))

    def _given(self):
        """What was given: the name, or the angle."""
        if self.symmetric and self.angle == self.phi:
            return self.name
        return self.angle

    def __eq__(self, other):
        return isinstance(other, Star) and other.phi == self.phi

    def __hash__(self):
        return hash(("Star", self.phi))

    def __repr__(self):
        return f"Star({self._given()!r})"

    @property
    def is_horizontal(self):
        """True for the paper's horizontal orientation (phi = -pi/6)."""
        return self.name == "horizontal"

    @property
    def is_vertical(self):
        """True for the paper's vertical orientation (phi = 0)."""
        return self.name == "vertical"

    def entering(self, face):
        """Indices of the directions entering at ``face`` ("top"/"bottom")."""
        if face == "top":
            return self.top
        if face == "bottom":
            return self.bottom
        raise ValueError(f"face must be 'top' or 'bottom'; got {face!r}")


def as_star(star):
    """Return ``star`` as a :class:`Star` (accepts names and angles too).

    Examples
    --------
    >>> s = Star("vertical")
    >>> as_star(s) is s, as_star("vertical") == s, as_star(0.0) == s
    (True, True, True)
    """
    return star if isinstance(star, Star) else Star(star)


def _densities(P):
    """``P`` as a float array with the direction axis (length 6) first."""
    P = real_array("P", P, allowed="(real chain densities, the direction "
                   "axis of length 6 first)")
    if P.shape[:1] != (6,):
        raise ValueError(f"P must have the direction axis (length 6) first; "
                         f"got shape {P.shape}")
    if not np.all(np.isfinite(P)):
        raise ValueError("P must hold finite chain densities")
    return P


def _shifts(P):
    """P_{n+1}, P_{n-1}, P_{n+2}, P_{n-2} along the direction axis (axis 0)."""
    return (np.roll(P, -1, axis=0), np.roll(P, 1, axis=0),
            np.roll(P, -2, axis=0), np.roll(P, 2, axis=0))


def boltzmann(P, *, fusion=True):
    """Right-hand side of the discrete Boltzmann equation (Eq. discretemaster).

    Parameters
    ----------
    P : array_like, shape (6, ...)
        Chain densities, direction axis first.
    fusion : bool, default True
        Include the quadratic fusion terms.  ``False`` gives the linear theory
        (splitting only) of Sec. 3, whose failure the paper demonstrates.

    Returns
    -------
    ndarray, shape (6, ...)
        ``-P_n + P_{n+1} + P_{n-1} + P_{n+1} P_{n-1} - P_n (P_{n+2} + P_{n-2})``
        which equals ``v_n . grad P_n``.

    Notes
    -----
    The same expression holds for every orientation of the star: only the
    left-hand side ``v_n . grad`` depends on it.  Splitting and fusion conserve
    momentum, so ``sum_n v_n R_n(P) = 0`` identically (force balance).

    Examples
    --------
    >>> from dfcn import fixed_point
    >>> boltzmann(fixed_point("vertical", 2.0).P).round(12)
    array([0., 0., 0., 0., 0., 0.])
    >>> boltzmann(2.0 * np.ones(6), fusion=False)
    array([2., 2., 2., 2., 2., 2.])
    """
    fusion = flag("fusion", fusion)
    P = _densities(P)
    p1, m1, p2, m2 = _shifts(P)
    R = p1 + m1 - P
    if fusion:
        with np.errstate(over="ignore", invalid="ignore"):
            R = R + p1 * m1 - P * (p2 + m2)
        if not np.all(np.isfinite(R)):
            raise ValueError(
                "P must keep the fusion terms P_n P_m finite (|P| <~ 1e154); "
                f"got max |P| = {float(np.abs(P).max())!r}")
    return R


def boltzmann_jacobian(P, *, fusion=True):
    """Jacobian ``dR_n/dP_m`` of :func:`boltzmann`.

    Parameters
    ----------
    P : array_like, shape (6, ...)
        Chain densities, direction axis first.
    fusion : bool, default True
        As in :func:`boltzmann`.

    Returns
    -------
    ndarray, shape (6, 6, ...)
        ``J[n, m] = dR_n / dP_m``.

    Examples
    --------
    >>> J = boltzmann_jacobian(np.ones(6))
    >>> J.shape, J[0, :3]
    ((6, 6), array([-3.,  2., -1.]))
    """
    fusion = flag("fusion", fusion)
    P = _densities(P)
    J = np.zeros((6, 6) + P.shape[1:])
    n = np.arange(6)
    J[n, n] = -1.0
    J[n, (n + 1) % 6] += 1.0
    J[n, (n - 1) % 6] += 1.0
    if fusion:
        p1, m1, p2, m2 = _shifts(P)
        J[n, n] -= p2 + m2
        J[n, (n + 1) % 6] += m1
        J[n, (n - 1) % 6] += p1
        J[n, (n + 2) % 6] -= P
        J[n, (n - 2) % 6] -= P
    return J


@dataclass(frozen=True)
class Stress:
    """Stress components (Eq. stresstensor with f = 1).

    Unpacks as ``sigma_zz, sigma_xx, sigma_xz = stress(star, P)``.

    Attributes
    ----------
    sigma_zz, sigma_xx, sigma_xz : float or ndarray
        Shape ``P.shape[1:]``.
    """

    sigma_zz: np.ndarray
    sigma_xx: np.ndarray
    sigma_xz: np.ndarray

    def __iter__(self):
        return iter((self.sigma_zz, self.sigma_xx, self.sigma_xz))

    def __len__(self):
        return 3

    def __getitem__(self, index):
        return (self.sigma_zz, self.sigma_xx, self.sigma_xz)[index]


def stress(star, P):
    """Stress tensor of the chain densities (Eq. stresstensor, Eq. hhsigma).

    Parameters
    ----------
    star : Star or str or float
        The star (or anything :class:`Star` accepts).
    P : array_like, shape (6, ...)
        Chain densities, direction axis first.

    Returns
    -------
    Stress
        ``(sigma_zz, sigma_xx, sigma_xz) = sum_n (vz^2, vx^2, vx vz)_n P_n``,
        each of shape ``P.shape[1:]``.  For the horizontal star with
        ``P0 = P1``, ``P2 = P5``, ``P3 = P4`` this is Eq. hhsigma:
        ``sigma_zz = 3/2 (P1 + P3)``, ``sigma_xx = 2 P2 + (P1 + P3)/2``.

    Examples
    --------
    >>> from dfcn import fixed_point
    >>> s = stress("horizontal", fixed_point("horizontal", 3.0).P)
    >>> round(float(s.sigma_zz), 12), round(float(s.sigma_xx), 12)
    (5.0, 3.666666666667)
    """
    star = as_star(star)
    P = _densities(P)
    out = np.tensordot(star.stress_weights, P, axes=(1, 0))
    return Stress(out[0], out[1], out[2])
