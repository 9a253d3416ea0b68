"""The scene in the address bar: validated decoding, encoding, history.

:func:`decode` turns a query string into control values, checking each one
against its control (:data:`app.state.RANGES`, the selectors' choices)
before anything computes: valid values are kept, each invalid one is
reported in words and dropped (one bad value never discards the others);
nothing is parsed as a Python int, so no digit string can overflow.
:func:`encode` writes the controls that differ from the defaults (or the
preset's name, while a figure preset is shown).

:class:`UrlSync` keeps the browser's address bar equal to the state,
pushed from the server (no browser message needed):

* history model: a discrete change (a button, a selector, a number field,
  a preset, a tab) pushes a history entry; a slider drag pushes one entry at
  its first step and replaces it while the drag goes on (changes of slider
  controls less than :data:`DRAG_S` apart);
* Back / Forward (``popstate``) send the entry's query back to the server,
  which restores that scene (and reports what it could not take);
* the address bar is written once the controls have been still for
  ``delay_ms`` (one write per pause of a drag, not one per step).
"""

from __future__ import annotations

import re
import time
import urllib.parse

import param
from bokeh.models import ColumnDataSource, CustomJS
from panel.io.location import Location

from .state import (CONTROLS, CUSTOM, DEFAULTS, FIGURE_PRESETS, RANGES,
                    Explorer)

__all__ = ["decode", "encode", "apply", "UrlSync", "InertLocation", "SLIDERS", "DRAG_S"]

#: Controls on sliders: their changes during a drag replace the entry.
SLIDERS = frozenset({"phi_deg", "p", "tilt_deg", "z", "width", "map_depth",
                     "q_max", "slab_depth"})
#: Slider changes closer than this (seconds) are one drag.
DRAG_S = 2.0

_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d{1,4})?")
_MAX_QUERY = 16000


def _short(text, n=24):
    text = str(text)
    return text if len(text) <= n else text[:n] + "…"


def _num(v):
    return f"{v:g}"


def decode(search):
    """Control values from a query string, and the problems found.

    Parameters
    ----------
    search : str
        The query (``"?p=2&z=5"``; the leading ``?`` is optional).

    Returns
    -------
    values : dict
        ``{control: value}`` of the valid entries (``"figure"`` for a
        preset's name); a repeated key keeps its last value.
    problems : list of str
        One sentence per refused entry, for the page.
    """
    problems = []
    search = (search or "").lstrip("?")
    if len(search) > _MAX_QUERY:
        return {}, [f"the link's settings are too long ({len(search)} "
                    f"characters, at most {_MAX_QUERY}): all ignored"]
    try:
        pairs = urllib.parse.parse_qsl(search, keep_blank_values=True,
                                       max_num_fields=100)
    except ValueError:
        return {}, ["the link has more than 100 settings: all ignored"]
    values = {}
    for key, raw in pairs:
        if key == "figure":
            if raw in FIGURE_PRESETS:
                values[key] = raw
            else:
                problems.append(f"figure={_short(raw)!s} is not a preset: "
                                "ignored")
            continue
        if key not in CONTROLS:
            problems.append(f"'{_short(key)}' is not a setting: ignored")
            continue
        p = Explorer.param[key]
        if isinstance(p, param.Selector):
            if raw in p.objects:
                values[key] = raw
            else:
                problems.append(f"{key}={_short(raw)} refused: {key} is one "
                                f"of {', '.join(p.objects)}")
            continue
        lo, hi = RANGES[key]
        allowed = f"{key} is a number from {_num(lo)} to {_num(hi)}"
        if not _NUMBER.fullmatch(raw.strip()):
            problems.append(f"{key}={_short(raw)} refused: {allowed}")
            continue
        v = float(raw)
        if not lo <= v <= hi:
            problems.append(f"{key}={_short(raw)} refused: {allowed}")
            continue
        values[key] = v
    return values, problems


def encode(state):
    """The query string of the state's scene (``""`` for the default)."""
    if state.figure != CUSTOM:
        items = {"figure": state.figure}
        if state.view != FIGURE_PRESETS[state.figure]["view"]:
            items["view"] = state.view
    else:
        items = {c: getattr(state, c) for c in CONTROLS
                 if getattr(state, c) != DEFAULTS[c]}
    if not items:
        return ""
    return "?" + urllib.parse.urlencode(
        {k: repr(float(v)) if isinstance(v, (int, float)) else v
         for k, v in items.items()})


