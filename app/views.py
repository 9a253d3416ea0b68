"""The page: Bokeh figures, Panel widgets and layout, built once per session.

:func:`build` makes everything for one session: an
:class:`~app.state.Explorer`, its :class:`~app.scene.Scene`, one Bokeh figure
per plot with *named* ColumnDataSources (``Bokeh.documents[0]
.get_model_by_name("response")`` etc. in the page; the names are the keys of
:data:`app.scene.SOURCES`), the sidebar widgets and the template.  Figures
and sources are never rebuilt: a change replaces ``source.data`` in place,
all sources of one change inside one ``pn.io.hold`` (one message).

Widgets on logarithmic sliders (p - 1, z, width, q_max, depths) hold
``log10`` of the value; the state keeps the value itself.
"""

from __future__ import annotations

import html
import io
import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import panel as pn
from bokeh.models import (Arrow, ColorBar, ColumnDataSource,
                          CustomJSTickFormatter, Div, GlyphRenderer,
                          LinearColorMapper, Range1d, Title, VeeHead)
from bokeh.palettes import Category10_10, Viridis256
from bokeh.plotting import figure
from panel.io.state import set_curdoc

from .scene import PARTS, SOURCES, Scene, star_of
from .state import CONTROLS, VIEWS, Explorer

__all__ = ["build", "sync_url", "EXPLANATIONS"]

#: Two lines of plain explanation and the equation, per view.
EXPLANATIONS = {
    "phase": (
        "Horizontally uniform slab, horizontal star, symmetric load "
        "(P0 = P1, P2 = P5, P3 = P4). G = P1 + P3 is constant, so every "
        "trajectory is a line of slope −1; on P1 P3 = 1 (thick dotted) every "
        "point is a fixed point. Arrows: flow with increasing depth z. "
        "Shaded: where deep slabs must start (Fig. traj(b)). Red: the "
        "current slab; star: the current fixed point.",
        "dP1/dz = −dP3/dz = 2G (1 − P1 P3) / ((1 + G)√3)   (Eq. hp13)"),
    "spectrum": (
        "Fourier modes p_n ∝ exp(iqx + κz) of the equation linearised about "
        "the fixed point. Thick coloured: Re κ < 0, the modes that decay with "
        "depth and make up the response; grey: growing modes; dashed: Im κ; "
        "black dotted: the low-q form.",
        "dQ/dz = M(q) Q  (Eq. linearh);   κ ≈ −D q² ± i c q  (Eq. kab)"),
    "response": (
        "Linear response of the semi-infinite medium at the fixed point to "
        "the Gaussian load on the entering chains, at depth z. Dashed: "
        "Flamant (elastic half-plane, same force); dotted: the two-Gaussian "
        "large-z form. Scaled: √z σ against x/z, as in Fig. hhresponse(b).",
        "p(x, z) = ∫dq Σ_j a_j(q) e^{κ_j z} e^{iqx} e_j  (Eq. responseform);  "
        "σ = Σ_n v_n v_n P_n  (Eq. stresstensor)"),
    "map": (
        "σzz(x, z) of the same response (depth downward); the dashed line "
        "marks the current depth z. Contours: the levels of Fig. hvcontour, "
        "scaled to this map's colour range.",
        "σzz = Σ_n cos²θ_n p_n(x, z)  (Eq. stresstensor)"),
    "slab": (
        "Horizontally uniform slab 0 ≤ z ≤ d: the entering chains are given "
        "at their face (top: those pointing down, bottom: those pointing up), "
        "the outgoing ones are found. σzz is constant (force balance).",
        "v_n,z dP_n/dz = R_n(P)  (Eq. discretemaster with ∂x = 0; closed form "
        "Eq. solns)"),
}

_COLORS = Category10_10


# The Fast design without its web font: the page loads nothing from outside
# the server (it works offline, and the browser test checks that the console
# stays free of errors).  The class keeps the name "Fast" because Panel
# resolves the design's bundled files by the lower-cased class name.
_OfflineFast = type("Fast", (pn.theme.Fast,), {
    "__module__": __name__,
    "_resources": {k: v for k, v in pn.theme.Fast._resources.items()
                   if k != "font"}})

_TOOLS = "pan,wheel_zoom,box_zoom,reset,save"


def _source(name, **cols):
    return ColumnDataSource(data=cols, name=name)


