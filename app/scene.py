"""What each view shows, the registry of views, and the controller.

The page is cut into *parts*: the fixed-point readout (always visible) and
the data of each view (tab); the response map has a second, cheap part, the
marker of the current depth.  Each :class:`Part` has

* a *key*: the tuple of the inputs it really depends on, derived from the
  :class:`~app.state.Explorer` (e.g. the rotation angle counts only for a
  rotated star, the load only through the directions entering at the top);
* a *compute* function ``compute(scene) -> PartData`` (columns for its
  named Bokeh ``ColumnDataSource`` s, readout strings, a message), calling
  the public dfcn API only;
* optionally a *slow* rule: ``slow(scene)`` says why computing it now may
  take long ("" if it will not); such a part runs in a killable child
  process (:mod:`app.work`) while the page keeps answering.

:data:`VIEWS` holds one :class:`View` record per tab (title, parts, the
controls it depends on, explanation, figures, preset): the page and the
controller loop over it, and a new view is one entry.

:class:`Scene` watches the state; on every change it recomputes the parts
of the visible view whose key changed, and nothing else.  A ``ValueError``
from dfcn (input outside the model) becomes the part's message; the plot is
cleared and the session goes on.
"""

from __future__ import annotations

import contextlib
import io
import logging
import math
import re
from collections import Counter, OrderedDict
from dataclasses import dataclass, field
from functools import lru_cache, partial
from typing import Callable, Mapping

import contourpy
import numpy as np

import dfcn
from dfcn.phase import phase_portrait
from dfcn.response import (GaussianLoad, ResponseSolver, asymptotic_response,
                           flamant)
from dfcn.slab import slab as slab_profile
from dfcn.spectrum import low_q, spectrum

from . import figures
from .state import CONTROLS, VIEW_NAMES, Explorer

__all__ = ["PartData", "Part", "View", "Scene", "PARTS", "VIEWS", "SOURCES",
           "star_of", "compute_part", "slab_is_numerical"]

log = logging.getLogger("dfcn.app")

#: Relative accuracy asked of the response solver.
RESPONSE_RTOL = 1e-6
#: Grid sizes.
N_Q = 400
N_X = 1001
N_MAP_X = 241
N_MAP_Z = 161
#: The paper's contour levels of Fig. hvcontour (sigma_zz, load of 2 eps).
HVCONTOUR_LEVELS = (-0.001, 0.0, 0.001, 0.005, 0.007, 0.01, 0.014, 0.02,
                    0.028, 0.04, 0.056, 0.08)
#: Time budget (seconds) of one slow part's solve.
SOLVE_BUDGET_S = 30.0


@dataclass(frozen=True)
class PartData:
    """What one part puts on the page.

    Attributes
    ----------
    sources : dict
        ``{source name: {column: 1-D array}}`` for the named
        ColumnDataSources of the part; absent or empty when the part
        failed (the page clears them).
    readouts : dict
        ``{label: text}`` shown next to the plot.
    message : str or None
        Shown instead of the plot's content when the part could not be
        computed.
    meta : dict
        Other display data (axis labels, contour lines, image geometry);
        ``busy`` marks a part still computing (its ``message`` says so).
    """

    sources: Mapping[str, Mapping[str, np.ndarray]] = field(default_factory=dict)
    readouts: Mapping[str, str] = field(default_factory=dict)
    message: str | None = None
    meta: Mapping[str, object] = field(default_factory=dict)


@dataclass(frozen=True)
class Part:
    """One piece of the page computed as a unit.

    Attributes
    ----------
    name : str
    view : str or None
        The tab it belongs to (None: always visible).
    key : callable
        ``key(state) -> tuple`` of what it depends on.
    compute : callable
        ``compute(scene) -> PartData``.
    sources : dict
        ``{source name: column names}`` of its ColumnDataSources.
    slow : callable or None
        ``slow(scene) -> str``: why computing it now may take long ("" if
        it will not); None: never slow.
    canvas_readouts : bool
        Readouts drawn on the plot's canvas (views driven by live sliders:
        an HTML pane costs the browser a style recalculation per change).
    preview : callable or None
        ``preview(scene) -> PartData``: a cheap, coarser answer drawn at
        once while a slow part computes.
    """

    name: str
    view: str | None
    key: Callable
    compute: Callable
    sources: Mapping[str, tuple] = field(default_factory=dict)
    slow: Callable | None = None
    canvas_readouts: bool = False
    preview: Callable | None = None


@dataclass(frozen=True)
class View:
    """One tab of the page.

    Attributes
    ----------
    name, title : str
    parts : tuple of Part
    controls : tuple of str
        The controls (:data:`app.state.CONTROLS`) it depends on; the page
        opens the sidebar cards holding them.
    explanation : (str, str)
        Two lines of plain explanation, and the equations.
    figures : type
        The class of :mod:`app.figures` drawing it.
    preset : str
        The figure preset (:data:`app.state.FIGURE_PRESETS`) showing it
        best.
    """

    name: str
    title: str
    parts: tuple
    controls: tuple
    explanation: tuple
    figures: type
    preset: str


# -- what the app needs from the solver (adapters) ---------------------------

@lru_cache(maxsize=64)
def _star(spec):
    return dfcn.Star(spec)


def star_of(state):
    """The :class:`dfcn.Star` of the state (ValueError if invalid)."""
    return _star(state.star_spec)


def _lowq_cd(lq):
    """``(c, D)`` tuples of the two slow branches (Eq. kab)."""
    return (lq.c_plus, lq.c_minus), (lq.D_plus, lq.D_minus)


def slab_is_numerical(star, top, bottom):
    """Whether :func:`dfcn.slab` solves this slab numerically (seconds)
    rather than in closed form (the horizontal star with ``P0 = P1`` at
    the top and ``P3 = P4`` at the bottom, Eq. solns).  Mirrors
    ``dfcn.slab``'s own choice; the slab solver will expose it."""
    return not (star.is_horizontal and top.get(0) == top.get(1)
                and bottom.get(3) == bottom.get(4))


# -- keys: what each part depends on ----------------------------------------

def _star_key(s: Explorer):
    return ("rotated", float(s.phi_deg)) if s.orientation == "rotated" \
        else (s.orientation,)


