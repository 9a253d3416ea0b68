"""What each view shows, and the controller that recomputes only what is seen.

The page is cut into *parts*: the fixed-point readout (always visible) and
the data of each view (tab); the response map has a second, cheap part, the
marker of the current depth.  Each part has

* a *key*: the tuple of the inputs it really depends on, derived from the
  :class:`~app.state.Explorer` (e.g. the rotation angle counts only for a
  rotated star, the load only through the directions entering at the top);
* a *compute* method returning :class:`PartData` (columns for the named
  Bokeh ``ColumnDataSource`` s, readout strings, a message), calling the
  public dfcn API only: there is no physics in the app.

:class:`Scene` watches the state; on every change it recomputes the parts
of the visible view whose key changed, and nothing else.  A hidden view is
computed when it is shown (its key differs from the one last drawn).
Expensive solver objects are cached per session in small LRU caches keyed by
what they depend on: moving the depth re-evaluates the response from cached
spectral data, and moving the map's depth marker computes nothing at all.

A ``ValueError`` from dfcn (input outside the model, e.g. ``p < 1`` for the
response) becomes the part's message; the plot is cleared and the session
goes on.  A solver that has not landed yet gives a "not available yet"
message.  Other exceptions are reported on the page too and logged on one
line (no traceback: user input must never crash the server).
"""

from __future__ import annotations

import contextlib
import importlib
import io
import logging
import math
import threading
import types
from concurrent.futures import TimeoutError as _FutureTimeout
from functools import partial
from collections import Counter, OrderedDict
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Callable, Mapping

import contourpy
import numpy as np

import dfcn

from .state import CONTROLS, VIEWS, Explorer

__all__ = ["PartData", "Scene", "PARTS", "Unavailable", "SOURCES", "star_of"]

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


class Unavailable(Exception):
    """A dfcn function the view needs has not landed yet."""


#: Where each solver function lives (it is re-exported as ``dfcn.<name>``
#: once its module has landed; until then it is looked up in the module).
_HOME = {"slab": "slab", "phase_portrait": "phase", "spectrum": "spectrum",
         "low_q": "spectrum", "GaussianLoad": "response",
         "ResponseSolver": "response", "flamant": "response",
         "asymptotic_response": "response"}


def _lookup(name):
    """The public dfcn function ``name``, or None if it has not landed."""
    fn = getattr(dfcn, name, None)
    if fn is None or isinstance(fn, types.ModuleType):
        try:
            module = importlib.import_module(f"dfcn.{_HOME[name]}")
        except ImportError:
            return None
        fn = getattr(module, name, None)
    return fn


def _api(name):
    fn = _lookup(name)
    if fn is None:
        raise Unavailable(f"dfcn.{name} has not landed in the solver")
    return fn


@dataclass(frozen=True)
class PartData:
    """What one part puts on the page.

    Attributes
    ----------
    sources : dict
        ``{source name: {column: 1-D array}}`` for the named
        ColumnDataSources of the part (:data:`SOURCES`); absent or empty
        when the part failed.
    readouts : dict
        ``{label: text}`` shown next to the plot.
    message : str or None
        Shown instead of the plot's content when the part could not be
        computed.
    meta : dict
        Other display data (axis labels, contour lines, image geometry).
    """

    sources: Mapping[str, Mapping[str, np.ndarray]] = field(default_factory=dict)
    readouts: Mapping[str, str] = field(default_factory=dict)
    message: str | None = None
    meta: Mapping[str, object] = field(default_factory=dict)


@dataclass(frozen=True)
class Part:
    view: str | None       # tab the part belongs to (None: always visible)
    key: Callable          # Scene -> hashable tuple of what it depends on
    sources: tuple         # names of its ColumnDataSources
    # Scene -> why computing the part may take long now ("" if it will not),
    # for the "Solving..." message; such a part is computed off the IO loop
    # (see Scene).  None: never slow.
    slow: Callable | None = None


# -- keys: what each part depends on ----------------------------------------

@lru_cache(maxsize=64)
def _star(spec):
    return dfcn.Star(spec)


def star_of(state):
    """The :class:`dfcn.Star` of the state (ValueError if invalid)."""
    return _star(state.star_spec)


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


def _bvp(scene):
    return "numerical boundary-value problem"