def apply(state, values, *, reset=False):
    """Set the state to ``values`` (from :func:`decode`); ``reset`` starts
    from the defaults (a history entry holds the whole scene)."""
    values = dict(values)
    figure = values.pop("figure", None)
    if figure is not None:
        state.figure = figure
        state.param.update(**values)
    elif reset:
        state.param.update(figure=CUSTOM, **{**DEFAULTS, **values})
    else:
        state.param.update(**values)


class InertLocation(Location):
    """Panel's ``Location`` that never parses the query.

    Panel's templates embed a Location model; Panel's own query parser
    turns digit strings into Python ints (a value of more than 4300 digits
    raises) each time the browser reports its URL.  The explorer does not
    use ``Location.sync`` (:class:`UrlSync` owns the address bar), so the
    hook is a no-op here.  ``Location._update_synced`` is a Panel internal,
    pinned by ``tests/test_app_model.py::test_panel_location_internals``.
    """

    def _update_synced(self, event=None):
        pass


_PUSH_JS = """
const d = source.data;
const search = d.search[0], mode = d.mode[0];
if (!window.dfcnHistory) {
  window.dfcnHistory = true;
  window.addEventListener('popstate', () => {
    back.data = {search: [window.location.search], n: [Date.now()]};
  });
}
if (search !== window.location.search) {
  const url = window.location.pathname + search + window.location.hash;
  if (mode === 'push') history.pushState(null, '', url);
  else history.replaceState(null, '', url);
}
"""


class UrlSync:
    """Keep the address bar and the state equal (see the module docstring).

    Parameters
    ----------
    state : Explorer
    doc : bokeh.document.Document or None
        The session's document (None: decode only, no browser).
    search : str
        The query the page was opened with.
    delay_ms : int
        Quiet time before the address bar is written.
    on_problems : callable, optional
        ``on_problems(list of str)`` after the browser's URL was applied
        (Back / Forward).

    Attributes
    ----------
    source, back : ColumnDataSource
        ``url`` (server -> browser: the query and push / replace) and
        ``url_back`` (browser -> server: the query after Back / Forward).
    problems : list of str
        What the opening URL held that was refused.
    """

    def __init__(self, state, doc=None, search="", *, delay_ms=150,
                 on_problems=None):
        self.state, self.doc, self.delay_ms = state, doc, delay_ms
        self.on_problems = on_problems
        values, self.problems = decode(search)
        apply(state, values)
        self.source = ColumnDataSource(
            data={"search": [search or ""], "mode": ["replace"], "n": [0]},
            name="url")
        self.back = ColumnDataSource(data={"search": [], "n": []},
                                     name="url_back")
        self.source.js_on_change("data", CustomJS(
            args={"source": self.source, "back": self.back}, code=_PUSH_JS))
        self.back.on_change("data", self._from_browser)
        self._pending = None
        self._changed = set()
        self._last_slider = -1e9
        self._restoring = False
        self.pushes = 0
        state.param.watch(self._on_state, [*CONTROLS, "figure"])

    def start(self):
        """Write the address bar now (valid values only, replace)."""
        self._write("replace")

    # -- server -> browser --------------------------------------------------
    def _on_state(self, *events):
        if self._restoring or self.doc is None:
            return
        self._changed.update(e.name for e in events)
        if self._pending is not None:
            try:
                self.doc.remove_timeout_callback(self._pending)
            except ValueError:
                pass
        self._pending = self.doc.add_timeout_callback(self._flush,
                                                      self.delay_ms)

    def _flush(self):
        self._pending = None
        changed, self._changed = self._changed, set()
        now = time.monotonic()
        drag = changed <= SLIDERS and now - self._last_slider < DRAG_S
        if changed <= SLIDERS:
            self._last_slider = now
        else:
            self._last_slider = -1e9
        self._write("replace" if drag else "push")

    def _write(self, mode):
        search = encode(self.state)
        self.pushes += 1
        self.source.data = {"search": [search], "mode": [mode],
                            "n": [self.pushes]}

    # -- browser -> server (Back / Forward) ---------------------------------
    def _from_browser(self, attr, old, new):
        if not new.get("search"):
            return
        values, problems = decode(new["search"][0])
        self._restoring = True
        try:
            apply(self.state, values, reset=True)
        finally:
            self._restoring = False
        if self.on_problems is not None:
            self.on_problems(problems)
        if problems:
            self._write("replace")