def _fig(title, **kw):
    kw.setdefault("height", 420)
    f = figure(title=title, tools=_TOOLS, sizing_mode="stretch_width", **kw)
    f.title.text_font_size = "14pt"
    for ax in (f.xaxis, f.yaxis):
        ax.axis_label_text_font_size = "13pt"
        ax.major_label_text_font_size = "11pt"
    return f


def _legend(f):
    f.legend.click_policy = "hide"
    f.legend.location = "top_right"
    f.legend.label_text_font_size = "10pt"
    f.legend.background_fill_alpha = 0.6


class _Figures:
    """The Bokeh figures and named sources of one session."""

    def __init__(self):
        e = np.zeros(0)
        self.sources = {
            "phase_fixed_line": _source("phase_fixed_line", x=e, y=e),
            "phase_tangent": _source("phase_tangent", x=e, y=e),
            "phase_flow": _source("phase_flow", xs=[], ys=[]),
            "phase_arrows": _source("phase_arrows", x0=e, y0=e, x1=e, y1=e),
            "phase_regions": _source("phase_regions", xs=[], ys=[], alpha=[]),
            "phase_point": _source("phase_point", x=e, y=e),
            "phase_slab": _source("phase_slab", x=e, y=e),
            "spectrum": _source("spectrum", q=e, **{
                f"{c}_{j}": e for j in range(6)
                for c in ("re_dec", "re_grow", "im_dec", "im_grow")}),
            "spectrum_lowq": _source("spectrum_lowq", q=e, re=e, im_p=e,
                                     im_m=e),
            "response": _source("response", x=e, szz=e, sxx=e, sxz=e,
                                flamant=e, asym=e),
            "map_image": _source("map_image", image=[], x=[], y=[], dw=[],
                                 dh=[]),
            "map_contours": _source("map_contours", xs=[], ys=[]),
            "map_marker": _source("map_marker", x=e, y=e),
            "slab": _source("slab", z=e, szz=e, sxx=e, sxz=e,
                            **{f"P{n}": e for n in range(6)}),
            "sync": _source("sync", n=[0]),
        }
        assert set(self.sources) == set(SOURCES) | {"sync"}
        s = self.sources

        # (1) Phase portrait, Fig. traj.
        f = _fig("P1–P3 phase portrait (Fig. traj)", x_axis_label="P1",
                 y_axis_label="P3", height=560, x_range=Range1d(0, 4),
                 y_range=Range1d(0, 4))
        f.patches("xs", "ys", source=s["phase_regions"], fill_color="#4292c6",
                  fill_alpha="alpha", line_alpha=0,
                  legend_label="where deep slabs start")
        f.multi_line("xs", "ys", source=s["phase_flow"], color="grey",
                     line_width=1)
        f.add_layout(Arrow(end=VeeHead(size=9, fill_color="grey",
                                       line_color="grey"),
                           source=s["phase_arrows"], x_start="x0",
                           y_start="y0", x_end="x1", y_end="y1",
                           line_color="grey"))
        f.line("x", "y", source=s["phase_fixed_line"], line_width=4,
               line_dash="dotted", color="black", legend_label="P1 P3 = 1")
        f.line("x", "y", source=s["phase_tangent"], line_width=1.5,
               line_dash="dashed", color="black", legend_label="P1 + P3 = 2")
        f.line("x", "y", source=s["phase_slab"], line_width=3,
               color="#d62728", legend_label="current slab")
        f.scatter("x", "y", source=s["phase_point"], marker="star", size=18,
                  color="#ff7f0e", legend_label="fixed point")
        _legend(f)
        self.phase = f

        # (2) Spectrum, Figs. hhspectrum / hvspectrum: linear and log axes
        # (two figures on the same source; the axis type is fixed at build).
        self.spectrum = {}
        for scale in ("linear", "log"):
            kw = {"x_axis_type": "log", "y_axis_type": "log"} \
                if scale == "log" else {}
            ylab = "|Re κ|, |Im κ|" if scale == "log" else "Re κ, Im κ"
            f = _fig(f"Spectrum κ(q) ({scale} axes)", x_axis_label="q",
                     y_axis_label=ylab, **kw)
            for j in range(6):
                col = _COLORS[j]
                f.line("q", f"re_dec_{j}", source=s["spectrum"],
                       line_width=3, color=col,
                       legend_label="Re κ, decaying")
                f.line("q", f"im_dec_{j}", source=s["spectrum"],
                       line_width=1.5, color=col, line_dash="dashed",
                       legend_label="Im κ, decaying")
                f.line("q", f"re_grow_{j}", source=s["spectrum"],
                       line_width=1, color="#aaaaaa",
                       legend_label="Re κ, growing")
                f.line("q", f"im_grow_{j}", source=s["spectrum"],
                       line_width=1, color="#aaaaaa", line_dash="dashed",
                       legend_label="Im κ, growing")
            label = "D q², c q" if scale == "log" else "−D q², ±c q"
            for col in ("re", "im_p", "im_m"):
                f.line("q", col, source=s["spectrum_lowq"], color="black",
                       line_dash="dotted", line_width=2, legend_label=label)
            _legend(f)
            self.spectrum[scale] = f

        # (3) Response at depth z, Figs. hhresponse / hvresponse.
        f = _fig("Response at depth z", x_axis_label="x", y_axis_label="σ")
        for col, label, c, dash, w in (
                ("szz", "σzz", _COLORS[0], "solid", 3),
                ("sxx", "σxx", _COLORS[1], "solid", 2),
                ("sxz", "σxz", _COLORS[2], "solid", 2),
                ("flamant", "Flamant σzz", "black", "dashed", 1.5),
                ("asym", "two-Gaussian σzz", "#9467bd", "dotted", 2.5)):
            f.line("x", col, source=s["response"], color=c, line_dash=dash,
                   line_width=w, legend_label=label)
        _legend(f)
        self.response = f

        # (4) Response map, Fig. hvcontour (depth downward).
        self.mapper = LinearColorMapper(palette=Viridis256, low=-0.01,
                                        high=0.08)
        f = _fig("σzz(x, z) (Fig. hvcontour)", x_axis_label="x",
                 y_axis_label="depth z", height=520,
                 y_range=Range1d(6.0, 0.0), x_range=Range1d(-3.0, 3.0))
        f.image("image", x="x", y="y", dw="dw", dh="dh",
                source=s["map_image"], color_mapper=self.mapper)
        f.multi_line("xs", "ys", source=s["map_contours"], color="white",
                     line_width=1, line_alpha=0.8)
        f.line("x", "y", source=s["map_marker"], color="#ff7f0e",
               line_width=2.5, line_dash="dashed")
        f.add_layout(ColorBar(color_mapper=self.mapper, title="σzz"), "right")
        self.map = f

        # (5) Slab profile, Figs. soln / solnv.
        f = _fig("Chain densities P_n(z) (Figs. soln, solnv)",
                 x_axis_label="depth z", y_axis_label="P_n", height=360)
        for n in range(6):
            f.line("z", f"P{n}", source=s["slab"], color=_COLORS[n],
                   line_width=2.5, legend_label=f"P{n}",
                   line_dash="solid" if n < 3 else "dashed")
        _legend(f)
        self.slab = f
        g = _fig("Stress σ(z)", x_axis_label="depth z", y_axis_label="σ",
                 height=300, x_range=f.x_range)
        for col, label, c in (("szz", "σzz", _COLORS[0]),
                              ("sxx", "σxx", _COLORS[1]),
                              ("sxz", "σxz", _COLORS[2])):
            g.line("z", col, source=s["slab"], color=c, line_width=2.5,
                   legend_label=label)
        _legend(g)
        self.slab_stress = g

        # Readouts of the views driven by live sliders are drawn on the
        # canvas (a title below the plot): updating an HTML pane costs the
        # browser a style recalculation per change.
        self.readout_titles = {}
        for part, figs_ in (("response", [self.response]),
                            ("spectrum", list(self.spectrum.values())),
                            ("map", [self.map])):
            titles = []
            for f in figs_:
                t = Title(text="", text_font_size="12pt",
                          text_font_style="normal", align="left")
                f.add_layout(t, "below")
                titles.append(t)
            self.readout_titles[part] = titles

        # No per-renderer copies of each glyph for the unselected and muted
        # states ("auto": BokehJS derives them; nothing here selects or
        # mutes): a sixth fewer models in the document, and the server
        # walks all of them for every message it sends or receives.
        for f in (self.phase, *self.spectrum.values(), self.response,
                  self.map, self.slab, self.slab_stress):
            for r in f.renderers:
                if isinstance(r, GlyphRenderer):
                    r.nonselection_glyph = r.muted_glyph = "auto"


