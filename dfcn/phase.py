"""The P1-P3 phase portrait of the horizontal slab (Sec. 3, Fig. traj).

For the horizontal star with symmetric loading ``G = P1 + P3`` is constant
(Eq. hp13), so every trajectory is a segment of a line of slope -1, and
``dP1/dz = k (1 - P1 P3)``: above the fixed line ``P1 P3 = 1`` ``P1``
decreases with depth (``P3`` increases), below it ``P1`` increases.  Lines
with ``G > 2`` cut the fixed line at ``(s, 1/s)`` and ``(1/s, s)``,
``s + 1/s = G``; trajectories cannot cross it, so those lines are split into
three trajectories there.  ``G = 2`` is the line tangent to the fixed line
at ``(1, 1)``; it is split there into two trajectories (the fixed point
``(1, 1)`` is approached like ``1/z``).

Where the starting point ``U = (P1(0), P3(0))`` can lie (Fig. traj(b))
---------------------------------------------------------------------
``P3(0)`` increases with the imposed ``P3(d) = b`` (the paper's argument),
so for a depth ``d`` the admissible starting points are exactly
``P3(0) >= y_min(P1(0); d)``, ``y_min`` being ``P3(0)`` of the solution with
``b = 0`` (:func:`dfcn.slab`).  Below the envelope (the tangent line
``2 - P1`` for ``P1 < 1``, the fixed line ``1/P1`` beyond) they form a
sliver of width ``~exp(-2 k gamma d)`` under the fixed line (``P1 > 1``,
type II) and ``~1/d`` under the tangent line (``P1 < 1``, type III); that
sliver is the paper's shaded band.  Above the envelope every point is
admissible (type I, and type II reflected): the line through ``U`` then
reaches the fixed point ``(1/s, s)`` at the bottom.  Note: the paper's
caption says the starting points "must lie in the vicinity of the fixed
line, or just below the tangent line"; the closed form shows that points
far above the fixed line are admissible too (e.g. ``P1(0) = 2``,
``P3(d) = 10``, ``d = 30`` starts at ``U = (2, 8.1)``), as its Fig. traj(a)
point ``A`` illustrates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._checks import real_scalar

__all__ = ["PhasePortrait", "phase_portrait"]


@dataclass(frozen=True)
class PhasePortrait:
    """Arrays for drawing Fig. traj directly.

    Attributes
    ----------
    p1_max, p3_max : float
        The window ``[0, p1_max] x [0, p3_max]``.
    depth : float
        Depth used for the admissible regions.
    fixed_line : ndarray, shape (2, n)
        ``(P1, P3)`` along ``P1 P3 = 1`` inside the window.
    tangent_line : ndarray, shape (2, 2)
        The ``G = 2`` line (tangent to the fixed line at ``(1, 1)``).
    trajectories : tuple of ndarray, each shape (2, n)
        Segments of the lines ``P1 + P3 = G`` between the window edges and
        the fixed points, as ``(P1, P3)`` rows.
    G : ndarray
        ``G`` of each trajectory.
    above : ndarray of bool
        Whether each trajectory lies above the fixed line (``P1`` decreasing
        with depth).
    arrows : ndarray, shape (4, n_arrows)
        ``(x0, y0, x1, y1)``: tail and head of one arrow per trajectory,
        pointing along the flow with increasing ``z``.
    regions : tuple of ndarray, each shape (2, n)
        Closed polygons ``(P1, P3)`` of the admissible starting points ``U``:
        ``regions[0]`` the sliver below the envelope (types II/III),
        ``regions[1]`` everything above it.
    region_names : tuple of str
    """

    p1_max: float
    p3_max: float
    depth: float
    fixed_line: np.ndarray
    tangent_line: np.ndarray
    trajectories: tuple
    G: np.ndarray
    above: np.ndarray
    arrows: np.ndarray
    regions: tuple
    region_names: tuple

    @staticmethod
    def trajectory(profile):
        """The trajectory ``(P1(z), P3(z))`` of a horizontal slab profile.

        Parameters
        ----------
        profile : SlabProfile
            From :func:`dfcn.slab` with the horizontal star.

        Returns
        -------
        ndarray, shape (2, nz)
        """
        if not profile.star.is_horizontal:
            raise ValueError("profile must be of the horizontal star (the "
                             "P1-P3 portrait is Fig. traj's); got "
                             f"{profile.star!r}")
        return np.stack([profile.P[1], profile.P[3]])


def _default_levels(g_max, most=40):
    """Levels ``step, 2 step, ... < g_max``: ``step = 0.5`` or the smallest
    1-2-5 step giving at most ``most`` levels."""
    step = 0.5
    if g_max / step > most:
        e = 10.0 ** np.floor(np.log10(g_max / most))
        step = next(m * e for m in (1.0, 2.0, 5.0, 10.0)
                    if g_max / (m * e) <= most)
    return np.arange(step, g_max, step)


def phase_portrait(*, p1_max=4.0, p3_max=4.0, G=None, depth=2.0,
                   n_fixed=200, n_region=160):
    """The phase portrait of Eq. hp13 in the ``P1``-``P3`` plane (Fig. traj).

    Parameters
    ----------
    p1_max, p3_max : float, keyword-only
        Window ``[0, p1_max] x [0, p3_max]`` (each in ``(1, 1e6]``, so the
        fixed point ``(1, 1)`` is inside).
    G : array_like, optional
        Values of ``P1 + P3`` of the trajectories drawn; default every 0.5
        up to ``p1_max + p3_max``, plus ``G = 2`` (for windows with
        ``p1_max + p3_max > 20`` a coarser step 1, 2 or 5 times a power of
        ten, so that at most 40 lines are drawn).
    depth : float, keyword-only
        Slab depth for the admissible regions (``> 0``); deeper slabs make
        the sliver thinner.
    n_fixed, n_region : int, keyword-only
        Points along the fixed line and along the region boundaries.

    Returns
    -------
    PhasePortrait

    Examples
    --------
    >>> pp = phase_portrait(n_fixed=50, n_region=40)
    >>> pp.p1_max, float(pp.G.max())
    (4.0, 7.5)
    """
    from .slab import slab

    p1_max = real_scalar("p1_max", p1_max, low=1.0, high=1e6, low_open=True,
                         allowed="in (1, 1e6]")
    p3_max = real_scalar("p3_max", p3_max, low=1.0, high=1e6, low_open=True,
                         allowed="in (1, 1e6]")
    depth = real_scalar("depth", depth, low=0.0, low_open=True,
                        allowed="> 0")
    for name, n in (("n_fixed", n_fixed), ("n_region", n_region)):
        if not isinstance(n, (int, np.integer)) or isinstance(n, bool) \
                or not 8 <= n <= 100000:
            raise ValueError(f"{name} must be an integer in [8, 100000]; "
                             f"got {n!r}")
    if G is None:
        G = np.union1d(_default_levels(p1_max + p3_max), [2.0])
    G = np.atleast_1d(np.asarray(G, dtype=float))
    if G.ndim != 1 or not np.all(np.isfinite(G)) or np.any(G <= 0.0):
        raise ValueError("G must be a 1-D array of finite values > 0")

    x = np.geomspace(1.0 / p3_max, p1_max, n_fixed)
    fixed_line = np.stack([x, 1.0 / x])

    trajs, Gs, above, arrows = [], [], [], []
    size = 0.035 * min(p1_max, p3_max)
    for g in G:
        lo, hi = max(0.0, g - p3_max), min(p1_max, g)
        if hi <= lo:
            continue
        cuts = [lo, hi]
        if g >= 2.0:
            disc = np.sqrt((g - 2.0) * (g + 2.0))
            s = 0.5 * (g + disc)
            cuts += [c for c in (1.0 / s, s) if lo < c < hi]
        cuts = np.unique(cuts)
        for x0, x1 in zip(cuts[:-1], cuts[1:]):
            xm = 0.5 * (x0 + x1)
            up = xm * (g - xm) > 1.0
            seg = np.array([[x0, x1], [g - x0, g - x1]])
            trajs.append(seg)
            Gs.append(g)
            above.append(up)
            h = min(size, 0.3 * (x1 - x0)) / np.sqrt(2.0)
            sgn = -1.0 if up else 1.0
            arrows.append([xm - sgn * h, g - xm + sgn * h,
                           xm + sgn * h, g - xm - sgn * h])
    arrows = np.array(arrows, dtype=float).T.reshape(4, -1)

    # Admissible starting points: P3(0) >= y_min(P1(0); depth), b = 0.
    a = np.linspace(0.0, p1_max, n_region)
    y_min = np.array([slab("horizontal", ai, 0.0, depth, z=[0.0]).P[3, 0]
                      for ai in a])
    # Envelope: the tangent line below (1, 1), the fixed line beyond it.
    env = np.where(a < 1.0, 2.0 - a, 1.0 / np.maximum(a, 1.0))
    env = np.clip(env, y_min, p3_max)
    y_lo = np.minimum(y_min, p3_max)
    sliver = np.concatenate([np.stack([a, y_lo]), np.stack([a, env])[:, ::-1]],
                            axis=1)
    upper = np.concatenate([np.stack([a, env]),
                            np.array([[p1_max, 0.0], [p3_max, p3_max]])],
                           axis=1)
    tangent = np.array([[max(0.0, 2.0 - p3_max), min(2.0, p1_max)],
                        [2.0 - max(0.0, 2.0 - p3_max),
                         2.0 - min(2.0, p1_max)]])
    return PhasePortrait(
        p1_max=p1_max, p3_max=p3_max, depth=depth, fixed_line=fixed_line,
        tangent_line=tangent, trajectories=tuple(trajs),
        G=np.array(Gs), above=np.array(above, dtype=bool), arrows=arrows,
        regions=(sliver, upper),
        region_names=("just below the fixed line (P1 > 1, type II) or the "
                      "tangent line P1 + P3 = 2 (P1 < 1, type III)",
                      "above the fixed line and the tangent line (type I)"))