def _star_or_none(s):
    try:
        return _star(s.star_spec)
    except ValueError:
        return None


def _fixed_key(s):
    return _star_key(s) + (float(s.p), float(s.tilt_deg))


def _load_key(s):
    star = _star_or_none(s)
    top = star.top if star is not None else ()
    amps = s.amplitudes_all
    return (tuple((n, amps[n]) for n in top), float(s.width))


def _slab_key(s):
    star = _star_or_none(s)
    bcs = s.boundary_all
    faces = ((), ()) if star is None else (star.top, star.bottom)
    return (tuple((n, bcs[n]) for n in faces[0]),
            tuple((n, bcs[n]) for n in faces[1]), float(s.slab_depth))


def _slow_slab(scene):
    star = _star_or_none(scene.state)
    if star is None:
        return ""
    top, bottom = scene.faces()
    if slab_is_numerical(star, top, bottom):
        return "numerical boundary-value problem"
    return ""


def _never_raising(rule):
    """A slow rule that answers "" where the input is bad: the part's
    compute then says why on the page."""
    def safe(scene):
        try:
            return rule(scene)
        except Exception:  # noqa: BLE001 - reported by the compute
            return ""
    safe.__doc__, safe.__name__ = rule.__doc__, rule.__name__
    return safe


@_never_raising
def _slow_response(scene):
    """The response at one depth: the solver's cost hint for the points
    drawn (a new depth costs one evaluation from the cached spectral
    data)."""
    z = float(scene.state.z)
    ev = scene.solver()
    lo, hi = scene.window_guess(z)
    hint = ev.cost(np.linspace(lo, hi, N_X), z)
    return hint.reason if hint.slow else ""


@_never_raising
def _slow_map(scene):
    """The map: slow when its window (the extent at the largest depth) is
    not known and costly to find, or when the solver says the grid is."""
    zmax = float(scene.state.map_depth)
    if not (zmax > 0):
        return ""
    ev = scene.solver()
    if ev.graded and not ev.has_extent(zmax):
        return ("near p = 1 the window of the map (where |σzz| ≥ "
                f"{WINDOW_FRACTION:g} of its peak) needs the graded "
                "wavenumber rule")
    lo, hi = _margin(*_extent_window(ev.extent(zmax)))
    hint = ev.cost(np.linspace(lo, hi, N_MAP_X),
                   np.linspace(0.0, zmax, N_MAP_Z))
    return hint.reason if hint.slow else ""


class _LRU:
    """A tiny per-session cache (bounded: memory must not grow with use)."""

    def __init__(self, maxsize):
        self.maxsize = maxsize
        self._d = OrderedDict()

    def get(self, key, make):
        if key in self._d:
            self._d.move_to_end(key)
            return self._d[key]
        value = self._d[key] = make()
        if len(self._d) > self.maxsize:
            self._d.popitem(last=False)
        return value

    def put(self, key, value):
        self._d[key] = value
        self._d.move_to_end(key)
        if len(self._d) > self.maxsize:
            self._d.popitem(last=False)


def _fmt(x, digits=6):
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    x = float(x)
    if not math.isfinite(x):
        return str(x)
    if x != 0.0 and abs(x) < 1e-13:
        return "0"                      # rounding noise (a force of 1e-18)
    return f"{x:.{digits}g}"


_REPR = re.compile(r"np\.(?:float|int|complex)\d*\(([^()]*)\)")


def _plain(text):
    """A message without Python reprs (``np.float64(-1.0)`` -> ``-1.0``)."""
    return _REPR.sub(r"\1", str(text))