#: Above this diffusion constant D (Eq. kab; p <~ 1.07 on the horizontal
#: line) a response may take long: it spreads over |x| ~ D / c and its
#: wavenumber grid is fine and long (the map at D ~ 10: 0.1 s, D ~ 600:
#: seconds).  Below it, it is computed in line: through the worker thread
#: every update costs a thread hand-over, which adds 15-25% to the latency
#: of 20 concurrent sessions.
_FAR_D = 8.0


def _far(scene):
    if scene.spread()[1] <= _FAR_D:
        return ""
    return "near p = 1 the response spreads far: a fine wavenumber grid"


#: The parts of the page: view, key function, source names.

PARTS = {
    "fixed": Part(None, lambda s: _fixed_key(s), ()),
    "phase": Part("phase", lambda s: _fixed_key(s) + _slab_key(s),
                  ("phase_fixed_line", "phase_tangent", "phase_flow",
                   "phase_arrows", "phase_regions", "phase_point",
                   "phase_slab"), slow=_bvp),
    "spectrum": Part("spectrum", lambda s: _fixed_key(s) + (
        float(s.q_max), s.q_scale), ("spectrum", "spectrum_lowq")),
    "response": Part("response", lambda s: _fixed_key(s) + _load_key(s) + (
        float(s.z), s.response_scale), ("response",), slow=_far),
    "map": Part("map", lambda s: _fixed_key(s) + _load_key(s) + (
        float(s.map_depth),), ("map_image", "map_contours"), slow=_far),
    "map_marker": Part("map", lambda s: (float(s.z), float(s.map_depth)),
                       ("map_marker",)),
    "slab": Part("slab", lambda s: _star_key(s) + _slab_key(s), ("slab",),
                 slow=_bvp),
}

#: Source name -> the part that fills it.
SOURCES = {src: name for name, part in PARTS.items() for src in part.sources}


class _LRU:
    """A tiny per-session cache (bounded: memory must not grow with use)."""

    def __init__(self, maxsize):
        self.maxsize = maxsize
        self._d = OrderedDict()
        self._lock = threading.Lock()   # slow parts run in a worker thread

    def get(self, key, make):
        with self._lock:
            if key in self._d:
                self._d.move_to_end(key)
                return self._d[key]
        value = make()                  # not under the lock: may be slow
        with self._lock:
            self._d[key] = value
            if len(self._d) > self.maxsize:
                self._d.popitem(last=False)
        return value