def _readout_html(readouts, sep="<br>"):
    """Readouts as HTML (the text of a Div: no Markdown parsing per update)."""
    return sep.join(f"<b>{html.escape(k)}</b>: {html.escape(v)}"
                    for k, v in readouts.items())


class _LogLink:
    """Two-way link of a log10 slider and a state value ``offset + 10**v``."""

    def __init__(self, state, pname, label, lo, hi, *, offset=0.0, step=0.01,
                 digits=4):
        self.state, self.pname, self.offset = state, pname, offset
        self.lo, self.hi = lo, hi
        fmt = CustomJSTickFormatter(
            code=f"return (Math.pow(10, tick) + {offset!r}).toPrecision({digits})")
        self.widget = pn.widgets.FloatSlider(
            name=label, start=lo, end=hi, step=step, format=fmt,
            value=self._to(getattr(state, pname)),
            sizing_mode="stretch_width")
        self._busy = False
        self.widget.param.watch(self._from_widget, "value")
        state.param.watch(self._from_state, pname)

    def _to(self, value):
        d = float(value) - self.offset
        v = math.log10(d) if d > 0 and math.isfinite(d) else self.lo
        return min(max(v, self.lo), self.hi)

    def _from_widget(self, event):
        if self._busy:
            return
        self._busy = True
        try:
            setattr(self.state, self.pname, self.offset + 10.0 ** event.new)
        finally:
            self._busy = False

    def _from_state(self, event):
        if self._busy:
            return
        self._busy = True
        try:
            self.widget.value = self._to(event.new)
        finally:
            self._busy = False