class Scene:
    """Recompute the visible parts whose inputs changed, and render them.

    Parameters
    ----------
    state : Explorer
        The session's state.
    render : callable, optional
        ``render(part_name, PartData)`` puts a part on the page.
    hold : callable, optional
        Returns a context manager within which all renders of one change
        are sent to the browser as one message (``panel.io.hold``).
    jobs : app.work.Jobs, optional
        Where *slow* parts are computed (a killable child process each; a
        new input kills the solve it supersedes).  Without it everything is
        computed in line.
    defer : callable, optional
        ``defer(fn)`` runs ``fn()`` on the server's event loop (with the
        document locked); needed with ``jobs``.

    Attributes
    ----------
    calls : collections.Counter
        How often each part has been computed here (the tests count them).
    """

    def __init__(self, state, render=None, *, hold=None, jobs=None,
                 defer=None):
        self.state = state
        self._render = render or (lambda name, data: None)
        self._hold = hold or contextlib.nullcontext
        self._jobs = jobs
        self._defer = defer
        self.calls = Counter()
        self.refreshes = 0
        self.current = {}       # part name -> PartData on the page
        self._keys = {}         # part name -> key of what is on the page
        self._fixed = _LRU(16)
        self._solvers = _LRU(4)
        self._slabs = _LRU(8)
        self._portraits = _LRU(2)
        state.param.watch(self._on_change, list(CONTROLS))

    # -- control -----------------------------------------------------------
    def _on_change(self, *events):
        self.refresh()

    def visible_parts(self):
        view = self.state.view
        return [n for n, p in PARTS.items() if p.view in (None, view)]

    def refresh(self):
        """Bring every visible part up to date with the state."""
        todo = []
        for name in self.visible_parts():
            key = PARTS[name].key(self.state)
            if self._keys.get(name) != key:
                todo.append((name, key))
        self.refreshes += 1
        with self._hold():
            for name, key in todo:
                self._keys[name] = key
                slow = PARTS[name].slow
                why = slow(self) if slow and self._jobs is not None else ""
                if why:
                    preview = PARTS[name].preview
                    if preview is not None:
                        data = self.compute(name, preview)
                        if data.message is None:
                            self.current[name] = data
                            self._render(name, data)
                    self._submit(name, key, why)
                    continue
                if self._jobs is not None:
                    self._jobs.cancel(name)     # superseded by this answer
                data = self.compute(name)
                self.current[name] = data
                self._render(name, data)
            self._render_sync()

    def _render_sync(self):
        self._render("_sync", PartData(
            sources={"sync": {"n": np.array([self.refreshes])}}))

    def _submit(self, name, key, why):
        later = (lambda fn: self._defer(fn))
        self._jobs.submit(
            name, compute_part, self.state.controls(), name,
            budget_s=SOLVE_BUDGET_S,
            on_done=lambda out: later(partial(self._finish, name, key, out)),
            on_progress=lambda f, m: later(partial(self._progress, name, key,
                                                   why, f, m)))
        self._render(name, _busy(why))

    def _progress(self, name, key, why, fraction, message):
        if self._keys.get(name) == key and self.busy(name):
            self._render(name, _busy(why, fraction, message))

    def busy(self, name=None):
        """Parts (or whether part ``name``) still computing in a job."""
        if self._jobs is None:
            return [] if name is None else False
        return self._jobs.running(name)

    def cancel(self, view=None):
        """Stop the slow solves of ``view`` (default: visible); the plot
        says so and a new input solves again."""
        view = view or self.state.view
        with self._hold():
            for name, part in PARTS.items():
                if part.view == view and self.busy(name):
                    self._jobs.cancel(name)
                    data = PartData(message=(
                        "Cancelled: no solution is drawn. Change a control "
                        "to solve again."))
                    self.current[name] = data
                    self._render(name, data)
            self.refreshes += 1
            self._render_sync()

    def _finish(self, name, key, outcome):
        """Render a slow part computed in a job (on the event loop)."""
        if self._keys.get(name) != key:
            return                              # superseded meanwhile
        if outcome.status == "done":
            data, solvers = outcome.value
            for k, ev in solvers.items():     # reused by the next depth
                self._solvers.put(k, ev)
        else:
            data = PartData(message=(
                f"No solution drawn: the solve was {outcome.message}. "
                "Try other values (a shallower slab, densities closer "
                "to the fixed point)."))
        self.refreshes += 1
        with self._hold():
            self.current[name] = data
            self._render(name, data)
            self._render_sync()

    def compute(self, name, fn=None):
        """Compute part ``name`` (counted in :attr:`calls`), never raising
        (``fn``: another compute function of it, e.g. its preview)."""
        self.calls[name] += 1
        try:
            return (fn or PARTS[name].compute)(self)
        except ValueError as exc:
            return PartData(message=f"Outside the model: {_plain(exc)}")
        except MemoryError:
            return PartData(message="Stopped: this solve needs more memory "
                                    "than one page may use.")
        except Exception as exc:  # never a traceback for user input
            log.warning("%s view failed for %s: %s: %s", name,
                        self.state.controls(), type(exc).__name__, exc)
            return PartData(message=f"The solver failed here "
                                    f"({type(exc).__name__}: "
                                    f"{_plain(exc)}).")

    # -- shared solver objects ---------------------------------------------
    def star(self):
        return _star(self.state.star_spec)

    def faces(self):
        """``(top, bottom)``: the slab's entering densities by direction."""
        star = self.star()
        bcs = self.state.boundary_all
        return ({n: bcs[n] for n in star.top},
                {n: bcs[n] for n in star.bottom})

    def fixed(self):
        """``(star, FixedPoint, kwargs)``; kwargs select it in dfcn calls."""
        return self._fixed.get(_fixed_key(self.state), self._make_fixed)

    def _make_fixed(self):
        s = self.state
        star = self.star()
        fp = dfcn.fixed_point(star, s.p)
        if s.tilt_deg == 0.0:
            return star, fp, {"p": float(s.p)}
        fp = dfcn.fixed_point(star, anisotropy=fp.anisotropy,
                              tilt=fp.tilt + math.radians(s.tilt_deg))
        return star, fp, {"p": None, "anisotropy": fp.anisotropy,
                          "tilt": fp.tilt}

    def low_q(self):
        star, fp, kw = self.fixed()
        kw = dict(kw)
        p = kw.pop("p", None)
        return low_q(star, p, **kw)

    def load(self):
        star = self.star()
        amps = self.state.amplitudes_all
        return GaussianLoad({n: amps[n] for n in star.top},
                            float(self.state.width))

    def solver(self):
        s = self.state
        key = _fixed_key(s) + _load_key(s)
        return self._solvers.get(key, self._make_solver)

    def has_solver(self):
        """Whether the response solver of the current scene is cached."""
        return _fixed_key(self.state) + _load_key(self.state) in \
            self._solvers._d

    def _make_solver(self):
        star, fp, kw = self.fixed()
        return _ResponseEvaluator(star, dict(kw), self.load())

    def slab(self):
        s = self.state
        return self._slabs.get(_star_key(s) + _slab_key(s), self._make_slab)

    def _make_slab(self):
        top, bottom = self.faces()
        return slab_profile(self.star(), top, bottom,
                            float(self.state.slab_depth))

    def window_guess(self, z):
        """``(lo, hi)``: a first x window for the response at depth ``z``
        (before its extent is known): the window known at this depth (an
        extent, or one found from samples), else the nearest known one
        scaled to ``z`` (of this solver, else of the last one used), else a
        window of a few depths and load widths."""
        ev = self.solver()
        known = ev.nearest_window(z)
        # A new fixed point or load: the window of the last one (a drag
        # changes them a little), corrected from the samples.
        for other in reversed(list(self._solvers._d.values())):
            if known is not None:
                break
            if other is not ev:
                known = other.nearest_window(z)
        w = abs(float(self.state.width))
        if known is not None:
            zr, lo, hi = known
            if zr == z:
                return _margin(lo, hi)
            if zr > 0:
                f = z / zr
                return _margin(min(f * lo, -2 * w), max(f * hi, 2 * w))
        half = 3.0 * z + 2.0 * w + 1.0
        return -half, half

    def csv(self, view=None):
        """CSV text of the data on screen in ``view`` (default: visible).

        The header lines (``# ...``) give every control of the scene; then
        one table per source of the view's parts.
        """
        view = view or self.state.view
        out = io.StringIO()
        out.write(f"# dfcn explorer: {VIEWS[view].title}\n")
        out.write(f"# dfcn {getattr(dfcn, '__version__', '?')}\n")
        for c, v in self.state.controls().items():
            out.write(f"# {c} = {v}\n")
        fixed = self.current.get("fixed")
        if fixed is not None:
            for k, v in fixed.readouts.items():
                out.write(f"# {k}: {v}\n")
        for part in VIEWS[view].parts:
            data = self.current.get(part.name)
            if data is None:
                continue
            for k, v in data.readouts.items():
                out.write(f"# {k}: {v}\n")
            if data.message:
                out.write(f"# message: {data.message}\n")
            for src, cols in data.sources.items():
                _write_table(out, src, cols)
            if part.name == "map" and data.message is None:
                _write_map(out, data)
        return out.getvalue()


