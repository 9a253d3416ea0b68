"""Independent mpmath references for the horizontal slab (Eq. hp13, solns).

The constants are found by ``mp.findroot`` on the plain forms of Eq. solns,
at a working precision that resolves ``exp(2 k gamma d)``:

* G > 2 (tanh / coth): the depth equation
  ``2 k gamma d = ln[(a - 1/s)(b - 1/s) / ((a - s)(b - s))]`` in the unknown
  ``t = ln|s - M|`` (only the factor ``M - s = -+exp(t)`` is written in terms
  of ``t``; every other factor is the plain expression at ``mp.dps`` digits),
  started from the float solution;
* G < 2 (tan): ``b = G/2 - g tan(k g (d - C))`` with
  ``C = atan((G/2 - a)/g)/(k g)``, in the unknown ``G``.

The profile is then the plain Eq. solns expression
``P1 = G/2 - gamma tanh(k gamma (z - C))`` (``coth``, ``+ g tan``) with ``C``
from ``P1(0) = a``, and ``P3 = G - P1``, at the same precision.
``dP1/dz = k (1 - P1 P3)`` (Eq. hp13) is returned too, for the conditioning
of a float ``z``.
"""

import mpmath as mp


def _k(G):
    return 2 * G / ((1 + G) * mp.sqrt(3))


def reference(a, b, d, z, branch, guess, *, dps=50):
    """``(G, C, P1, P3, dP1dz)``; the last three at the float depths ``z``.

    Parameters
    ----------
    a, b, d : float
        ``P1(0)``, ``P3(d)``, depth (converted exactly).
    z : sequence of float
    branch : {"tanh", "coth", "tan"}
    guess : float or (float, float)
        Starting value: ``ln|s - M|`` (tanh/coth) or ``(G, g)`` (tan),
        ``g = sqrt(1 - G^2/4)``.
    dps : int
        Working digits beyond ``2 log10(max(a, b, 1))`` (what ``P3 ~ 1/a``
        next to ``P1 ~ a`` costs in ``P3 = G - P1``).
    """
    a, b, d = mp.mpf(a), mp.mpf(b), mp.mpf(d)
    M = max(a, b)
    extra = 2 * int(mp.log10(max(M, 1))) + 2
    with mp.workdps(extra + dps):
        if branch in ("tanh", "coth"):
            sign = 1 if branch == "tanh" else -1

            def sM(t):                      # s - M, exactly in terms of t
                return sign * mp.exp(t)

            def f(t):
                s = M + sM(t)
                G = s + 1 / s
                gam = (s - 1 / s) / 2
                num = (a - 1 / s) * (b - 1 / s)
                fa = -sM(t) if a == M else a - s
                fb = -sM(t) if b == M else b - s
                return 2 * _k(G) * gam * d - mp.log(num / (fa * fb))

            t = mp.findroot(f, mp.mpf(guess),
                            tol=mp.mpf(10) ** (-(extra + dps - 8)))
            s = M + sM(t)
            G = s + 1 / s
            gam = (s - 1 / s) / 2
            k = _k(G)
            # C from P1(0) = a: atanh / acoth of (a - G/2)/gamma, written as
            # ln|(a - 1/s)/(a - s)| / 2 so that a - s = -(s - M) keeps its
            # digits when it is exponentially small.
            fa = -sM(t) if a == M else a - s
            C = mp.log(abs((a - 1 / s) / fa)) / (2 * k * gam)
            fun = mp.tanh if branch == "tanh" else mp.coth
            P1 = [G / 2 - gam * fun(k * gam * (mp.mpf(zi) - C)) for zi in z]
        else:
            # Unknown theta with G = 2 cos(theta), bracketed around the guess.
            def C_of(G):
                g = mp.sqrt(1 - G * G / 4)
                return mp.atan((G / 2 - a) / g) / (_k(G) * g)

            def f(th):
                G = 2 * mp.cos(th)
                g = mp.sin(th)
                return G / 2 - g * mp.tan(_k(G) * g * (d - C_of(G))) - b

            G0, g0 = guess
            th0 = mp.atan2(mp.mpf(g0), mp.mpf(G0) / 2)
            th = mp.findroot(f, (th0 * (1 - mp.mpf(10) ** -6),
                                 th0 * (1 + mp.mpf(10) ** -6)),
                             solver="pegasus", tol=mp.mpf(10) ** (-(dps - 8)))
            G = 2 * mp.cos(th)
            g = mp.sin(th)
            k = _k(G)
            C = C_of(G)
            P1 = [G / 2 + g * mp.tan(k * g * (mp.mpf(zi) - C)) for zi in z]
        P3 = [G - p for p in P1]
        dP1 = [_k(G) * (1 - p1 * p3) for p1, p3 in zip(P1, P3)]
        return G, C, P1, P3, dP1


def depth_for(a, b, G, *, dps=60):
    """The depth at which the solution through ``P1(0) = a`` has constant
    ``G`` and ``P3(d) = b`` (explicit: Eq. solns solved for d)."""
    with mp.workdps(dps):
        a, b, G = mp.mpf(a), mp.mpf(b), mp.mpf(G)
        u0, u1 = a - G / 2, G / 2 - b
        w = G * G / 4 - 1
        X, Y = u0 * u1 - w, u1 - u0
        k = _k(G)
        if w > 0:
            gam = mp.sqrt(w)
            return mp.atanh(gam * Y / X) / (k * gam)
        g = mp.sqrt(-w)
        return mp.atan2(g * Y, X) / (k * g)