def sync_url(state, location, *, delay_ms=300):
    """Keep the scene in the URL, without slowing the live updates.

    ``location.sync`` rewrites the address bar on every change, which costs
    a browser round of its own in the middle of a slider drag.  Here the
    location is synced with a *mirror* :class:`Explorer` instead: the URL's
    values are applied to the state at once (call this before anything is
    computed), and the state's changes reach the mirror, hence the URL, once
    the controls have been still for ``delay_ms``.  Changes of the URL from
    the browser (back / forward) flow back to the state.
    """
    mirror = Explorer(**state.controls())
    location.sync(mirror, {c: c for c in CONTROLS})
    _copy(mirror, state)
    doc = pn.state.curdoc
    pending = []

    def push():
        pending.clear()
        with set_curdoc(doc):
            _copy(state, mirror)

    def on_state(*events):
        if doc is None:
            return
        while pending:                  # restart the quiet-time clock
            try:
                doc.remove_timeout_callback(pending.pop())
            except ValueError:
                pass
        pending.append(doc.add_timeout_callback(push, delay_ms))

    state.param.watch(on_state, list(CONTROLS))
    mirror.param.watch(lambda *e: _copy(mirror, state), list(CONTROLS))
    return mirror


def _copy(src, dst):
    changed = {c: v for c, v in src.controls().items()
               if getattr(dst, c) != v}
    if changed:
        dst.param.update(**changed)


