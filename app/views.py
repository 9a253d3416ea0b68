"""The page: Panel widgets and layout, built once per session.

:func:`build` makes everything for one session from the registry of views
(:data:`app.scene.VIEWS`): one named ColumnDataSource per source of each
part (``Bokeh.documents[0].get_model_by_name("response")`` etc. in the
page), each view's figures (:mod:`app.figures`), its tab, the sidebar
widgets and the template, and the session's :class:`~app.scene.Scene`.
Figures and sources are never rebuilt: a change replaces ``source.data``
in place, all sources of one change inside one ``pn.io.hold`` (one
message).

Slow parts run in killable child processes (:mod:`app.work`): a visible
"Cancel the solve" button stops them, a new input supersedes them, and
closing the tab kills them.  :func:`sync_url` keeps the scene in the
address bar (:mod:`app.url`).

Widgets on logarithmic sliders (p - 1, z, width, q_max, depths) hold
``log10`` of the value; the state keeps the value itself.
"""

from __future__ import annotations

import html
import io
import math
import threading
import time
import urllib.parse

import panel as pn
from bokeh.models import ColumnDataSource, CustomJSTickFormatter, Div, Title
from bokeh.models import GlyphRenderer
from panel.io.state import set_curdoc

from . import work
from .scene import PARTS, VIEWS, Scene, star_of
from .state import RANGES, Explorer
from .url import InertLocation, UrlSync, encode

__all__ = ["build", "sync_url", "LiveSlider"]


# The Fast design without its web font: the page loads nothing from outside
# the server (it works offline, and the browser test checks that the console
# stays free of errors).  The class keeps the name "Fast" because Panel
# resolves the design's bundled files by the lower-cased class name.
_OfflineFast = type("Fast", (pn.theme.Fast,), {
    "__module__": __name__,
    "_resources": {k: v for k, v in pn.theme.Fast._resources.items()
                   if k != "font"}})


class LiveSlider(pn.widgets.FloatSlider):
    """A float slider that answers a change at once when the server is idle.

    Panel collects a widget's browser changes for ``Syncable._debounce``
    (50 ms) before processing them; changes arriving meanwhile replace the
    pending value, so the last value is never lost.  Here a change that
    finds the slider's previous change processed more than ``idle_s`` ago
    is processed on the next tick; changes that queued up while the server
    was busy (they arrive right after it finished) wait the usual 50 ms and
    coalesce, so a fast drag cannot queue a solve per mouse move.
    ``_debounce`` and ``_change_event`` are Panel internals (pinned by
    ``tests/test_app_model.py::test_panel_debounce_internal``).
    """

    idle_s = 0.005

    @property
    def _debounce(self):
        idle = time.monotonic() - getattr(self, "_done", -math.inf)
        return 0 if idle > self.idle_s else 50

    def _change_event(self, doc):
        try:
            super()._change_event(doc)
        finally:
            self._done = time.monotonic()


def _readout_html(readouts, sep="<br>"):
    """Readouts as HTML (the text of a Div: no Markdown parsing per update)."""
    return sep.join(f"<b>{html.escape(k)}</b>: {html.escape(v)}"
                    for k, v in readouts.items())