def _busy(why, fraction=None, message=""):
    done = "" if fraction is None else f" {100 * fraction:.0f}%"
    more = f" {message}" if message else ""
    return PartData(message=f"Solving…{done} ({why}; the page stays live)"
                            f"{more}", meta={"busy": True})


def compute_part(controls, name, progress=None):
    """Part ``name`` of the scene ``controls`` (run in a job's process).

    Returns ``(PartData, solvers)``: the response solvers it built (keyed
    as in the scene's cache) go back to the session, which reuses them.
    """
    scene = Scene(Explorer(**controls))
    data = scene.compute(name)
    return data, dict(scene._solvers._d)


# -- the parts ------------------------------------------------------------
def _compute_fixed(scene):
    star, fp, kw = scene.fixed()
    phi = scene.state.phi_deg
    name = f"rotated, φ = {_fmt(phi, 4).replace('-', '−')}°" \
        if scene.state.orientation == "rotated" else star.name
    ro = {"star": name,
          **({"fixed point": "p = 1, the isotropic point (A = 0)"}
             if fp.anisotropy == 0.0 else {}),
          "P0..P5": ", ".join(_fmt(v, 5) for v in fp.P),
          "anisotropy A, tilt α": f"{_fmt(fp.anisotropy, 5)}, "
                                  f"{_fmt(math.degrees(fp.tilt), 5)}°"}
    try:
        lq = scene.low_q()
        c, D = _lowq_cd(lq)
        # One value for the symmetric stars; (plus, minus) otherwise.
        ro["D"] = ", ".join(dict.fromkeys(_fmt(v) for v in D))
        ro["c"] = ", ".join(dict.fromkeys(_fmt(v) for v in c))
    except ValueError as exc:
        ro["D, c"] = f"— ({_plain(exc)})"
    if kw.get("p") is not None:
        nu1, nu2 = dfcn.poisson_ratios(star, kw["p"])
        ro["ν1, ν2"] = f"{_fmt(nu1)}, {_fmt(nu2)}"
    else:
        ro["ν1, ν2"] = "— (defined on the unsheared line, tilt 0)"
    return PartData(readouts=ro)


def _compute_spectrum(scene):
    s = scene.state
    star, fp, kw = scene.fixed()
    kw = dict(kw)
    p = kw.pop("p", None)
    if s.q_scale == "log":
        q = np.logspace(math.log10(s.q_max) - 7, math.log10(s.q_max), N_Q)
    else:
        q = np.linspace(0.0, s.q_max, N_Q)
    kappa = np.asarray(spectrum(star, p, q, **kw))
    k = kappa.shape[1]
    log = s.q_scale == "log"
    # On log axes the same columns hold |Re kappa| and |Im kappa|.
    shown = (lambda v: np.where(np.abs(v) > 0, np.abs(v), np.nan)) \
        if log else (lambda v: v)
    cols = {"q": q}
    for j in range(6):
        kj = kappa[:, j] if j < k else np.full(len(q), np.nan + 0j)
        re, im = kj.real, kj.imag
        dec = re <= 0.0
        cols[f"re_dec_{j}"] = shown(np.where(dec, re, np.nan))
        cols[f"re_grow_{j}"] = shown(np.where(dec, np.nan, re))
        cols[f"im_dec_{j}"] = shown(np.where(dec, im, np.nan))
        cols[f"im_grow_{j}"] = shown(np.where(dec, np.nan, im))
    ro = {"branches": f"{k} ({int(np.sum(kappa[-1].real < 0))} decaying "
                      f"at q = {_fmt(q[-1], 3)})"}
    lowq = {"q": q[:0], "re": q[:0], "im_p": q[:0], "im_m": q[:0]}
    try:
        c, D = _lowq_cd(scene.low_q())
        # The low-q form, drawn where it stays within the plot.
        re_dec = kappa.real[kappa.real <= 0]
        floor = 1.5 * np.max(-re_dec) if re_dec.size else 1.0
        qq = q[max(D) * q ** 2 <= floor] if max(D) > 0 else q
        lowq = {"q": qq, "re": shown(-D[0] * qq ** 2),
                "im_p": shown(c[0] * qq),
                "im_m": np.full(qq.size, np.nan) if log else -c[-1] * qq}
        ro["low q"] = ("κ ≈ −D q² ± i c q, D = "
                       + ", ".join(dict.fromkeys(map(_fmt, D)))
                       + ", c = " + ", ".join(dict.fromkeys(map(_fmt, c))))
    except ValueError as exc:
        ro["low q"] = f"— ({_plain(exc)})"
    return PartData(sources={"spectrum": cols, "spectrum_lowq": lowq},
                    readouts=ro, meta={"k": k})


def _compute_response(scene):
    s = scene.state
    z = float(s.z)
    star, fp, kw = scene.fixed()
    ev = scene.solver()
    x, r, note = _sampled_response(scene, ev, z)
    szz, sxx, sxz = (np.asarray(a).reshape(-1) for a in
                     (r.sigma_zz, r.sigma_xx, r.sigma_xz))
    fz, fx = ev.force_z, ev.force_x
    ro = {"applied load": _load_text(scene),
          "error estimate": _fmt(float(np.max(r.error_estimate)), 3)
          + " (largest over the points drawn)",
          "total force (Fz, Fx)": f"{_fmt(fz)}, {_fmt(fx)}"}
    ro.update(note)
    fl = asym = np.full_like(x, np.nan)
    if z > 0:
        fl = np.asarray(flamant(x, z, fz, force_x=fx)[0])
        if ev.isotropic:
            ro["Flamant"] = (
                "σ = 0: at the isotropic point the net force is 0 "
                "(the core's force is balanced by the algebraic tails)")
            ro["two-Gaussian asymptote"] = (
                "not drawn: it does not exist at the isotropic point "
                "(no slow pair κ ≈ −D q² ± i c q: κ = −|q|)")
        else:
            try:
                asym = np.asarray(ev.asymptote(x, z).sigma_zz).reshape(-1)
            except ValueError as exc:
                ro["two-Gaussian asymptote"] = f"— ({_plain(exc)})"
    if s.response_scale == "scaled" and z > 0:
        f = math.sqrt(z)
        xs = x / z
        cols = {"x": xs, "szz": f * szz, "sxx": f * sxx, "sxz": f * sxz,
                "flamant": f * fl, "asym": f * asym}
        labels = ("x / z", "√z · σ")
    else:
        cols = {"x": x, "szz": szz, "sxx": sxx, "sxz": sxz,
                "flamant": fl, "asym": asym}
        labels = ("x", "σ")
    return PartData(sources={"response": cols}, readouts=ro,
                    meta={"labels": labels, "asymptote": not ev.isotropic})