def build(state=None, *, refresh=True):
    """Build one session's page.

    Parameters
    ----------
    state : Explorer, optional
    refresh : bool
        Compute the visible view now (else on the first change or
        ``scene.refresh()``).

    Returns
    -------
    template : panel.template.FastListTemplate
    scene : app.scene.Scene
    """
    state = state or Explorer()
    figs = _Figures()
    sources = figs.sources

    # -- widgets ------------------------------------------------------------
    W = pn.widgets
    figure_w = W.Select.from_param(state.param.figure, name="Preset (figure "
                                   "of the paper)", sizing_mode="stretch_width")
    orient_w = W.RadioButtonGroup.from_param(state.param.orientation,
                                             name="star orientation",
                                             button_type="primary",
                                             button_style="outline")
    phi_w = W.FloatSlider.from_param(state.param.phi_deg, name="rotation φ "
                                     "(degrees; −30 horizontal, 0 vertical)",
                                     step=0.5, sizing_mode="stretch_width")
    p_link = _LogLink(state, "p", "fixed point p = P1 (log scale of p − 1)",
                      -4.0, 3.0, offset=1.0, step=0.01, digits=5)
    tilt_w = W.FloatSlider.from_param(state.param.tilt_deg,
                                      name="tilt of the fixed point (degrees, "
                                      "general fixed set)", start=-30.0,
                                      end=30.0, step=0.5,
                                      sizing_mode="stretch_width")
    z_link = _LogLink(state, "z", "depth z (log scale)", -2.0, 3.0)
    load_w = W.Select.from_param(state.param.load, name="load",
                                 sizing_mode="stretch_width")
    amp_w = [W.FloatInput.from_param(getattr(state.param, f"amp{n}"),
                                     name=f"amplitude of P{n}", step=0.1,
                                     width=110) for n in range(6)]
    width_link = _LogLink(state, "width", "load width w (log scale)", -2.0,
                          1.0)
    rscale_w = W.RadioButtonGroup.from_param(state.param.response_scale,
                                             name="response scale",
                                             button_type="primary",
                                             button_style="outline")
    mapd_link = _LogLink(state, "map_depth", "map depth (log scale)",
                         math.log10(0.5), 2.0)
    qmax_link = _LogLink(state, "q_max", "largest wavenumber q (log scale)",
                         -1.0, 4.0)
    qscale_w = W.RadioButtonGroup.from_param(state.param.q_scale,
                                             name="spectrum axes",
                                             button_type="primary",
                                             button_style="outline")
    bc_w = [W.FloatInput.from_param(getattr(state.param, f"bc{n}"),
                                    name=f"P{n}", step=0.1, start=0.0,
                                    width=110) for n in range(6)]
    sdepth_link = _LogLink(state, "slab_depth", "slab depth d (log scale)",
                           -2.0, 3.0)

    def _faces(*_):
        try:
            star = star_of(state)
        except ValueError:
            return
        phi_w.visible = state.orientation == "rotated"
        for n in range(6):
            amp_w[n].visible = n in star.top
            if n in star.top:
                bc_w[n].name, bc_w[n].visible = f"P{n} at z = 0", True
            elif n in star.bottom:
                bc_w[n].name, bc_w[n].visible = f"P{n} at z = d", True
            else:
                bc_w[n].visible = False

    # -- panes --------------------------------------------------------------
    # Readouts: Bokeh Divs whose text is set in place.  (A Panel HTML pane
    # re-sends all its properties on every update, stylesheet models
    # included, and each such change makes Bokeh walk the whole document:
    # a seventh of the server's time per slider step with 20 sessions.)
    readouts = {name: Div(text="", sizing_mode="stretch_width",
                          styles={"font-size": "13pt"}) for name in PARTS}
    md = {name: pn.pane.Bokeh(div, sizing_mode="stretch_width")
          for name, div in readouts.items()}
    alerts = {v: pn.pane.Alert("", alert_type="warning", visible=False,
                               sizing_mode="stretch_width") for v in VIEWS}
    spec_panes = {k: pn.pane.Bokeh(f, sizing_mode="stretch_width")
                  for k, f in figs.spectrum.items()}

    def _view(name, *plots):
        text, eq = EXPLANATIONS[name]
        return pn.Column(
            pn.pane.Markdown(f"{text}  \n`{eq}`", sizing_mode="stretch_width",
                             styles={"font-size": "13pt"}),
            alerts[name], *plots, sizing_mode="stretch_width")

    tabs = pn.Tabs(
        (VIEWS["phase"], _view("phase", pn.pane.Bokeh(figs.phase),
                               md["phase"])),
        (VIEWS["spectrum"], _view("spectrum", spec_panes["linear"],
                                  spec_panes["log"], md["spectrum"])),
        (VIEWS["response"], _view("response", pn.pane.Bokeh(figs.response),
                                  md["response"])),
        (VIEWS["map"], _view("map", pn.pane.Bokeh(figs.map), md["map"],
                             md["map_marker"])),
        (VIEWS["slab"], _view("slab", pn.pane.Bokeh(figs.slab),
                              pn.pane.Bokeh(figs.slab_stress), md["slab"])),
        dynamic=False, sizing_mode="stretch_width")
    view_names = list(VIEWS)
    tabs.active = view_names.index(state.view)

    def _tab(event):
        state.view = view_names[event.new]

    def _view_changed(event):
        tabs.active = view_names.index(event.new)
        download.filename = f"dfcn_{event.new}.csv"

    tabs.param.watch(_tab, "active")

    # -- rendering ----------------------------------------------------------
    def render(name, data):
        if name == "_sync":
            sources["sync"].data = dict(data.sources["sync"])
            return
        part = PARTS[name]
        if data.meta.get("busy"):           # slow part still computing
            alerts[part.view].param.update(object=data.message,
                                           alert_type="info", visible=True)
            return
        for src in part.sources:
            cols = data.sources.get(src)
            if cols is None:
                cols = {k: [] for k in sources[src].data}
            sources[src].data = dict(cols)
        if name in figs.readout_titles:
            text = "\n".join(f"{k}: {v}" for k, v in data.readouts.items())
            for t in figs.readout_titles[name]:
                t.text = text
        else:
            readouts[name].text = _readout_html(
                data.readouts, sep=" · " if name == "fixed" else "<br>")
        if part.view is not None and name != "map_marker":
            alerts[part.view].param.update(
                object=data.message or "", alert_type="warning",
                visible=data.message is not None)
        if name == "spectrum":
            for k, f in figs.spectrum.items():
                f.visible = k == state.q_scale
        elif name == "response" and "labels" in data.meta:
            figs.response.xaxis.axis_label, figs.response.yaxis.axis_label = \
                data.meta["labels"]
        elif name == "phase" and "window" in data.meta:
            w = data.meta["window"]
            figs.phase.x_range.update(start=0.0, end=w)
            figs.phase.y_range.update(start=0.0, end=w)
        elif name == "map" and "high" in data.meta:
            figs.mapper.low, figs.mapper.high = data.meta["low"], \
                data.meta["high"]
            x, z = data.meta["x"], data.meta["z"]
            figs.map.x_range.start, figs.map.x_range.end = x[0], x[-1]
            figs.map.y_range.start, figs.map.y_range.end = z[-1], z[0]

    # The tab follows the state before the scene redraws (one message).
    state.param.watch(_view_changed, "view")
    doc = pn.state.curdoc
    if doc is not None and doc.session_context is not None:
        # Slow parts (numerical slab solves, responses near p = 1) run in
        # this session's worker thread; their results come back on the
        # event loop.
        pool = ThreadPoolExecutor(max_workers=1,
                                  thread_name_prefix="dfcn-slow")

        def defer(fn):
            def run():
                with set_curdoc(doc), pn.io.hold(doc):
                    fn()
            doc.add_next_tick_callback(run)

        pn.state.on_session_destroyed(
            lambda ctx: pool.shutdown(wait=False, cancel_futures=True))
        scene = Scene(state, render, hold=pn.io.hold, background=pool,
                      defer=defer)
    else:
        scene = Scene(state, render, hold=pn.io.hold)
    state.param.watch(_faces, ["orientation", "phi_deg"])
    _faces()

    download = pn.widgets.FileDownload(
        callback=lambda: io.StringIO(scene.csv()),
        filename=f"dfcn_{state.view}.csv", label="CSV of the data on screen",
        button_type="success", sizing_mode="stretch_width")

    # -- layout ---------------------------------------------------------------
    def card(title, *objs, collapsed=False):
        return pn.Card(*objs, title=title, collapsed=collapsed,
                       sizing_mode="stretch_width")

    sidebar = [
        figure_w,
        card("Star and fixed point", orient_w, phi_w, p_link.widget, tilt_w),
        card("Load and depth (response)", z_link.widget, load_w,
             pn.FlexBox(*amp_w), width_link.widget, rscale_w,
             mapd_link.widget),
        card("Spectrum", qmax_link.widget, qscale_w),
        card("Slab", pn.FlexBox(*bc_w), sdepth_link.widget),
        download,
    ]
    header = md["fixed"]
    # Keep the sync counter in the document (a source is only sent to the
    # browser when a model refers to it).
    figs.phase.tags = [sources["sync"]]
    template = pn.template.FastListTemplate(
        title="dfcn explorer: directed force chain networks",
        sidebar=sidebar, main=[header, tabs], sidebar_width=380,
        accent="#1f77b4", header_background="#1f77b4", design=_OfflineFast,
        # No busy spinner: it costs two extra messages per slider step.
        busy_indicator=None,
        font="system-ui, sans-serif")
    if refresh:
        scene.refresh()
    return template, scene
