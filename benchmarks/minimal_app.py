"""The latency floor: a minimal Panel app (one slider, one 1000-point line).

Served by ``benchmarks/app_latency.py`` (``panel serve
benchmarks/minimal_app.py``) side by side with the explorer: a slider change
replaces the line's ColumnDataSource data in place, like the explorer does.
``?live=1`` uses the explorer's slider (``app.views.LiveSlider``: no 50 ms
wait after a quiet spell) instead of Panel's ``FloatSlider``.
"""

import numpy as np
import panel as pn
from bokeh.models import ColumnDataSource
from bokeh.plotting import figure

pn.extension()

X = np.linspace(0.0, 10.0, 1000)


def build():
    source = ColumnDataSource(data={"x": X, "y": np.sin(X)}, name="line")
    fig = figure(height=400, sizing_mode="stretch_width", title="minimal app")
    fig.line("x", "y", source=source)
    live = (pn.state.session_args or {}).get("live") == [b"1"]
    if live:
        from app.views import LiveSlider as Slider
    else:
        Slider = pn.widgets.FloatSlider
    slider = Slider(name="phase", start=0.0, end=10.0, step=0.01, value=0.0)

    def update(event):
        source.data = {"x": X, "y": np.sin(X + event.new)}

    slider.param.watch(update, "value")
    return pn.Column(slider, pn.pane.Bokeh(fig), sizing_mode="stretch_width")


build().servable(title="minimal app")
