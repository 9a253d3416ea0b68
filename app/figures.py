"""The Bokeh figures of each view (Bokeh only, no Panel, no physics).

Each view of :data:`app.scene.VIEWS` names one class here.  It is built once
per session from the session's named ColumnDataSources; ``plots`` are put in
the view's tab and ``show(part, data, state)`` applies what a part's
:class:`~app.scene.PartData` carries besides its columns (axis labels,
ranges, colour scale).  Sources are updated in place by the page
(``app.views``), never rebuilt.
"""

from __future__ import annotations

from bokeh.models import (Arrow, ColorBar, LinearColorMapper, Range1d,
                          VeeHead)
from bokeh.palettes import Category10_10, Viridis256
from bokeh.plotting import figure

__all__ = ["PhaseFigures", "SpectrumFigures", "ResponseFigures",
           "MapFigures", "SlabFigures"]

COLORS = Category10_10
_TOOLS = "pan,wheel_zoom,box_zoom,reset,save"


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
    """Base: ``plots`` and a ``show`` hook that does nothing."""

    plots: list

    def show(self, part, data, state):
        pass


class PhaseFigures(_Figures):
    """The P1-P3 phase portrait (Fig. traj)."""

    def __init__(self, s):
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
        self.figure = f
        self.plots = [f]

    def show(self, part, data, state):
        if "window" in data.meta:
            w = data.meta["window"]
            self.figure.x_range.update(start=0.0, end=w)
            self.figure.y_range.update(start=0.0, end=w)


class SpectrumFigures(_Figures):
    """kappa(q) on linear and on log axes (Figs. hhspectrum, hvspectrum):
    two figures on the same sources, the axis type being fixed at build."""

    def __init__(self, s):
        self.by_scale = {}
        for scale in ("linear", "log"):
            kw = {"x_axis_type": "log", "y_axis_type": "log"} \
                if scale == "log" else {}
            ylab = "|Re κ|, |Im κ|" if scale == "log" else "Re κ, Im κ"
            f = _fig(f"Spectrum κ(q) ({scale} axes)", x_axis_label="q",
                     y_axis_label=ylab, **kw)
            for j in range(6):
                col = COLORS[j]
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
            self.by_scale[scale] = f
        self.plots = list(self.by_scale.values())

    def show(self, part, data, state):
        for k, f in self.by_scale.items():
            f.visible = k == state.q_scale


class ResponseFigures(_Figures):
    """The stresses at depth z (Figs. hhresponse, hvresponse)."""

    def __init__(self, s):
        f = _fig("Response at depth z", x_axis_label="x", y_axis_label="σ")
        for col, label, c, dash, w in (
                ("szz", "σzz", COLORS[0], "solid", 3),
                ("sxx", "σxx", COLORS[1], "solid", 2),
                ("sxz", "σxz", COLORS[2], "solid", 2),
                ("flamant", "Flamant σzz", "black", "dashed", 1.5),
                ("asym", "two-Gaussian σzz", "#9467bd", "dotted", 2.5)):
            r = f.line("x", col, source=s["response"], color=c,
                       line_dash=dash, line_width=w, legend_label=label)
        self.asymptote = r
        _legend(f)
        self.figure = f
        self.plots = [f]

    def show(self, part, data, state):
        if "labels" in data.meta:
            self.figure.xaxis.axis_label, self.figure.yaxis.axis_label = \
                data.meta["labels"]
        # Not drawn (nor in the legend) where it does not exist (p = 1).
        shown = bool(data.meta.get("asymptote", True))
        if self.asymptote.visible != shown:
            self.asymptote.visible = shown


class MapFigures(_Figures):
    """sigma_zz(x, z) with depth downward (Fig. hvcontour)."""

    def __init__(self, s):
        self.mapper = LinearColorMapper(palette=Viridis256, low=-0.01,
                                        high=0.08)
        f = _fig("σzz(x, z)", x_axis_label="x",
                 y_axis_label="depth z", height=520,
                 y_range=Range1d(6.0, 0.0), x_range=Range1d(-3.0, 3.0))
        f.image("image", x="x", y="y", dw="dw", dh="dh",
                source=s["map_image"], color_mapper=self.mapper)
        f.multi_line("xs", "ys", source=s["map_contours"], color="white",
                     line_width=1, line_alpha=0.8)
        f.line("x", "y", source=s["map_marker"], color="#ff7f0e",
               line_width=2.5, line_dash="dashed")
        f.add_layout(ColorBar(color_mapper=self.mapper, title="σzz"), "right")
        self.figure = f
        self.plots = [f]

    def show(self, part, data, state):
        if "high" in data.meta:
            self.mapper.low, self.mapper.high = data.meta["low"], \
                data.meta["high"]
            x, z = data.meta["x"], data.meta["z"]
            self.figure.x_range.start, self.figure.x_range.end = x[0], x[-1]
            self.figure.y_range.start, self.figure.y_range.end = z[-1], z[0]


class SlabFigures(_Figures):
    """P_n(z) and the stresses of the uniform slab (Figs. soln, solnv)."""

    def __init__(self, s):
        f = _fig("Chain densities P_n(z) (Figs. soln, solnv)",
                 x_axis_label="depth z", y_axis_label="P_n", height=360)
        for n in range(6):
            f.line("z", f"P{n}", source=s["slab"], color=COLORS[n],
                   line_width=2.5, legend_label=f"P{n}",
                   line_dash="solid" if n < 3 else "dashed")
        _legend(f)
        g = _fig("Stress σ(z)", x_axis_label="depth z", y_axis_label="σ",
                 height=300, x_range=f.x_range)
        for col, label, c in (("szz", "σzz", COLORS[0]),
                              ("sxx", "σxx", COLORS[1]),
                              ("sxz", "σxz", COLORS[2])):
            g.line("z", col, source=s["slab"], color=c, line_width=2.5,
                   legend_label=label)
        _legend(g)
        self.plots = [f, g]