class _LogLink:
    """Two-way link of a log10 slider and a state value ``offset + 10**v``
    over the control's range (:data:`app.state.RANGES`).

    With ``zero = (v0, label)`` the range starts at ``offset`` itself
    (``p = 1``): the slider runs from ``10**v0`` and its first notch, one
    step below, is ``offset``, shown as ``label``.
    """

    def __init__(self, state, pname, label, *, offset=0.0, step=0.01,
                 digits=4, zero=None):
        self.state, self.pname, self.offset = state, pname, offset
        lo, hi = RANGES[pname]
        self.zero = zero
        if zero is None:
            self.lo = self.first = math.log10(lo - offset)
            at_zero = ""
        else:
            self.first = float(zero[0])
            self.lo = self.first - step
            at_zero = (f"if (tick < {self.lo + 0.5 * step!r}) "
                       f"return {zero[1]!r}; ")
        self.hi = math.log10(hi - offset)
        self.step = step
        fmt = CustomJSTickFormatter(
            code=f"{at_zero}return (Math.pow(10, tick) + {offset!r})"
                 f".toPrecision({digits})")
        self.widget = LiveSlider(
            name=label, start=self.lo, end=self.hi, step=step, format=fmt,
            value=self._to(getattr(state, pname)),
            sizing_mode="stretch_width")
        self._busy = False
        self.widget.param.watch(self._from_widget, "value")
        state.param.watch(self._from_state, pname)

    def _to(self, value):
        d = float(value) - self.offset
        if not (d > 0 and math.isfinite(d)):
            return self.lo
        return min(max(math.log10(d), self.first), self.hi)

    def _from_widget(self, event):
        if self._busy:
            return
        self._busy = True
        try:
            lo, hi = RANGES[self.pname]
            if self.zero is not None and \
                    event.new < self.first - 0.5 * self.step:
                v = lo
            else:
                # 12 digits: the slider's log step is far coarser, and the
                # URL reads z=5.0, not z=5.000000000000001.
                v = float(f"{self.offset + 10.0 ** event.new:.12g}")
            setattr(self.state, self.pname, min(max(v, lo), hi))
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


class _NumberLink:
    """Two-way link of a number field and a state value; an empty or
    out-of-range entry leaves the value as it was and says so."""

    def __init__(self, state, pname, label, notify):
        self.state, self.pname, self.notify = state, pname, notify
        self.lo, self.hi = RANGES[pname]
        self.widget = pn.widgets.FloatInput(
            name=label, value=getattr(state, pname), step=0.1, start=self.lo,
            end=self.hi, width=110)
        self._busy = False
        self.widget.param.watch(self._from_widget, "value")
        state.param.watch(self._from_state, pname)

    def _from_widget(self, event):
        if self._busy:
            return
        v = event.new
        if v is None or not (isinstance(v, (int, float))
                             and self.lo <= v <= self.hi):
            kept = getattr(self.state, self.pname)
            self.notify(f"{self.widget.name}: "
                        f"{'empty' if v is None else v} is not a number from "
                        f"{self.lo:g} to {self.hi:g}; kept {kept:g}.")
            self._set_widget(kept)
            return
        self.notify(None)
        self._busy = True
        try:
            setattr(self.state, self.pname, float(v))
        finally:
            self._busy = False

    def _set_widget(self, v):
        self._busy = True
        try:
            self.widget.value = v
        finally:
            self._busy = False

    def _from_state(self, event):
        if not self._busy:
            self._set_widget(event.new)