#: Points across each peak when the window's grid is too coarse for it.
N_PEAK = 401
#: The window of the response and of the map holds every x where
#: |sigma_zz| >= this fraction of its peak (``ResponseSolver.extent``).
WINDOW_FRACTION = 1e-2
#: Margin added on each side of that window (a fraction of its width).
WINDOW_MARGIN = 0.15


def _extent_window(e):
    return e.lo, e.hi


def _margin(lo, hi):
    m = WINDOW_MARGIN * (hi - lo)
    return lo - m, hi + m


def _window_text(lo, hi, e=None, tail_range=None, x=None, szz=None):
    """Readouts of the window and of the slow tail outside it (from the
    extent ``e``, else from the samples ``x, szz`` drawn)."""
    ro = {"window": (f"{_fmt(lo, 3)} ≤ x ≤ {_fmt(hi, 3)}: every x where "
                     f"|σzz| ≥ {100 * WINDOW_FRACTION:g}% of its peak")}
    tail = []
    if e is not None:
        tail.append(f"outside, at most {_fmt(100 * e.tail, 2)}% of the peak "
                    f"(at x = {_fmt(e.tail_x, 3)}; sampled to "
                    f"{_fmt(e.tail_reach, 3)} beyond)")
    elif x is not None:
        a = np.abs(np.asarray(szz).reshape(-1))
        out = (x < lo) | (x > hi)
        if out.any() and a.max() > 0:
            rel = 100 * a[out].max() / a.max()
            tail.append(f"outside, at most {_fmt(rel, 2)}% of the peak in "
                        "the margin drawn")
    rng = e.tail_range if e is not None else tail_range
    if rng is not None:
        tail.append("algebraic at the isotropic point" if math.isinf(rng)
                    else f"range D/c = {_fmt(rng, 3)}")
    if tail:
        ro["slow tail"] = "; ".join(tail)
    return ro


def _window_from_data(ev, z, lo, hi, n=N_X):
    """Sample the response at depth ``z`` on ``n`` points, choosing the
    window from the samples: widened while |sigma_zz| at an edge is above
    ``WINDOW_FRACTION`` of the peak, narrowed (once) to the samples'
    extent when far wider.  Near p = 1, where the solver's full extent
    (with its tail probe far out) costs several evaluations, this keeps a
    depth change to one or two.  Returns ``(x, response, (lo, hi))``."""
    for attempt in range(8):
        x = np.linspace(lo, hi, n)
        r = ev(x, z)
        a = np.abs(np.asarray(r.sigma_zz).reshape(-1))
        peak = float(a.max())
        big = np.flatnonzero(a >= WINDOW_FRACTION * peak) if peak > 0 \
            else np.zeros(0, int)
        if not big.size:
            return x, r, (lo, hi)
        if (big[0] == 0 or big[-1] == x.size - 1) and attempt < 7:
            mid, half = 0.5 * (lo + hi), hi - lo
            lo, hi = mid - half, mid + half
            continue
        elo = float(x[max(big[0] - 1, 0)])
        ehi = float(x[min(big[-1] + 1, x.size - 1)])
        nlo, nhi = _margin(elo, ehi)
        if nhi - nlo < 0.6 * (hi - lo) and attempt < 7:
            lo, hi = nlo, nhi
            # the edges of the narrowed window were measured below the
            # fraction: one more evaluation draws it
            x = np.linspace(lo, hi, n)
            return x, ev(x, z), (elo, ehi)
        return x, r, (elo, ehi)
    return x, r, (lo, hi)  # pragma: no cover - the loop returns


def _sampled_response(scene, ev, z):
    """x and the response evaluated there, resolving what is computed.

    The window is the field's own extent (:meth:`ResponseSolver.extent`:
    every x where |sigma_zz| >= ``WINDOW_FRACTION`` of its peak) with a
    margin; near p = 1 (the solver's graded rule) an uncached extent is
    found from the samples drawn instead (:func:`_window_from_data`).
    Where the window's uniform grid is coarse for a peak (deep: two narrow
    peaks at x = -c_+- z, Eq. kab) a fine uniform grid across each peak is
    added: the solver evaluates uniform grids fast, so the curve is a union
    of uniform pieces.  Returns ``(x, response, note)``.
    """
    if not ev.graded or ev.has_extent(z):
        e = ev.extent(z)
        lo, hi = _margin(*_extent_window(e))
        x0 = np.linspace(lo, hi, N_X)
        r = ev(x0, z)
        note = _window_text(e.lo, e.hi, e)
    else:
        x0, r, (elo, ehi) = _window_from_data(ev, z, *scene.window_guess(z))
        ev.remember_window(z, elo, ehi)
        note = _window_text(elo, ehi, tail_range=ev.tail_range(), x=x0,
                            szz=r.sigma_zz)
    pieces = [x0]
    step = x0[1] - x0[0]
    try:
        (c_plus, c_minus), (D_plus, D_minus) = _lowq_cd(scene.low_q())
    except ValueError:
        centres = []
    else:
        w = abs(float(scene.state.width))
        centres = [(-c_plus * z, math.sqrt(2 * abs(D_plus) * z) + w),
                   (c_minus * z, math.sqrt(2 * abs(D_minus) * z) + w)]
    for centre, width in centres:
        if z > 0 and step > width / 10 and x0[0] < centre < x0[-1]:
            pieces.append(np.linspace(centre - 6 * width, centre + 6 * width,
                                      N_PEAK))
    if len(pieces) == 1:
        return x0, r, note
    parts = [r] + [ev(xp, z) for xp in pieces[1:]]
    x = np.concatenate(pieces)
    order = np.argsort(x, kind="stable")
    keep = order[np.concatenate([[True], np.diff(x[order]) > 0])]
    r = _Sampled(x[keep], *(np.concatenate(
        [np.asarray(getattr(p, f)).reshape(-1) for p in parts])[keep]
        for f in ("sigma_zz", "sigma_xx", "sigma_xz")),
        max(float(np.max(p.error_estimate)) for p in parts))
    return r.x, r, note