def _fmt(x, digits=6):
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    x = float(x)
    if not math.isfinite(x):
        return str(x)
    return f"{x:.{digits}g}"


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
    background : concurrent.futures.Executor, optional
        Where *slow* parts are computed: the slab and phase views, whose
        numerical boundary-value problems can take seconds, and the response
        and map near p = 1, which can too (``_FAR_D``).  A slow part that is not done
        after ``wait`` seconds shows a "solving" message and is rendered
        when it finishes (through ``defer``), so the server keeps answering
        meanwhile.  Without an executor everything is computed in line.
    defer : callable, optional
        ``defer(fn)`` runs ``fn()`` on the server's event loop (with the
        document locked); needed with ``background``.
    wait : float
        Seconds a slow part may take in line before going to the background.

    Attributes
    ----------
    calls : collections.Counter
        How often each part has been computed (the tests count them).
    """

    def __init__(self, state, render=None, *, hold=None, background=None,
                 defer=None, wait=0.15):
        self.state = state
        self._render = render or (lambda name, data: None)
        self._hold = hold or contextlib.nullcontext
        self._pool = background
        self._defer = defer
        self._wait = wait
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
                why = slow(self) if slow and self._pool is not None else ""
                if why:
                    fut = self._pool.submit(self._compute_if_current, name,
                                            key)
                    try:
                        data = fut.result(timeout=self._wait)
                    except _FutureTimeout:
                        fut.add_done_callback(lambda f, n=name, k=key:
                                              self._defer(partial(
                                                  self._finish, n, k, f)))
                        self._render(name, PartData(
                            message=f"Solving… ({why}; the page stays "
                                    "live)",
                            meta={"busy": True}))
                        continue
                else:
                    data = self.compute(name)
                self.current[name] = data
                self._render(name, data)
            self._render_sync()

    def _render_sync(self):
        self._render("_sync", PartData(
            sources={"sync": {"n": np.array([self.refreshes])}}))

    def _compute_if_current(self, name, key):
        if PARTS[name].key(self.state) != key:
            return None                         # superseded: skip the work
        return self.compute(name)

    def _finish(self, name, key, fut):
        """Render a slow part computed in the background (event loop)."""
        data = fut.result()
        if data is None or self._keys.get(name) != key:
            return                              # superseded meanwhile
        self.refreshes += 1
        with self._hold():
            self.current[name] = data
            self._render(name, data)
            self._render_sync()

    def compute(self, name):
        """Compute part ``name`` (counted in :attr:`calls`), never raising."""
        self.calls[name] += 1
        try:
            return getattr(self, f"_compute_{name}")()
        except Unavailable as exc:
            return PartData(message=f"This view is not available yet: {exc}.")
        except ValueError as exc:
            return PartData(message=f"Outside the model: {exc}")
        except Exception as exc:  # never a traceback for user input
            log.warning("%s view failed for %s: %s: %s", name,
                        self.state.controls(), type(exc).__name__, exc)
            return PartData(message=f"The solver failed here "
                                    f"({type(exc).__name__}: {exc}).")

    # -- shared solver objects ---------------------------------------------
    def star(self):
        return _star(self.state.star_spec)

    def fixed(self):
        """``(star, FixedPoint, kwargs)``; kwargs select it in dfcn calls."""
        s = self.state
        return self._fixed.get(_fixed_key(s), self._make_fixed)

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
        return _api("low_q")(star, p, **kw)

    def load(self):
        star = self.star()
        amps = self.state.amplitudes_all
        return _api("GaussianLoad")({n: amps[n] for n in star.top},
                                    float(self.state.width))

    def solver(self):
        s = self.state
        key = _fixed_key(s) + _load_key(s)
        return self._solvers.get(key, self._make_solver)

    def _make_solver(self):
        star, fp, kw = self.fixed()
        return _ResponseEvaluator(star, dict(kw), self.load())

    def slab(self):
        s = self.state
        return self._slabs.get(_star_key(s) + _slab_key(s), self._make_slab)

    def _make_slab(self):
        star = self.star()
        bcs = self.state.boundary_all
        top = {n: bcs[n] for n in star.top}
        bottom = {n: bcs[n] for n in star.bottom}
        return _api("slab")(star, top, bottom, float(self.state.slab_depth))

    def spread(self):
        """``(c, D)`` setting the x range of responses (largest c, D)."""
        try:
            lq = self.low_q()
        except (ValueError, Unavailable):
            return 1.0, 1.0
        c, D = _lowq_cd(lq)
        return max(abs(v) for v in c), max(abs(v) for v in D)

    # -- the parts ---------------------------------------------------------
    def _compute_fixed(self):
        star, fp, kw = self.fixed()
        ro = {"star": f"{star.name}",
              "P0..P5": ", ".join(_fmt(v, 5) for v in fp.P),
              "anisotropy A, tilt α": f"{_fmt(fp.anisotropy, 5)}, "
                                      f"{_fmt(math.degrees(fp.tilt), 5)}°"}
        try:
            lq = self.low_q()
            c, D = _lowq_cd(lq)
            # One value for the symmetric stars; (plus, minus) otherwise.
            ro["D"] = ", ".join(dict.fromkeys(_fmt(v) for v in D))
            ro["c"] = ", ".join(dict.fromkeys(_fmt(v) for v in c))
        except Unavailable:
            ro["D, c"] = "not available yet"
        except ValueError as exc:
            ro["D, c"] = f"— ({exc})"
        if kw.get("p") is not None:
            nu1, nu2 = dfcn.poisson_ratios(star, kw["p"])
            ro["ν1, ν2"] = f"{_fmt(nu1)}, {_fmt(nu2)}"
        else:
            ro["ν1, ν2"] = "— (defined on the unsheared line, tilt 0)"
        return PartData(readouts=ro)

    def _compute_spectrum(self):
        s = self.state
        star, fp, kw = self.fixed()
        kw = dict(kw)
        p = kw.pop("p", None)
        if s.q_scale == "log":
            q = np.logspace(math.log10(s.q_max) - 7, math.log10(s.q_max), N_Q)
        else:
            q = np.linspace(0.0, s.q_max, N_Q)
        kappa = np.asarray(_api("spectrum")(star, p, q, **kw))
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
            c, D = _lowq_cd(self.low_q())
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
        except (ValueError, Unavailable) as exc:
            ro["low q"] = f"— ({exc})"
        return PartData(sources={"spectrum": cols, "spectrum_lowq": lowq},
                        readouts=ro, meta={"k": k})

    def _x_half(self, z):
        c, D = self.spread()
        w = abs(float(self.state.width))
        z = max(z, 0.0) if math.isfinite(z) else 0.0   # dfcn validates z
        w = w if math.isfinite(w) else 0.0
        return max(4.0 * w, 2.0, 1.25 * (c * z + 4.0 * math.sqrt(2 * D * z)))

    def _compute_response(self):
        s = self.state
        z = float(s.z)
        star, fp, kw = self.fixed()
        x = np.linspace(-self._x_half(z), self._x_half(z), N_X)
        ev = self.solver()
        r = ev(x, z)
        szz, sxx, sxz = (np.asarray(a).reshape(-1) for a in
                         (r.sigma_zz, r.sigma_xx, r.sigma_xz))
        fz, fx = ev.force_z, ev.force_x
        ro = {"error estimate": _fmt(float(np.max(r.error_estimate)), 3),
              "total force (Fz, Fx)": f"{_fmt(fz)}, {_fmt(fx)}"}
        fl = asym = np.full_like(x, np.nan)
        if z > 0:
            fl = np.asarray(_api("flamant")(x, z, fz, force_x=fx)[0])
            try:
                asym = np.asarray(ev.asymptote(x, z).sigma_zz).reshape(-1)
            except ValueError as exc:
                ro["two-Gaussian asymptote"] = f"— ({exc})"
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
                        meta={"labels": labels})

    def _compute_map(self):
        s = self.state
        zmax = float(s.map_depth)
        if not (zmax > 0):
            raise ValueError(f"map depth must be > 0; got {zmax!r}")
        xh = self._x_half(zmax) / 1.25
        x = np.linspace(-xh, xh, N_MAP_X)
        z = np.linspace(0.0, zmax, N_MAP_Z)
        r = self.solver()(x, z, fields="sigma_zz")     # all the map shows
        img = np.asarray(r.sigma_zz).reshape(len(z), len(x))
        deep = img[z >= 0.1 * zmax]
        hi = float(np.quantile(deep, 0.999)) if deep.size else float(img.max())
        hi = hi if hi > 0 else float(np.max(np.abs(img))) or 1.0
        levels = [lv * hi / HVCONTOUR_LEVELS[-1] for lv in HVCONTOUR_LEVELS]
        ro = {"error estimate": _fmt(float(np.max(r.error_estimate)), 3),
              "colour range": f"{_fmt(-0.125 * hi, 3)} .. {_fmt(hi, 3)}",
              "contour levels": ", ".join(_fmt(v, 3) for v in levels)}
        gen = contourpy.contour_generator(x, z, img)
        lines = [ln for lv in levels for ln in gen.lines(lv) if len(ln) > 1]
        return PartData(
            sources={"map_image": {"image": [img], "x": [-xh], "y": [0.0],
                                   "dw": [2 * xh], "dh": [zmax]},
                     "map_contours": {"xs": [ln[:, 0] for ln in lines],
                                      "ys": [ln[:, 1] for ln in lines]}},
            readouts=ro,
            meta={"x": x, "z": z, "levels": levels, "high": hi,
                  "low": -0.125 * hi})

    def _compute_map_marker(self):
        s = self.state
        xh = 1e6
        return PartData(sources={"map_marker": {
            "x": np.array([-xh, xh]), "y": np.array([float(s.z)] * 2)}})

    def _compute_slab(self):
        prof = self.slab()
        cols = {"z": np.asarray(prof.z, dtype=float)}
        P = np.asarray(prof.P, dtype=float)
        for n in range(6):
            cols[f"P{n}"] = P[n]
        cols["szz"] = np.asarray(prof.sigma_zz, dtype=float)
        cols["sxx"] = np.asarray(prof.sigma_xx, dtype=float)
        cols["sxz"] = np.asarray(prof.sigma_xz, dtype=float)
        return PartData(sources={"slab": cols}, readouts=_slab_readouts(prof))

    def _compute_phase(self):
        star = self.star()
        if not star.is_horizontal:
            raise ValueError("the P1-P3 phase portrait (Fig. traj) is that of "
                             "the horizontal star with symmetric loading; "
                             "choose orientation = horizontal")
        s = self.state
        _, fp, _ = self.fixed()
        bcs = s.boundary_all
        # Window: the paper's [0, 4]^2, grown to show the slab's data and
        # the current fixed point.
        top = max([4.0] + [1.15 * v for v in (bcs[0], bcs[1], bcs[3], bcs[4],
                                              fp.P[1], fp.P[3])
                           if math.isfinite(v)])
        top = min(top, 1e6)
        depth = float(s.slab_depth)
        pp = self._portraits.get((top, depth), lambda: _api("phase_portrait")(
            p1_max=top, p3_max=top, depth=depth))
        src = _portrait_sources(pp)
        ro = {"regions": "dark: " + pp.region_names[0] + "; light: "
              + pp.region_names[1]}
        src["phase_point"] = {"x": np.array([fp.P[1]]),
                              "y": np.array([fp.P[3]])}
        try:
            prof = self.slab()
            tr = pp.trajectory(prof)
            src["phase_slab"] = {"x": tr[0], "y": tr[1]}
            ro.update(_slab_readouts(prof))
        except ValueError as exc:
            src["phase_slab"] = {"x": np.zeros(0), "y": np.zeros(0)}
            ro["slab"] = f"— ({exc})"
        return PartData(sources=src, readouts=ro, meta={"window": top})

    # -- export ------------------------------------------------------------
    def csv(self, view=None):
        """CSV text of the data on screen in ``view`` (default: visible).

        The header lines (``# ...``) give every control of the scene; then
        one table per source of the view's parts.
        """
        view = view or self.state.view
        out = io.StringIO()
        out.write(f"# dfcn explorer: {VIEWS[view]}\n")
        out.write(f"# dfcn {getattr(dfcn, '__version__', '?')}\n")
        for c, v in self.state.controls().items():
            out.write(f"# {c} = {v}\n")
        fixed = self.current.get("fixed")
        if fixed is not None:
            for k, v in fixed.readouts.items():
                out.write(f"# {k}: {v}\n")
        for name, part in PARTS.items():
            if part.view != view:
                continue
            data = self.current.get(name)
            if data is None:
                continue
            for k, v in data.readouts.items():
                out.write(f"# {k}: {v}\n")
            if data.message:
                out.write(f"# message: {data.message}\n")
            for src, cols in data.sources.items():
                _write_table(out, src, cols)
            if name == "map" and data.message is None:
                _write_map(out, data)
        return out.getvalue()


# -- helpers (data shaping only) -------------------------------------------

def _lowq_cd(lq):
    """``(c, D)`` tuples from dfcn.low_q's result (one or two branches)."""
    if hasattr(lq, "c_plus"):
        return ((lq.c_plus, lq.c_minus), (lq.D_plus, lq.D_minus))
    D, c = lq[0], lq[1]
    return tuple(np.atleast_1d(c).astype(float)), \
        tuple(np.atleast_1d(D).astype(float))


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
            ro[label] = str(v)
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
    costs exponentials and one transform, no eigenproblem.
    """

    def __init__(self, star, fixed_kwargs, load):
        kw = dict(fixed_kwargs)
        self.p = kw.pop("p", None)
        self.kw = kw
        self.star = star
        self._solver = _api("ResponseSolver")(star, self.p, load,
                                              RESPONSE_RTOL, **kw)
        self.force_z = float(self._solver.force_z)
        self.force_x = float(self._solver.force_x)
        # The response and map parts may run in the session's worker thread
        # while the other one runs in line (a tab change): the solver's
        # caches grow as it answers, one caller at a time.
        self._lock = threading.Lock()

    def __call__(self, x, z, fields="all"):
        with self._lock:
            return self._solver.evaluate(x, z, fields=fields)

    def asymptote(self, x, z):
        """Eq. responselargez with the same total forces (z > 0)."""
        return _api("asymptotic_response")(self.star, self.p, x, z,
                                           self.force_z, self.force_x,
                                           **self.kw)
