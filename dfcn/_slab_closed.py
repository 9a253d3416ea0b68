"""Closed forms of the horizontal symmetric slab (Eq. hp13, Eq. solns).

With ``P0 = P1`` entering at the top and ``P3 = P4`` at the bottom of the
horizontal star, ``G = P1 + P3`` is constant and
``dP1/dz = k (1 - P1 P3) = -dP3/dz``, ``k = 2 G / ((1 + G) sqrt 3)``
(Eq. hp13); its solutions are the tanh, coth and tan forms of Eq. solns and
their limits.  The linear theory (no fusion) of Sec. 3 is here too.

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
lower bound of the true error independent of how ``P`` was evaluated (it
is 0 for correct profiles).  It costs as much as the profile, so
it is computed on first access (as are the stresses); ``physical`` needs it
only when some density is negative (non-negative densities are physical
whatever the estimate), and then computes it at once.

Limits of positive data: ``a = b = 0`` has the zero solution for
``d <= sqrt(3)/2`` and, beyond it, the limit of ``a, b -> 0+``, a
self-sustained network with ``G > 0`` (``P = 0`` also solves the equations
there; it is the ``d < sqrt 3/2`` continuation).  Densities are capped at
``1e100`` so that no product can overflow.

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
from dataclasses import dataclass
from functools import cached_property
from typing import Any, NamedTuple, Optional

import numpy as np

from ._floats import EPS as _EPS, SMALLEST_NORMAL as _TINY, brent as _brent
from ._floats import product_minus_one as _product_minus_one
from ._floats import two_product as _two_product

__all__ = ["closed_form", "linear_closed", "K2", "LINEAR_THRESHOLD"]

_SQRT3 = math.sqrt(3.0)
_K2 = 4.0 / (3.0 * _SQRT3)          # k at G = 2
_LINEAR_THRESHOLD = _SQRT3 / 2.0
_BRENT = dict(xtol=1e-15, rtol=4 * _EPS, maxiter=500)     # log variables
_BRENT_ANGLE = dict(xtol=1e-300, rtol=4 * _EPS, maxiter=500)
K2 = _K2
LINEAR_THRESHOLD = _LINEAR_THRESHOLD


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

    def estimate(self, z, P):
        """Rounding bound of the densities ``P`` at ``z``, and of their
        ``sigma_zz = 3 (P1 + P3) / 2`` relative to its exact ``3 G / 2``
        (which cancels for deep slabs: ``G ~ -(a + b) sqrt(3) / (2 d)``).

        ``P1 = a + c z`` with ``c = 2 G / sqrt 3`` rounded to a few ulps
        (``G`` from the accurate resonance gap): ``|dP1| <= 8 eps (|a| +
        |c| z)``, ``P3`` likewise from the bottom, ``P2 = P1 + P3``.
        """
        c = abs(2.0 * self.G / _SQRT3)
        z = np.asarray(z, dtype=float)
        e1 = 8.0 * _EPS * (abs(self.a) + c * z)
        e3 = 8.0 * _EPS * (abs(self.b) + c * (self.d - z))
        e2 = e1 + e3 + _EPS * np.abs(P[2])
        floor = 1e-12 * float(np.max(np.abs(P))) + 1e-300
        rel = max(float(np.max(e / np.maximum(np.abs(P[n]), floor)))
                  for n, e in ((1, e1), (2, e2), (3, e3)))
        if self.G != 0.0:
            rel = max(rel, float(np.max(e1 + e3)) / abs(self.G))
        return max(rel, 8.0 * _EPS)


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
        if prior > 1e-6:
            prior = min(prior, self._pointwise(z, P))
        return max(prior, 4.0 * self._flow_defect(z, P, floor=0.25 * prior))

    def _pointwise(self, z, P):
        """The phase bound at the returned depths only (used where the
        uniform one, ``32 eps (1 + phase)``, says nothing).  The phase
        error ``eps x`` at a depth moves the smaller of ``P1, P3`` by at
        most ``eps (z + d) |P'|`` (``P' = k (1 - P1 P3)``, Eq. hp13; this
        also covers the shift of the transition by the rounding of ``G``),
        except where it is an entering density at its own face (exact); the
        larger is ``G`` minus the smaller."""
        G, d = self.G, self.D.d
        P1, P3 = P[1], P[3]
        with np.errstate(all="ignore"):
            shift = (z + d) * (_k(G) * np.abs(1.0 - P1 * P3))
            exact = np.where(P1 <= P3, z == 0.0, z == d)
            rel = np.where(exact, 0.0, shift) / np.minimum(P1, P3)
            if not np.all(np.isfinite(rel)):
                return self.error_estimate
            worst = float(np.max(rel, initial=0.0))
        return float(32.0 * _EPS * (1.0 + worst))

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




closed_form = _closed_form
linear_closed = _linear_closed
