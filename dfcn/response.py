"""Linear response of the semi-infinite slab to a localised load (Secs. 4, 5.1).

A low density of extra chains is injected at the top surface ``z = 0``
along some of the top-entering directions, ``p_i(x, 0) = a_i exp(-(x/w)^2)``
(:class:`GaussianLoad`), and the linearised Eq. discretemaster about a
uniform fixed point is solved in the half-plane ``z >= 0`` with all
perturbations decaying as ``z -> inf``.

Method
------
With ``Q(q, z) = int p(x, z) exp(-i q x) dx`` each Fourier mode obeys
Eq. linearh.  Only the ``m = len(star.top)`` decaying eigenmodes
(``Re kappa_j < 0``, :func:`dfcn.spectrum.decaying_modes`) may appear, and
their amplitudes follow from the ``m`` entering components (for
``rtol >= 1e-8`` from plain batched eig, ``decaying_modes(polish=False)``:
its absolute error ``~ eps ||M||`` in ``kappa`` is a relative
``~ z eps ||M||`` in the field)::

    Q(q, z) = V(q) diag(exp(kappa_j(q) z)) c(q),   V_top(q) c(q) = g_top(q),

with ``g_i(q) = a_i w sqrt(pi) exp(-q^2 w^2 / 4)`` the load's transform.
Because ``M(-q) = conj(M(q))`` the field is real and

    p(x, z) = (1/pi) Re int_0^inf exp(i q x) Q(q, z) dq,

which is Eq. responseform without assuming the ``x -> -x`` symmetry (so it
holds for rotated stars and sheared fixed points too).  At ``q = 0`` the two
slow modes become neutral (force balance); there the decaying subspace is
the null space ``span{P_n vz_n, P_n vx_n}`` of the Jacobian plus the fast
decaying eigenvectors, which gives ``Q(0, z)`` exactly and with it the total
forces ``F_z = int sigma_zz dx = sum_n vz_n^2 Q_n(0)`` and
``F_x = int sigma_xz dx``, independent of depth.

Quadrature
----------
The integral is the trapezoid rule on the full line with step ``h``.  By
Poisson summation its error is exactly the sum of periodic images
``sum_{k != 0} p(x + 2 pi k / h)``, so ``h`` is chosen from the extent of
the response at depth ``z`` (peaks at ``x = c_j z`` of variance
``2 D_j z``, Eq. responselargez, the load width, a short-range margin) and
from the ``x`` range asked for.  The steps form the ladder ``h = 2^-k`` so
that grids nest and the spectral data are cached and shared between depths.
The cut-off ``q_max`` is taken where the rigorous envelope
``sum_j |V_nj c_j| exp(Re kappa_j z)`` has a negligible tail.  Both are
checked a posteriori: the field is also formed with step ``2 h`` (every
other node, no new eigen-solves), whose images lie at half the distance,
and ``|p_h - p_2h|`` (an over-estimate of the images of ``p_h``) plus the
envelope tail is the reported error; if it exceeds the tolerance the step
is halved.  For uniformly spaced ``x`` the sums are chirp-z (Bluestein)
transforms, ``O((N + n_x) log)``, with the chirp phases reduced exactly
(``scipy.signal.czt`` loses 1e-12 .. 1e-11 of ``sum |a|`` on grids of
10^3 .. 10^4 nodes);
otherwise direct sums.

Findings on the paper (computed)
--------------------------------
* The paper's recipe, ``q = (n - 1/2) 0.01``, ``n <= 1000``, has images at
  distance ``2 pi / 0.01 = 628`` and so aliases once the response spans that
  (``2 c z ~ 628`` at ``z ~ 540`` for the horizontal star, earlier counting
  the peak widths); and it truncates at ``q = 10``, which cannot represent
  the vertical loads of width 0.09 of Eq. vpertchoices (their transform is
  still ``exp(-0.2) = 0.82`` of its peak there).  For Fig. hhresponse at
  ``z = 1`` its error is ``1.0e-6`` of ``max sigma_zz``.
* Eq. vpertchoices (vertical star, ``p = 2``): both loads put the same
  ``sigma_zz`` into the ENTERING chains at ``z = 0`` (``1 * eps`` and
  ``2 * (1/2)^2 * 2 eps``, equal to rounding), and the total
  ``sigma_zz(x, 0)`` profiles are close (max difference 2.3% of the peak:
  0.955 vs 0.978), but not equal: the outgoing chains answer differently.
  ``sigma_xx(0)`` differs by a factor 55 (0.056 vs 3.06) and the total
  forces by 11%: ``F_z = 0.14431`` (``P0`` load) and ``0.16153``
  (``P1 = P5``) against ``0.15952`` injected.  So "the same profile for
  sigma_zz(0)" holds for the injected chains (and roughly for the total
  profile), not for the total force.  Normalised by their forces the two
  responses differ by 9% of the peak at ``z = 20`` and 1.8% at ``z = 400``
  (Fig. hvresponse).
* Fig. hvcontour is reproduced with ``p = 2`` (the ``p`` of
  Fig. hvspectrum): small side peaks for ``z < 0.6``, a single central peak
  of ``sigma_zz`` for ``0.62 <= z <= 4.4``, two peaks from ``z ~ 5``.
* Horizontal star, ``P0 = P1 = g`` load: ``Q(0)`` is ``g P vz / (p sqrt(3)/2)``
  and ``F_z = F_injected (1 - p^-2)`` exactly: near the isotropic point
  the outgoing chains cancel almost all of the injected force (and the
  response has tails of range ``~ D / c``, found by the a posteriori check).
* The low-q constants (:func:`dfcn.spectrum.low_q`) agree with Eq. hab and
  Eq. vab, and ``c^2 = nu2``.

``p = 1`` (isotropic fixed point) is refused: there ``D`` is infinite, the
slow branches are ``kappa ~ -|q|`` (non-analytic at ``q = 0``) and the
response has no diffusive regime (and, by the formula above, no net force
for the horizontal star).  ``p < 1`` is refused: the slow pair grows with
depth (``D < 0``), so the two force-carrying modes are excluded and the
decaying response could carry no force at all.
"""