@dataclass(frozen=True)
class _Sampled:
    """A response sampled on a union of uniform grids."""

    x: np.ndarray
    sigma_zz: np.ndarray
    sigma_xx: np.ndarray
    sigma_xz: np.ndarray
    error_estimate: float


def _map_depth(scene):
    zmax = float(scene.state.map_depth)
    if not (zmax > 0):
        raise ValueError(f"map depth must be > 0; got {zmax!r}")
    return zmax


def _compute_map(scene):
    zmax = _map_depth(scene)
    e = scene.solver().extent(zmax)
    return _map_on(scene, zmax, _margin(*_extent_window(e)), N_MAP_X,
                   N_MAP_Z, _window_text(e.lo, e.hi, e))


#: Grid of the map's preview (drawn at once while the full map computes).
N_PREVIEW_X = 121
N_PREVIEW_Z = 25


def _preview_map(scene):
    """A coarse map, its window found from samples at the largest depth."""
    zmax = _map_depth(scene)
    ev = scene.solver()
    _, _, (elo, ehi) = _window_from_data(ev, zmax, *scene.window_guess(zmax),
                                         n=N_MAP_X)
    ev.remember_window(zmax, elo, ehi)
    ro = _window_text(elo, ehi, tail_range=ev.tail_range())
    ro["preview"] = (f"{N_PREVIEW_X} × {N_PREVIEW_Z} points; the full map "
                     "follows")
    return _map_on(scene, zmax, _margin(elo, ehi), N_PREVIEW_X,
                   N_PREVIEW_Z, ro)


def _map_on(scene, zmax, window, nx, nz, window_ro):
    """The map on ``nx`` x ``nz`` points of ``window`` x [0, zmax]."""
    x_lo, x_hi = window
    x = np.linspace(x_lo, x_hi, nx)
    z = np.linspace(0.0, zmax, nz)
    r = scene.solver()(x, z, fields="sigma_zz")     # all the map shows
    img = np.asarray(r.sigma_zz).reshape(len(z), len(x))
    deep = img[z >= 0.1 * zmax]
    hi = float(np.quantile(deep, 0.999)) if deep.size else float(img.max())
    hi = hi if hi > 0 else float(np.max(np.abs(img))) or 1.0
    levels = [lv * hi / HVCONTOUR_LEVELS[-1] for lv in HVCONTOUR_LEVELS]
    ro = {"error estimate": _fmt(float(np.max(r.error_estimate)), 3),
          **window_ro,
          "colour range": f"{_fmt(-0.125 * hi, 3)} .. {_fmt(hi, 3)}",
          "contour levels": ", ".join(_fmt(v, 3) for v in levels)}
    gen = contourpy.contour_generator(x, z, img)
    lines = [ln for lv in levels for ln in gen.lines(lv) if len(ln) > 1]
    return PartData(
        sources={"map_image": {"image": [img], "x": [x_lo], "y": [0.0],
                               "dw": [x_hi - x_lo], "dh": [zmax]},
                 "map_contours": {"xs": [ln[:, 0] for ln in lines],
                                  "ys": [ln[:, 1] for ln in lines]}},
        readouts=ro,
        meta={"x": x, "z": z, "levels": levels, "high": hi,
              "low": -0.125 * hi})


def _compute_map_marker(scene):
    s = scene.state
    xh = 1e6
    return PartData(sources={"map_marker": {
        "x": np.array([-xh, xh]), "y": np.array([float(s.z)] * 2)}})


def _compute_slab(scene):
    prof = scene.slab()
    cols = {"z": np.asarray(prof.z, dtype=float)}
    P = np.asarray(prof.P, dtype=float)
    for n in range(6):
        cols[f"P{n}"] = P[n]
    cols["szz"] = np.asarray(prof.sigma_zz, dtype=float)
    cols["sxx"] = np.asarray(prof.sigma_xx, dtype=float)
    cols["sxz"] = np.asarray(prof.sigma_xz, dtype=float)
    ro = _slab_readouts(prof)
    if not prof.converged:
        return PartData(readouts=ro, message=_unconverged(prof))
    return PartData(sources={"slab": cols}, readouts=ro)


def _compute_phase(scene):
    star = scene.star()
    if not star.is_horizontal:
        raise ValueError("the P1-P3 phase portrait (Fig. traj) is that of "
                         "the horizontal star with symmetric loading; "
                         "choose orientation = horizontal")
    s = scene.state
    _, fp, _ = scene.fixed()
    bcs = s.boundary_all
    # Window: the paper's [0, 4]^2, grown to show the slab's data and
    # the current fixed point.
    top = max([4.0] + [1.15 * v for v in (bcs[0], bcs[1], bcs[3], bcs[4],
                                          fp.P[1], fp.P[3])
                       if math.isfinite(v)])
    top = min(top, 1e6)
    depth = float(s.slab_depth)
    pp = scene._portraits.get((top, depth), lambda: phase_portrait(
        p1_max=top, p3_max=top, depth=depth))
    src = _portrait_sources(pp)
    ro = {"regions": "dark: " + pp.region_names[0] + "; light: "
          + pp.region_names[1]}
    src["phase_point"] = {"x": np.array([fp.P[1]]),
                          "y": np.array([fp.P[3]])}
    try:
        prof = scene.slab()
        if not prof.converged:
            raise ValueError(_unconverged(prof))
        tr = pp.trajectory(prof)
        src["phase_slab"] = {"x": tr[0], "y": tr[1]}
        ro.update(_slab_readouts(prof))
    except ValueError as exc:
        src["phase_slab"] = {"x": np.zeros(0), "y": np.zeros(0)}
        ro["slab"] = f"— ({_plain(exc)})"
    return PartData(sources=src, readouts=ro, meta={"window": top})