def sync_url(state, location=None):
    """Keep the scene in the address bar (see :mod:`app.url`).

    Applies the URL's valid values to the state at once (call this before
    :func:`build`, i.e. before anything is computed); refused values are
    shown on the page by :func:`build` and dropped from the address bar.
    The query is read from the session's HTTP request, not through
    ``pn.state.location`` (Panel's own parser turns digit strings into
    Python ints and fails on a value of more than 4300 digits);
    ``location`` (anything with a ``search``) overrides it.  Returns the
    :class:`app.url.UrlSync` (also kept as ``state.url_sync``).
    """
    doc = pn.state.curdoc
    ctx = doc.session_context if doc is not None else None
    if location is not None:
        search = getattr(location, "search", "") or ""
    elif ctx is not None and ctx.request is not None:
        query = urllib.parse.urlsplit(ctx.request.uri or "").query
        search = f"?{query}" if query else ""
    else:
        search = ""
    sync = UrlSync(state, doc if ctx is not None else None, search)
    state.url_sync = sync
    if ctx is not None:
        # The template embeds a Location model: give it one that never
        # parses the query (see app.url.InertLocation).
        pn.state._locations[doc] = InertLocation(search=encode(state))
    return sync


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
    sync = getattr(state, "url_sync", None)
    sources = {name: ColumnDataSource(data={c: [] for c in cols}, name=name)
               for part in PARTS.values()
               for name, cols in part.sources.items()}
    sources["sync"] = ColumnDataSource(data={"n": [0]}, name="sync")
    figs = {name: view.figures(sources) for name, view in VIEWS.items()}

    # Readouts of the views driven by live sliders are drawn on the canvas
    # (a title below the plot); the others are Bokeh Divs whose text is
    # set in place (a Panel HTML pane re-sends its stylesheets per update).
    titles, readouts = {}, {}
    for name, part in PARTS.items():
        if part.canvas_readouts:
            titles[name] = []
            for f in figs[part.view].plots:
                t = Title(text="", text_font_size="12pt",
                          text_font_style="normal", align="left")
                f.add_layout(t, "below")
                titles[name].append(t)
        else:
            readouts[name] = Div(text="", sizing_mode="stretch_width",
                                 styles={"font-size": "13pt"})
    # No per-renderer copies of each glyph for the unselected and muted
    # states: fewer models for the server to walk per message.
    for fig in figs.values():
        for f in fig.plots:
            for r in f.renderers:
                if isinstance(r, GlyphRenderer):
                    r.nonselection_glyph = r.muted_glyph = "auto"

    # -- notices (refused input) --------------------------------------------
    notices = {}
    notice_w = pn.pane.Alert("", alert_type="warning", visible=False,
                             sizing_mode="stretch_width")

    def notify(key, text):
        if text:
            notices[key] = text
        else:
            notices.pop(key, None)
        notice_w.param.update(
            object="\n".join(f"- {html.escape(t)}" for t in notices.values()),
            visible=bool(notices))

    def url_problems(problems):
        notify("url", "From the link, ignored: " + "; ".join(problems)
               if problems else None)

    if sync is not None:
        url_problems(sync.problems)
        sync.on_problems = url_problems

    # -- widgets ------------------------------------------------------------
    W = pn.widgets
    figure_w = W.Select.from_param(state.param.figure, name="Preset (figure "
                                   "of the paper)", sizing_mode="stretch_width")
    orient_w = W.RadioButtonGroup.from_param(state.param.orientation,
                                             name="star orientation",
                                             button_type="primary",
                                             button_style="outline")
    phi_w = LiveSlider.from_param(state.param.phi_deg, name="rotation φ "
                                  "(degrees; −30 horizontal, 0 vertical)",
                                  step=0.5, sizing_mode="stretch_width")
    p_link = _LogLink(state, "p", "fixed point p = P1 (log scale of p − 1; "
                      "left end: p = 1, the isotropic point)",
                      offset=1.0, digits=5, zero=(-4.0, "1 (isotropic)"))
    tilt_w = LiveSlider.from_param(state.param.tilt_deg,
                                   name="tilt of the fixed point (degrees, "
                                   "general fixed set)",
                                   start=RANGES["tilt_deg"][0],
                                   end=RANGES["tilt_deg"][1], step=0.5,
                                   sizing_mode="stretch_width")
    z_link = _LogLink(state, "z", "depth z (log scale)")
    load_w = W.Select.from_param(state.param.load, name="load",
                                 sizing_mode="stretch_width")
    amp_l = [_NumberLink(state, f"amp{n}", f"amplitude of P{n}",
                         lambda t, n=n: notify(f"amp{n}", t))
             for n in range(6)]
    width_link = _LogLink(state, "width", "load width w (log scale)")
    rscale_w = W.RadioButtonGroup.from_param(state.param.response_scale,
                                             name="response scale",
                                             button_type="primary",
                                             button_style="outline")
    mapd_link = _LogLink(state, "map_depth", "map depth (log scale)")
    qmax_link = _LogLink(state, "q_max", "largest wavenumber q (log scale)")
    qscale_w = W.RadioButtonGroup.from_param(state.param.q_scale,
                                             name="spectrum axes",
                                             button_type="primary",
                                             button_style="outline")
    bc_l = [_NumberLink(state, f"bc{n}", f"P{n}",
                        lambda t, n=n: notify(f"bc{n}", t))
            for n in range(6)]
    sdepth_link = _LogLink(state, "slab_depth", "slab depth d (log scale)")
    amp_w = [link.widget for link in amp_l]
    bc_w = [link.widget for link in bc_l]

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

    # -- one tab per view ---------------------------------------------------
    alerts = {v: pn.pane.Alert("", alert_type="warning", visible=False,
                               sizing_mode="stretch_width") for v in VIEWS}
    cancels = {v: W.Button(name="Cancel the solve", button_type="danger",
                           visible=False, width=180) for v in VIEWS}
    tabs = []
    for name, view in VIEWS.items():
        text, eq = view.explanation
        panes = [pn.pane.Bokeh(f, sizing_mode="stretch_width")
                 for f in figs[name].plots]
        panes += [pn.pane.Bokeh(readouts[p.name], sizing_mode="stretch_width")
                  for p in view.parts if p.name in readouts]
        tabs.append((view.title, pn.Column(
            pn.pane.Markdown(f"{text}  \n`{eq}`", sizing_mode="stretch_width",
                             styles={"font-size": "13pt"}),
            pn.Row(alerts[name], cancels[name], sizing_mode="stretch_width"),
            *panes, sizing_mode="stretch_width")))
    tabs = pn.Tabs(*tabs, dynamic=False, sizing_mode="stretch_width")
    view_names = list(VIEWS)
    tabs.active = view_names.index(state.view)

    def _tab(event):
        state.view = view_names[event.new]

    def _view_changed(event):
        tabs.active = view_names.index(event.new)
        download.filename = f"dfcn_{event.new}.csv"

    tabs.param.watch(_tab, "active")

    # -- rendering ----------------------------------------------------------
    scene = None

    def _cancel_shown(view):
        cancels[view].visible = any(scene.busy(p.name)
                                    for p in VIEWS[view].parts)

    def render(name, data):
        if name == "_sync":
            sources["sync"].data = dict(data.sources["sync"])
            return
        part = PARTS[name]
        view = part.view
        if data.meta.get("busy"):           # slow part still computing
            alerts[view].param.update(object=data.message,
                                      alert_type="info", visible=True)
            cancels[view].visible = True
            return
        for src, cols in part.sources.items():
            got = data.sources.get(src)
            sources[src].data = dict(got) if got is not None else \
                {c: [] for c in cols}
        text = "\n".join(f"{k}: {v}" for k, v in data.readouts.items())
        for t in titles.get(name, ()):
            t.text = text
        if name in readouts:
            readouts[name].text = _readout_html(
                data.readouts, sep=" · " if view is None else "<br>")
        if view is None:
            return
        if data.message is not None or part is VIEWS[view].parts[0]:
            alerts[view].param.update(
                object=data.message or "", alert_type="warning",
                visible=data.message is not None)
        _cancel_shown(view)
        figs[view].show(name, data, state)

    # The tab follows the state before the scene redraws (one message).
    state.param.watch(_view_changed, "view")
    doc = pn.state.curdoc
    if doc is not None and doc.session_context is not None:
        jobs = work.Jobs()
        closed = threading.Event()

        def defer(fn):
            # From the jobs' watcher thread: onto the event loop, unless
            # the session has gone (then nothing reaches its document).
            if closed.is_set():
                return

            def run():
                if not closed.is_set():
                    with set_curdoc(doc), pn.io.hold(doc):
                        fn()
            doc.add_next_tick_callback(run)

        def destroyed(ctx):
            closed.set()
            jobs.close()

        pn.state.on_session_destroyed(destroyed)
        scene = Scene(state, render, hold=pn.io.hold, jobs=jobs, defer=defer)
        if sync is not None:
            pn.state.onload(sync.start)
    else:
        scene = Scene(state, render, hold=pn.io.hold)
    for name, button in cancels.items():
        button.on_click(lambda event, v=name: scene.cancel(v))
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
    header = pn.pane.Bokeh(readouts["fixed"], sizing_mode="stretch_width")
    # Keep the sync counter and the URL sources in the document (a source
    # is only sent to the browser when a model refers to it).
    keep = [sources["sync"]]
    if sync is not None:
        keep += [sync.source, sync.back]
    figs["phase"].plots[0].tags = keep
    template = pn.template.FastListTemplate(
        title="dfcn explorer: directed force chain networks",
        sidebar=sidebar,
        main=[pn.Column(notice_w, header, sizing_mode="stretch_width"), tabs],
        sidebar_width=380,
        accent="#1f77b4", header_background="#1f77b4", design=_OfflineFast,
        # No busy spinner: it costs two extra messages per slider step.
        busy_indicator=None,
        font="system-ui, sans-serif")
    if refresh:
        scene.refresh()
    return template, scene