from __future__ import annotations

import math
import types
from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import numpy as np
from scipy import fft as sp_fft

from ._checks import real_array, real_scalar
from .fixed import FixedPoint, fixed_point
from .linear import fourier_operator
from .slab import _two_product
from .spectrum import check_conditioning, decaying_modes, low_q
from .star import as_star, stress

__all__ = ["GaussianLoad", "Response", "ResponseSolver", "response",
           "flamant", "asymptotic_response", "AsymptoticResponse",
           "SlowBranches", "slow_branches"]

_EPS = np.finfo(float).eps
_RTOL_RANGE = (1e-12, 1e-1)
_RTOL_POLISH = 1e-8     # below it the eigenvalues are polished (spectrum)
_MAX_HALVINGS = 8        # a posteriori refinements of the step per depth
_MAX_NODES = 1_000_000   # q nodes of one depth (memory guard)
_CHUNK = 4_000_000       # complex entries of Q evaluated at once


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
        a = self.top_amplitudes(star)
        q = np.asarray(q, dtype=float)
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

class SlowBranches(NamedTuple):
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


def _slow_branches(fp):
    """Per-branch ``c_j``, ``D_j`` from :func:`dfcn.spectrum.low_q` (exact
    second-order perturbation theory), as peak slopes, descending."""
    lq = low_q(fp.star, anisotropy=fp.anisotropy, tilt=fp.tilt)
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
    """
    return _slow_branches(_fixed(star, p, anisotropy, tilt, check=False))


def _fixed(star, p, anisotropy, tilt, *, check=True):
    star = as_star(star)
    if anisotropy is None:
        if tilt is not None:
            raise ValueError("tilt needs anisotropy (give anisotropy= and "
                             "tilt= instead of p)")
        if p is None:
            raise ValueError("give p (> 1, P1 at the fixed point) or "
                             "anisotropy (> 0)")
        p = real_scalar("p", p, low=0.0, low_open=True,
                        allowed="> 1 (P1 at the fixed point)")
        if check and p == 1.0:
            raise ValueError(
                "p must be > 1; p = 1 is the isotropic fixed point, where the "
                "diffusion constant D of the slow branches is infinite "
                "(kappa ~ -|q|, no diffusive regime): no response is computed "
                "there")
        if check and p < 1.0:
            raise ValueError(
                f"p must be > 1; got p = {p!r}: for p < 1 the upward chains "
                "dominate and the slow branches grow with depth, so no "
                "decaying response exists")
        fp = fixed_point(star, p)
        return check_conditioning(fp) if check else fp
    if p is not None:
        raise ValueError("give either p or anisotropy (and tilt), not both")
    fp = fixed_point(star, anisotropy=anisotropy, tilt=tilt)
    if check and fp.anisotropy == 0.0:
        raise ValueError("anisotropy must be > 0: A = 0 is the isotropic "
                         "fixed point (D infinite, see p = 1)")
    return check_conditioning(fp) if check else fp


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
    P : ndarray, shape (6, len(z), len(x))
        Perturbations ``p_n(x, z)`` of all six chain densities (horizontal
        directions included).
    sigma_zz, sigma_xx, sigma_xz : ndarray, shape (len(z), len(x))
        Stress perturbation (Eq. stresstensor).
    error_estimate : ndarray, shape (len(z),)
        Estimated bound on ``max_x`` of the absolute error of the three stress
        components, relative to ``max_x |sigma_zz|`` at that depth (the max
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


class _Grid:
    """Spectral data on ``q_n = n h`` (n = 0..N-1), extended on demand."""

    __slots__ = ("h", "kappa", "B")

    def __init__(self, h, kappa0, B0):
        self.h = h
        self.kappa = kappa0[None]
        self.B = B0[None]


class ResponseSolver:
    """Cached spectral solver of the slab response to one load.

    Parameters
    ----------
    star : Star or str or float
    p : float, optional
        ``P1 > 1`` of the unsheared fixed line.
    load : GaussianLoad
    rtol : float, default 1e-6
        Target of :attr:`Response.error_estimate`, in ``[1e-12, 1e-1]``.
    anisotropy, tilt : float, optional
        A general fixed point ``P_n = exp(A cos(theta_n - alpha))`` instead
        of ``p`` (see :func:`dfcn.fixed_point`).

    Attributes
    ----------
    fixed_point : FixedPoint
    branches : SlowBranches
        Slopes ``c_j`` and diffusion constants ``D_j`` of the two peaks.
    force_z, force_x : float
        Total forces ``int sigma_zz dx``, ``int sigma_xz dx`` (exact, q = 0).

    Notes
    -----
    The eigen-data ``kappa_j(q)``, ``V(q) c(q)`` depend on the fixed point,
    the load and ``q`` only; they are kept per step ``h = 2^-k`` of the
    nested ladder and extended in ``q`` as needed, so a new depth (the app's
    slider) usually costs only exponentials and one transform.
    """

    def __init__(self, star, p=None, load=None, rtol=1e-6, *, anisotropy=None,
                 tilt=None):
        star = as_star(star)
        if not isinstance(load, GaussianLoad):
            raise ValueError(f"load must be a GaussianLoad; got {load!r}")
        self.rtol = real_scalar("rtol", rtol, low=_RTOL_RANGE[0],
                                high=_RTOL_RANGE[1])
        self.load = load
        self.amplitudes = load.top_amplitudes(star)
        self.fixed_point = fp = _fixed(star, p, anisotropy, tilt)
        self.star = star
        self.top = np.array(star.top)
        # Plain eig's absolute accuracy ~eps ||M|| in kappa costs a relative
        # ~z eps ||M|| in the field: polish only for the tightest tolerances.
        self._polish = self.rtol < _RTOL_POLISH
        self.branches = _slow_branches(fp)
        if np.any(self.branches.D <= 0):
            raise ValueError(
                "the slow branches of this fixed point grow with depth "
                f"(D = {self.branches.D}); need the dominant chains pointing "
                "down: p > 1, or tilt with |tilt| small enough")
        self._kappa0, self._B0 = self._zero_mode()
        w = np.stack([star.vz ** 2, star.vx * star.vz])
        fz, fx = (w @ self._B0.sum(axis=1)).real
        self.force_z, self.force_x = float(fz), float(fx)
        self._envelope_setup()
        self._grids = {}

    # -- spectral data ------------------------------------------------------

    def _modes(self, q):
        """kappa (nq, m) and B = V c (nq, 6, m) at nonzero q."""
        try:
            dm = decaying_modes(self.fixed_point, q, polish=self._polish)
        except ValueError as err:
            raise ValueError(f"{err}: the fixed point has no decaying "
                             "response for this star (check p / tilt)") from None
        V = dm.vectors
        g = self.load.transform(self.star, dm.q)
        c = np.linalg.solve(V[:, self.top, :], g[:, :, None])[:, :, 0]
        return dm.kappa, V * c[:, None, :]

    def _zero_mode(self):
        """Exact q = 0 data: null space of J plus the fast decaying modes."""
        fp, star = self.fixed_point, self.star
        m = len(star.top)
        op = fourier_operator(fp, [0.0])
        w, v = np.linalg.eig(op.M[0])
        scale = max(1.0, np.max(np.abs(w)))
        fast = np.flatnonzero(w.real < -1e-7 * scale)
        if fast.size != m - 2:
            raise ValueError("the fixed point has no decaying response for "
                             f"this star (found {fast.size} fast decaying "
                             f"modes at q = 0, expected {m - 2})")
        null = np.stack([fp.P * star.vz, fp.P * star.vx], axis=1)
        V = np.concatenate([null, op.lift[0] @ v[:, fast]], axis=1)
        kappa = np.concatenate([[0.0, 0.0], w[fast]]).astype(complex)
        c = np.linalg.solve(V[self.top], self.load.transform(star, [0.0])[0])
        return kappa, V * c[None, :]

    def _envelope_setup(self):
        """Coarse log grid for the rigorous envelope of |Q_n(q, z)|."""
        w = self.load.width
        q_hi = 2 * math.sqrt(720.0) / w        # g(q_hi) < 1e-312 g(0)
        self._qc = np.logspace(-4, math.log10(q_hi), 200)
        kappa, B = self._modes(self._qc)
        self._env_re = kappa.real                      # (nc, m)
        self._env_abs = np.abs(B)                      # (nc, 6, m)

    def _tail(self, z):
        """(1/pi) int_q^inf max_n sum_j |B_nj| e^{Re kappa_j z} dq, (nz, nc).

        Trapezoid on the coarse log grid, doubled for safety.
        """
        e = np.exp(self._env_re[None] * z[:, None, None])     # (nz, nc, m)
        env = np.einsum("cnm,zcm->zcn", self._env_abs, e).max(axis=2)
        dq = np.diff(self._qc)
        seg = 0.5 * (env[:, 1:] + env[:, :-1]) * dq
        tail = np.zeros_like(env)
        tail[:, :-1] = np.cumsum(seg[:, ::-1], axis=1)[:, ::-1]
        return 2.0 * tail / np.pi

    def _grid(self, k, n):
        """Spectral data on q = j 2^-k, j < n (computed or reused)."""
        g = self._grids.get(k)
        if g is None:
            g = self._grids[k] = _Grid(2.0 ** -k, self._kappa0, self._B0)
        have = g.kappa.shape[0]
        if n > have:
            # Other cached steps of the ladder share nodes with this one.
            new = np.arange(have, n)
            kappa = np.empty((new.size, g.kappa.shape[1]), complex)
            B = np.empty((new.size,) + g.B.shape[1:], complex)
            todo = np.ones(new.size, bool)
            for kk, gg in self._grids.items():
                if kk == k:
                    continue
                if kk > k:
                    j = new * 2 ** (kk - k)
                    ok = todo & (j < gg.kappa.shape[0])
                else:
                    r = 2 ** (k - kk)
                    j = new // r
                    ok = todo & (new % r == 0) & (j < gg.kappa.shape[0])
                kappa[ok] = gg.kappa[j[ok]]
                B[ok] = gg.B[j[ok]]
                todo &= ~ok
            if todo.any():
                kappa[todo], B[todo] = self._modes(new[todo] * g.h)
            g.kappa = np.concatenate([g.kappa, kappa])
            g.B = np.concatenate([g.B, B])
        return g.kappa[:n], g.B[:n]

    # -- quadrature plan ----------------------------------------------------

    def _support(self, z, tol):
        """Estimated x-interval [lo, hi] outside which |p| < tol (relative)."""
        c, D = self.branches
        L = math.log(10.0 / tol)
        # Gaussian peaks, the load width and an O(1) short-range margin; a
        # longer range (near p = 1) is found by the a posteriori check.
        spread = (np.sqrt(4 * D.max() * z * L) + self.load.width * math.sqrt(L)
                  + L)
        return c.min() * z - spread, c.max() * z + spread

    def _scale_guess(self, z, lo, hi):
        """A priori (under-)estimate of max |sigma_zz| at depth z."""
        f = max(abs(self.force_z), abs(self.force_x),
                1e-3 * np.abs(self.amplitudes).sum() * self.load.width)
        return f / (hi - lo + self.load.width)

    def _plan(self, z, xlo, xhi, tol_abs):
        """Ladder index k and node count n for each depth."""
        lo, hi = self._support(z, self.rtol)
        width = np.maximum(hi - xlo, xhi - lo)
        # Twice the alias-free window: the step-2h estimate must be clean too.
        k = np.ceil(np.log2(2 * width / (2 * np.pi))).astype(int)
        tail = self._tail(z)
        ok = tail <= 0.25 * tol_abs[:, None]
        first = np.where(ok.any(axis=1), ok.argmax(axis=1), self._qc.size - 1)
        qmax = self._qc[first]
        nodes = qmax * 2.0 ** k
        if np.any(nodes > _MAX_NODES):
            i = int(np.argmax(nodes))
            raise ValueError(
                f"x range [{xlo:g}, {xhi:g}] is too wide for depth z = "
                f"{z[i]:g}: an alias-free grid would need {nodes[i]:.3g} "
                f"wavenumbers (limit {_MAX_NODES:.0e}); ask for a narrower x "
                "range (the response there is supported in about "
                f"[{lo[i]:.4g}, {hi[i]:.4g}])")
        return k, qmax

    # -- evaluation ---------------------------------------------------------

    def evaluate(self, x, z):
        """The response at points ``x`` and depths ``z`` (see :func:`response`)."""
        x_in, z_in = x, z
        x = real_array("x", np.atleast_1d(x_in), ndim=1)
        z = real_array("z", np.atleast_1d(z_in), ndim=1, low=0.0,
                       allowed=">= 0 (depth below the loaded surface)")
        xlo, xhi = float(x.min()), float(x.max())
        lo, hi = self._support(z, self.rtol)
        tol_abs = 0.3 * self.rtol * self._scale_guess(z, lo, hi)
        k, qmax = self._plan(z, xlo, xhi, tol_abs)
        nz = z.size
        P = np.empty((6, nz, x.size))
        scale = np.zeros(nz)
        hstep = np.empty(nz)
        todo = np.arange(nz)
        alias = np.zeros(nz)
        trunc = np.zeros(nz)
        noise = np.zeros(nz)
        for _ in range(_MAX_HALVINGS + 2):
            if todo.size == 0:
                break
            for kk in np.unique(k[todo]):
                sel = todo[k[todo] == kk]
                out = self._evaluate_grid(x, z[sel], int(kk), qmax[sel])
                P[:, sel], alias[sel], trunc[sel], noise[sel], scale[sel] = out
                hstep[sel] = 2.0 ** -kk
            err = alias + trunc + noise
            target = self.rtol * scale
            bad = err > target
            # Truncation too large for the measured scale: longer q range.
            short = bad & (trunc > 0.5 * target) & (tol_abs > 0.3 * target)
            if short.any():
                tol_abs[short] = 0.3 * target[short]
                qmax[short] = np.maximum(qmax[short], self._plan(
                    z[short], xlo, xhi, tol_abs[short])[1])
            # Images too close: halve the step (unless rounding dominates the
            # difference p_h - p_2h, where a finer step cannot help).
            images = bad & (alias > 0.5 * target) & (alias > 4 * noise)
            k = np.where(images, k + 1, k)
            todo = np.flatnonzero((short | images) & (k <= self._kmax(qmax)))
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = np.where(scale > 0, err / np.where(scale > 0, scale, 1.0),
                           np.inf)
        sig = stress(self.star, P)
        # Scalar x or z drop their axis.
        iz = slice(None) if np.ndim(z_in) else 0
        ix = slice(None) if np.ndim(x_in) else 0
        return Response(
            x=x[ix], z=z[iz], P=P[:, iz, ix], sigma_zz=sig.sigma_zz[iz, ix],
            sigma_xx=sig.sigma_xx[iz, ix], sigma_xz=sig.sigma_xz[iz, ix],
            error_estimate=rel[iz], q_step=hstep[iz], q_max=qmax[iz],
            force_z=self.force_z, force_x=self.force_x,
            fixed_point=self.fixed_point, load=self.load)

    def _kmax(self, qmax):
        """Largest ladder index allowed by the node budget."""
        return np.floor(np.log2(_MAX_NODES / np.maximum(qmax, 1e-300)))

    def _evaluate_grid(self, x, z, k, qmax):
        """Fields; absolute alias, truncation and rounding estimates; scales.

        Grid step ``h = 2^-k``; ``qmax`` per depth.
        """
        h = 2.0 ** -k
        n = int(np.ceil(qmax.max() / h)) + 2
        n += n % 2                               # even: the 2h grid nests
        kappa, B = self._grid(k, n)
        lo, hi = self._support(z, self.rtol)
        probes = np.linspace(lo, hi, 97)         # (97, nz) support of each z
        uniform = _is_uniform(x)
        # Rounding of the sums (relative to sum |a|): phases q x, FFTs.
        # (the phases q x carry the rounding eps |x| of the points asked for).
        direct = _EPS * (2 * qmax.max() * np.abs(x).max()
                         + 16 * math.log2(n + x.size) + 16)
        P = np.empty((6, z.size, x.size))
        err_alias = np.empty(z.size)
        err_trunc = np.empty(z.size)
        err_noise = np.empty(z.size)
        scale = np.empty(z.size)
        per = max(1, _CHUNK // (6 * n))
        w_sig = np.stack([self.star.vz ** 2, self.star.vx ** 2,
                          self.star.vx * self.star.vz])
        for s in range(0, z.size, per):
            zz = z[s:s + per]
            # Q(q_j, z) for all nodes: (nzc, n, 6); weights of the trapezoid.
            Q = np.einsum("qnm,zqm->zqn", B, np.exp(kappa[None] * zz[:, None, None]))
            nodes = np.arange(n) * h
            cut = nodes[None, :] <= qmax[s:s + per, None] + h
            Q *= cut[:, :, None]
            a = Q * (h / np.pi)
            a[:, 0] *= 0.5
            a = np.moveaxis(a, 1, -1)                       # (nzc, 6, n)
            a2 = 2.0 * a[..., ::2]                          # step 2h
            l1 = np.abs(a).sum(axis=2).max(axis=1)          # (nzc,)
            f_h = _sum(a, h, x, uniform)
            f_2h = _sum(a2, 2 * h, x, uniform)
            P[:, s:s + per] = np.moveaxis(f_h, 1, 0)
            sig_h = np.einsum("sn,znx->zsx", w_sig, f_h)
            sig_2h = np.einsum("sn,znx->zsx", w_sig, f_2h)
            alias = np.abs(sig_h - sig_2h).max(axis=(1, 2))
            # Scale: max |sigma_zz| over x asked and over probes of support.
            pr = np.stack([_sum(a[i:i + 1], h, probes[:, s + i], True)[0]
                           for i in range(zz.size)])           # (nzc, 6, 97)
            szz_pr = np.einsum("n,znx->zx", w_sig[0], pr)
            scale[s:s + per] = np.maximum(np.abs(sig_h[:, 0]).max(axis=1),
                                          np.abs(szz_pr).max(axis=1))
            # Envelope tail beyond the cut-off and rounding.
            tail = self._tail(zz)
            idx = np.searchsorted(self._qc, qmax[s:s + per], side="right") - 1
            tr = tail[np.arange(zz.size), np.clip(idx, 0, self._qc.size - 1)]
            # Rounding: of the transform, and of V c where the eigenvectors
            # are nearly parallel (c large, cancelling).
            lb = np.einsum("qnm,zqm->zn", np.abs(B) * (h / np.pi),
                           np.exp(kappa.real[None] * zz[:, None, None])).max(axis=1)
            err_alias[s:s + per] = alias
            err_trunc[s:s + per] = tr
            err_noise[s:s + per] = direct * l1 + 100 * _EPS * lb
        return P, err_alias, err_trunc, err_noise, scale


def _is_uniform(x):
    """Whether ``x_j = x_0 + j dx`` to rounding (then chirp-z sums apply)."""
    if x.size < 16:
        return False
    dx = (x[-1] - x[0]) / (x.size - 1)
    grid = x[0] + np.arange(x.size) * dx
    return bool(dx > 0 and np.all(np.abs(x - grid)
                                  <= 4 * _EPS * np.abs(x).max()))


# 2 pi = _C1 + _C2 + _C3 (Cody-Waite): _C1 has 20 fractional bits (23 in
# all), so n * _C1 is exact for |n| < 2^30 (phases up to 6e9 rad); _C2 is
# the exact rest of fl(2 pi) and _C3 = 2 pi - fl(2 pi).
_C1 = math.ldexp(math.floor(math.ldexp(2 * math.pi, 20)), -20)
_C2 = 2 * math.pi - _C1
_C3 = 2.4492935982947064e-16


def _chirp(t, k):
    """``exp(i t k^2)`` for integers ``k``, accurate to rounding for any size
    of the phase: ``t k^2`` is formed exactly as a double-double (Dekker) and
    reduced modulo ``2 pi`` before the exponential."""
    K = (k.astype(float)) ** 2                       # exact below 2^53
    p, err = _two_product(t, K)
    nq = np.rint(p / (2 * math.pi))
    r = ((p - nq * _C1) - nq * _C2) - nq * _C3 + err
    return np.exp(1j * r)


def _czt_plan(theta, offset, n, m):
    """Chirps and kernel transform of :func:`_czt_sum`; small plans are
    cached (the app evaluates many depths on the same ``x`` and steps)."""
    if n + m <= 1 << 16:
        return _czt_plan_cached(theta, offset, n, m)
    return _czt_plan_build(theta, offset, n, m)


def _czt_plan_build(theta, offset, n, m):
    length = sp_fft.next_fast_len(n + m - 1, real=False)
    t = theta / 2
    # e^{i n offset}: the phase n * offset is the q x of the sum, formed
    # directly, so it carries only the rounding of x itself.
    pre = _chirp(t, np.arange(n)) * np.exp(1j * offset * np.arange(n))
    k = np.arange(length)
    k = np.where(k < m, k, k - length)               # lags -(n-1) .. m-1
    kernel = sp_fft.fft(np.conj(_chirp(t, k)))
    post = _chirp(t, np.arange(m))
    for arr in (pre, kernel, post):
        arr.flags.writeable = False
    return length, pre, kernel, post


_czt_plan_cached = lru_cache(maxsize=64)(_czt_plan_build)


def _czt_sum(a, theta, offset, m):
    """``sum_n a_n exp(i n (offset + j theta))`` for ``j < m`` (last axis).

    Bluestein: ``n j = (n^2 + j^2 - (j - n)^2) / 2`` turns the sum into a
    convolution, done by FFT; the chirps come from :func:`_chirp`, so the
    result is accurate to ``~ eps log(n + m) sum |a|`` however large the
    grid (``scipy.signal.czt`` loses ``~ eps theta (n + m)^2`` instead).
    """
    n = a.shape[-1]
    length, pre, kernel, post = _czt_plan(float(theta), float(offset), n, m)
    u = sp_fft.fft(a * pre, n=length, axis=-1)
    return sp_fft.ifft(u * kernel, axis=-1)[..., :m] * post


def _sum(a, h, x, uniform):
    """Re sum_j a_j exp(i j h x) along the last axis, evaluated at x.

    ``a`` has shape (..., n); returns (..., len(x)).  Uniform ``x``: one
    accurate chirp-z transform (:func:`_czt_sum`); otherwise (and for the
    rare grids whose chirp phases exceed the exact reduction of
    :func:`_chirp`) a direct sum, in blocks of ``x``.
    """
    n = a.shape[-1]
    if uniform:
        dx = (x[-1] - x[0]) / (x.size - 1)
        # The chirp reduction is exact while t k^2 / 2 pi < 2^30 (_chirp).
        if h * dx / 2 * (n + x.size) ** 2 < 2 * math.pi * 2.0 ** 29:
            return _czt_sum(a, h * dx, h * x[0], x.size).real
    out = np.empty(a.shape[:-1] + (x.size,))
    mb = max(1, 2_000_000 // max(n, 1))
    qn = h * np.arange(n)
    for j in range(0, x.size, mb):
        E = np.exp(1j * np.outer(qn, x[j:j + mb]))
        out[..., j:j + mb] = (a @ E).real
    return out


# ---------------------------------------------------------------------------
# Public functions
# ---------------------------------------------------------------------------

def response(star, p, load, x, z, rtol=1e-6, *, anisotropy=None, tilt=None):
    """Linear response of the semi-infinite slab to a Gaussian load.

    Parameters
    ----------
    star : Star or str or float
    p : float or None
        ``P1 > 1`` of the unsheared fixed line (``None`` with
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

    Returns
    -------
    Response

    Notes
    -----
    A thin wrapper over :class:`ResponseSolver` (build one to evaluate many
    depths without repeating eigen-solves).  See the module docstring for
    the method (Eq. linearh, Eq. responseform).
    """
    return ResponseSolver(star, p, load, rtol, anisotropy=anisotropy,
                          tilt=tilt).evaluate(x, z)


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
    sigma_zz, sigma_xx, sigma_xz : ndarray
        ``sigma = (2 / pi) (F_z cos t + F_x sin t) / r  e_r e_r`` with
        ``e_r = (x, z) / r``; for ``force_x = 0``
        ``sigma_zz = (2/pi) F z^3 / r^4``, ``sigma_xx = (2/pi) F x^2 z / r^4``,
        ``sigma_xz = (2/pi) F x z^2 / r^4`` (compression positive, the sign of
        ``sum vx vz P`` for chains pointing down-right at ``x > 0``).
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
    return radial * cz * cz, radial * cx * cx, radial * cx * cz


class AsymptoticResponse(NamedTuple):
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
    """
    fp = _fixed(star, p, anisotropy, tilt)
    c, D = _slow_branches(fp)
    fz = real_scalar("force_z", force_z)
    fx = real_scalar("force_x", force_x)
    x = real_array("x", np.atleast_1d(x), ndim=1)
    z = real_array("z", np.atleast_1d(z), ndim=1, low=0.0, low_open=True,
                   allowed="> 0")
    f = np.array([fx - c[1] * fz, c[0] * fz - fx]) / (c[0] - c[1])
    zz = z[:, None, None]
    G = np.exp(-(x[None, :, None] - c * zz) ** 2 / (4 * D * zz)) / np.sqrt(
        4 * np.pi * D * zz)
    return AsymptoticResponse(sigma_zz=G @ f, sigma_xx=G @ (c * c * f),
                              sigma_xz=G @ (c * f), c=c, D=D, weights=f)