def _unconverged(prof):
    why = f" ({_plain(prof.message)})" if prof.message else ""
    return ("No solution drawn: the numerical slab solve did not converge"
            f"{why}. A shallower slab or densities closer to the fixed point "
            "can be solved.")


def _load_text(scene):
    """What load is applied: the entering chains' amplitudes and width."""
    star = scene.star()
    amps = scene.state.amplitudes_all
    parts = [f"P{n} = {_fmt(amps[n], 4)}" for n in star.top if amps[n]]
    return (", ".join(parts) or "none") + \
        f" (width {_fmt(scene.state.width, 4)})"


# -- the registry --------------------------------------------------------------

def _cols(*names):
    return tuple(names)


_FIXED = Part("fixed", None, _fixed_key, _compute_fixed)

_PHASE_SOURCES = {
    "phase_fixed_line": _cols("x", "y"), "phase_tangent": _cols("x", "y"),
    "phase_flow": _cols("xs", "ys"),
    "phase_arrows": _cols("x0", "y0", "x1", "y1"),
    "phase_regions": _cols("xs", "ys", "alpha"),
    "phase_point": _cols("x", "y"), "phase_slab": _cols("x", "y")}

_SPECTRUM_COLS = ("q", *(f"{c}_{j}" for j in range(6)
                         for c in ("re_dec", "re_grow", "im_dec", "im_grow")))

#: The views (tabs) of the page, in order.
VIEWS = {v.name: v for v in (
    View("phase", "Phase portrait",
         (Part("phase", "phase", lambda s: _fixed_key(s) + _slab_key(s),
               _compute_phase, _PHASE_SOURCES, slow=_slow_slab),),
         controls=("orientation", "p", "tilt_deg", "slab_depth",
                   *(f"bc{n}" for n in range(6))),
         explanation=(
             "Horizontally uniform slab, horizontal star, symmetric load "
             "(P0 = P1, P2 = P5, P3 = P4). G = P1 + P3 is constant, so every "
             "trajectory is a line of slope −1; on P1 P3 = 1 (thick dotted) "
             "every point is a fixed point. Arrows: flow with increasing "
             "depth z. Shaded: where deep slabs must start (Fig. traj(b)). "
             "Red: the current slab; star: the current fixed point.",
             "dP1/dz = −dP3/dz = 2G (1 − P1 P3) / ((1 + G)√3)   (Eq. hp13)"),
         figures=figures.PhaseFigures,
         preset="Fig. traj: P1-P3 phase portrait"),
    View("spectrum", "Spectrum κ(q)",
         (Part("spectrum", "spectrum", lambda s: _fixed_key(s) + (
             float(s.q_max), s.q_scale), _compute_spectrum,
             {"spectrum": _SPECTRUM_COLS,
              "spectrum_lowq": _cols("q", "re", "im_p", "im_m")},
             canvas_readouts=True),),
         controls=("orientation", "phi_deg", "p", "tilt_deg", "q_max",
                   "q_scale"),
         explanation=(
             "Fourier modes p_n ∝ exp(iqx + κz) of the equation linearised "
             "about the fixed point. Thick coloured: Re κ < 0, the modes that "
             "decay with depth and make up the response; grey: growing "
             "modes; dashed: Im κ; black dotted: the low-q form.",
             "dQ/dz = M(q) Q  (Eq. linearh);   κ ≈ −D q² ± i c q  (Eq. kab)"),
         figures=figures.SpectrumFigures,
         preset="Fig. hhspectrum(a): horizontal, p = 3"),
    View("response", "Response at depth z",
         (Part("response", "response", lambda s: _fixed_key(s)
               + _load_key(s) + (float(s.z), s.response_scale),
               _compute_response,
               {"response": _cols("x", "szz", "sxx", "sxz", "flamant",
                                  "asym")},
               slow=_slow_response, canvas_readouts=True),),
         controls=("orientation", "phi_deg", "p", "tilt_deg", "z",
                   *(f"amp{n}" for n in range(6)), "width",
                   "response_scale"),
         explanation=(
             "Linear response of the semi-infinite medium at the fixed point "
             "to the Gaussian load on the entering chains, at depth z. "
             "Dashed: Flamant (elastic half-plane, same force); dotted: the "
             "two-Gaussian large-z form. Scaled: √z σ against x/z, as in "
             "Fig. hhresponse(b).",
             "p(x, z) = ∫dq Σ_j a_j(q) e^{κ_j z} e^{iqx} e_j  "
             "(Eq. responseform);  σ = Σ_n v_n v_n P_n  (Eq. stresstensor)"),
         figures=figures.ResponseFigures,
         preset="Fig. hhresponse: horizontal, p = 3, scaled"),
    View("map", "Response map σzz(x, z)",
         (Part("map", "map", lambda s: _fixed_key(s) + _load_key(s)
               + (float(s.map_depth),), _compute_map,
               {"map_image": _cols("image", "x", "y", "dw", "dh"),
                "map_contours": _cols("xs", "ys")},
               slow=_slow_map, canvas_readouts=True, preview=_preview_map),
          Part("map_marker", "map", lambda s: (float(s.z),
                                               float(s.map_depth)),
               _compute_map_marker, {"map_marker": _cols("x", "y")})),
         controls=("orientation", "phi_deg", "p", "tilt_deg", "z",
                   *(f"amp{n}" for n in range(6)), "width", "map_depth"),
         explanation=(
             "σzz(x, z) of the same response (depth downward); the dashed "
             "line marks the current depth z. Contours: the levels of Fig. "
             "hvcontour, scaled to this map's colour range.",
             "σzz = Σ_n cos²θ_n p_n(x, z)  (Eq. stresstensor)"),
         figures=figures.MapFigures,
         preset="Fig. hvcontour: vertical, P1 = P5 = 2x, map"),
    View("slab", "Slab profile",
         (Part("slab", "slab", lambda s: _star_key(s) + _slab_key(s),
               _compute_slab,
               {"slab": _cols("z", "szz", "sxx", "sxz",
                              *(f"P{n}" for n in range(6)))},
               slow=_slow_slab),),
         controls=("orientation", "phi_deg", "slab_depth",
                   *(f"bc{n}" for n in range(6))),
         explanation=(
             "Horizontally uniform slab 0 ≤ z ≤ d: the entering chains are "
             "given at their face (top: those pointing down, bottom: those "
             "pointing up), the outgoing ones are found. σzz is constant "
             "(force balance).",
             "v_n,z dP_n/dz = R_n(P)  (Eq. discretemaster with ∂x = 0; "
             "closed form Eq. solns)"),
         figures=figures.SlabFigures,
         preset="Fig. soln(a): slab, G > 2 (tanh)"),
)}

assert tuple(VIEWS) == VIEW_NAMES, "app.state.VIEW_NAMES lists the views"

#: Every part by name: the fixed-point readout, then each view's parts.
PARTS = {"fixed": _FIXED,
         **{p.name: p for v in VIEWS.values() for p in v.parts}}

#: Source name -> the part that fills it.
SOURCES = {src: name for name, part in PARTS.items() for src in part.sources}


# -- helpers (data shaping only) -------------------------------------------

def _slab_readouts(prof):
    ro = {}
    for label, attr in (("G", "G"), ("C", "C"), ("type", "kind"),
                        ("branch", "branch"), ("method", "method"),
                        ("error estimate", "error_estimate"),
                        ("converged", "converged"), ("physical", "physical"),
                        ("solver message", "message")):
        v = getattr(prof, attr, None)
        if v is None:
            continue
        if isinstance(v, (bool, np.bool_)):
            ro[label] = "yes" if v else "NO"
        elif isinstance(v, (float, int, np.floating)):
            ro[label] = _fmt(v)
        elif str(v):
            ro[label] = _plain(v)
    if "type" not in ro:
        ro["type"] = "— (closed form only for the horizontal symmetric case)"
    return ro


def _portrait_sources(pp):
    """ColumnDataSource columns of a dfcn.PhasePortrait."""
    fl = np.asarray(pp.fixed_line)
    tl = np.asarray(pp.tangent_line)
    regions = [np.asarray(r) for r in pp.regions]
    return {
        "phase_fixed_line": {"x": fl[0], "y": fl[1]},
        "phase_tangent": {"x": tl[0], "y": tl[1]},
        "phase_flow": {"xs": [np.asarray(t)[0] for t in pp.trajectories],
                       "ys": [np.asarray(t)[1] for t in pp.trajectories]},
        "phase_arrows": {k: np.asarray(v) for k, v in zip(
            ("x0", "y0", "x1", "y1"), np.asarray(pp.arrows))},
        "phase_regions": {"xs": [r[0] for r in regions],
                          "ys": [r[1] for r in regions],
                          "alpha": np.array([0.55] + [0.18] * (len(regions)
                                                               - 1))},
    }


def _write_table(out, name, cols):
    cols = {k: v for k, v in cols.items()
            if isinstance(v, np.ndarray) and v.ndim == 1
            and v.dtype.kind in "fiu" and not np.all(np.isnan(v))}
    if not cols:
        return
    n = max(len(v) for v in cols.values())
    out.write(f"# table: {name}\n")
    out.write(",".join(cols) + "\n")
    arrs = [np.asarray(v) for v in cols.values()]
    for i in range(n):
        out.write(",".join(repr(float(a[i])) if i < len(a) else ""
                           for a in arrs) + "\n")


def _write_map(out, data):
    x, z = data.meta["x"], data.meta["z"]
    img = data.sources["map_image"]["image"][0]
    out.write("# table: map (sigma_zz on the x-z grid)\n")
    out.write("z,x,sigma_zz\n")
    for i, zi in enumerate(z):
        for j, xj in enumerate(x):
            out.write(f"{float(zi)!r},{float(xj)!r},{float(img[i, j])!r}\n")


class _ResponseEvaluator:
    """dfcn's cached response solver for one fixed point and load.

    ``ResponseSolver`` keeps the spectral data, so a new depth (the slider)
    costs exponentials and one transform, no eigenproblem.  Its extents
    (:meth:`ResponseSolver.extent`) and the windows found from samples are
    kept per depth.
    """

    def __init__(self, star, fixed_kwargs, load):
        kw = dict(fixed_kwargs)
        self.p = kw.pop("p", None)
        self.kw = kw
        self.star = star
        self._solver = ResponseSolver(star, self.p, load,
                                      RESPONSE_RTOL, **kw)
        self.force_z = float(self._solver.force_z)
        self.force_x = float(self._solver.force_x)
        self.isotropic = bool(self._solver.isotropic)
        #: Whether the solver uses its graded rule (near and at p = 1),
        #: where an extent costs several evaluations.
        self.graded = self.cost(np.zeros(1), 1.0).method == "graded"
        self._extents = _LRU(64)
        self._windows = _LRU(64)

    def __call__(self, x, z, fields="all"):
        return self._solver.evaluate(x, z, fields=fields)

    def cost(self, x, z):
        """The solver's :class:`~dfcn.response.CostHint` for ``(x, z)``."""
        return self._solver.cost(x, z)

    def extent(self, z):
        """The solver's :class:`~dfcn.response.Extent` at depth ``z``."""
        z = float(z)
        e = self._extents.get(z, lambda: self._solver.extent(
            z, WINDOW_FRACTION))
        self._windows.put(z, (e.lo, e.hi))
        return e

    def has_extent(self, z):
        return float(z) in self._extents._d

    def remember_window(self, z, lo, hi):
        """A window found from samples at depth ``z`` (a later guess)."""
        self._windows.put(float(z), (float(lo), float(hi)))

    def nearest_window(self, z):
        """``(z_ref, lo, hi)`` of the known window nearest in depth, or
        None."""
        if not self._windows._d:
            return None
        zr = min(self._windows._d, key=lambda v: abs(math.log(
            max(v, 1e-300) / max(z, 1e-300))))
        return (zr, *self._windows._d[zr])

    def tail_range(self):
        """The range ``D / c`` of the slow tail (``inf`` at p = 1)."""
        for e in self._extents._d.values():
            return e.tail_range
        if self.isotropic:
            return math.inf
        b = self._solver.branches
        return float(np.max(b.D) / max(np.max(np.abs(b.c)), 1e-300))

    def asymptote(self, x, z):
        """Eq. responselargez with the same total forces (z > 0)."""
        return asymptotic_response(self.star, self.p, x, z,
                                   self.force_z, self.force_x, **self.kw)
