"""The served explorer in headless Chromium (``panel serve app``).

* the page loads with no console errors and draws the visible view;
* changing each control updates exactly the views (named ColumnDataSources)
  that depend on it, and hidden views stay untouched until shown;
* a URL with state reopens that state; the page's own URL after a change
  reopens the same scene;
* input the model rejects shows a message and the session stays alive;
* the CSV download holds the data on screen;
* numerical slabs (vertical, rotated; deep ones) are drawn as promptly as
  the rest of the page, and what is drawn is a solution (faces, stresses);
* the README screenshot ``docs/screenshot.png`` (Fig. hvcontour preset);
* the server logged no traceback.
"""

import csv
import io
import math
import re
import time

import numpy as np
import pytest

pytestmark = pytest.mark.browser

sync_api = pytest.importorskip("playwright.sync_api")

from app._driver import ROOT, open_app, serve  # noqa: E402
from app.scene import PARTS, VIEWS  # noqa: E402
from app.state import FIGURE_PRESETS  # noqa: E402

VIEW_INDEX = {v: i for i, v in enumerate(VIEWS)}
WATCHED = sorted({s for p in PARTS.values() for s in p.sources})


@pytest.fixture(scope="module")
def server():
    with serve() as (url, proc):
        yield url, proc
        log = proc.log_path.read_text(errors="replace")
    assert "Traceback" not in log, log[-4000:]


def _sync(page):
    return page.evaluate("() => dfcn.source('sync').data.n[0]")


def _wait_sync(page, before, timeout=60_000):
    page.wait_for_function(f"() => dfcn.source('sync').data.n[0] > {before}",
                           timeout=timeout)


def _set(page, js_model, attr, value):
    """Set a widget's Bokeh property from the page; wait for the server."""
    before = _sync(page)
    if page.evaluate(f"() => {js_model}.{attr}") == value:
        return                                   # no change, no event
    page.evaluate(f"(v) => {{ const m = {js_model}; m.{attr} = v; }}", value)
    _wait_sync(page, before)


def _tabs(page):
    return ("dfcn.models().find(m => m.type.endsWith('Tabs') && "
            f"m.tabs.length == {len(VIEWS)})")


def _slider(title):
    return f"dfcn.find('Slider', {title!r})"


def _show(page, view):
    _set(page, _tabs(page), "active", VIEW_INDEX[view])


def _changed(page):
    return {k for k, v in page.evaluate("() => dfcn.changes").items() if v}


def _reset(page):
    page.evaluate("() => { for (const k in dfcn.changes) dfcn.changes[k] = 0; }")


@pytest.fixture(scope="module")
def page(server, browser):
    url, _ = server
    pg, errors = open_app(browser, url)
    pg.evaluate("(names) => dfcn.watch(names)", WATCHED)
    pg.errors = errors
    yield pg
    pg.close()


def test_page_loads_without_console_errors(page):
    assert page.errors == []
    n = page.evaluate("() => dfcn.source('response').data.x.length")
    assert n > 100
    assert page.get_by_text("P0..P5").count() == 1
    assert page.get_by_text("ν1, ν2").count() == 1


def _log10(v):
    return math.log10(v)


def _radio(index):
    """JS for the index-th RadioButtonGroup of the sidebar (0 orientation,
    1 response scale, 2 spectrum axes)."""
    return ("dfcn.models().filter(m => m.type.endsWith('RadioButtonGroup'))"
            f"[{index}]")


PHASE = set(PARTS["phase"].sources)

# (view, widget JS, attribute, value, sources expected to change)
CASES = [
    ("response", _slider("depth z"), "value", _log10(3.0), {"response"}),
    ("response", _slider("fixed point p"), "value", _log10(1.5),
     {"response"}),
    ("response", _slider("largest wavenumber"), "value", _log10(20.0), set()),
    ("response", _slider("slab depth"), "value", _log10(20.0), set()),
    ("response", _slider("load width"), "value", _log10(0.5), {"response"}),
    ("response", "dfcn.find('Spinner', 'amplitude of P0')", "value", 0.5,
     {"response"}),
    ("response", _slider("map depth"), "value", _log10(8.0), set()),
    ("map", _slider("depth z"), "value", _log10(2.0), {"map_marker"}),
    ("map", _slider("map depth"), "value", _log10(5.0),
     {"map_image", "map_contours", "map_marker"}),
    ("map", _slider("fixed point p"), "value", _log10(2.0),
     {"map_image", "map_contours"}),
    ("spectrum", _slider("depth z"), "value", _log10(5.0), set()),
    ("spectrum", _slider("largest wavenumber"), "value", _log10(5.0),
     {"spectrum", "spectrum_lowq"}),
    ("spectrum", _radio(2), "active", 1,
     {"spectrum", "spectrum_lowq"}),
    ("spectrum", _slider("tilt"), "value", 2.0, {"spectrum", "spectrum_lowq"}),
    ("response", _radio(1), "active", 1, {"response"}),
    ("map", "dfcn.find('CustomSelect', 'load')", "value", "vertical P0 alone",
     {"map_image", "map_contours"}),
    ("map", "dfcn.find('Spinner', 'amplitude of P2')", "value", 0.5, set()),
    ("phase", _slider("slab depth"), "value", _log10(15.0), PHASE),
    ("phase", _slider("depth z"), "value", _log10(4.0), set()),
    ("phase", "dfcn.find('Spinner', 'P2')", "value", 2.0, set()),
    ("slab", _slider("slab depth"), "value", _log10(12.0), {"slab"}),
    ("slab", "dfcn.find('Spinner', 'P4 at z = d')", "value", 2.0, {"slab"}),
    ("slab", _slider("fixed point p"), "value", _log10(3.0), set()),
    ("slab", _slider("depth z"), "value", _log10(1.0), set()),
]


def test_each_control_updates_exactly_its_views(page):
    for view, js, attr, value, expected in CASES:
        _show(page, view)
        _reset(page)
        _set(page, js, attr, value)
        # Slow parts (numerical slab solves) arrive after the first answer.
        page.wait_for_function("(names) => names.every(n => dfcn.changes[n])",
                               arg=sorted(expected), timeout=60_000)
        got = _changed(page)
        assert got == expected, (view, js, value, got)


def test_hidden_view_updates_when_shown(page):
    _show(page, "spectrum")
    _reset(page)
    _set(page, _slider("fixed point p"), "value", _log10(1.25))
    assert _changed(page) == {"spectrum", "spectrum_lowq"}
    _reset(page)
    _show(page, "response")                    # p changed while hidden
    assert _changed(page) == {"response"}
    _reset(page)
    _show(page, "spectrum")                    # up to date: nothing to do
    assert _changed(page) == set()


def test_orientation_updates_the_visible_view(page):
    _show(page, "spectrum")
    _reset(page)
    _set(page, _radio(0), "active", 1)             # vertical
    assert _changed(page) == {"spectrum", "spectrum_lowq"}
    page.get_by_text("star: vertical").wait_for(timeout=10_000)
    # Vertical star: three decaying branches.
    n_dec = page.evaluate("""() => { const d = dfcn.source('spectrum').data;
        let k = 0; for (let j = 0; j < 6; j++)
          if (Array.from(d['re_dec_' + j]).slice(1).every(Number.isFinite)) k++;
        return k; }""")
    assert n_dec == 3
    _set(page, _radio(0), "active", 0)             # back to horizontal


def test_url_with_state_reopens_it(server, browser):
    url, _ = server
    pg, errors = open_app(browser, url + "?view=spectrum&orientation=vertical"
                          "&p=2.0&q_max=5.0&q_scale=log")
    try:
        assert pg.evaluate(f"() => {_tabs(pg)}.active") == VIEW_INDEX["spectrum"]
        q = pg.evaluate("() => Array.from(dfcn.source('spectrum').data.q)")
        assert q[-1] == pytest.approx(5.0) and q[0] == pytest.approx(5e-7)
        assert pg.evaluate(f"() => {_slider('fixed point p')}.value") == \
            pytest.approx(0.0)
        pg.get_by_text("star: vertical").wait_for(timeout=10_000)
        # A change lands in the page's URL, and that URL reopens the scene.
        _set(pg, _slider("depth z"), "value", _log10(7.0))
        _show(pg, "response")
        # (the response view is the default: the URL leaves it out)
        pg.wait_for_function("() => /[?&]z=7\\.0(&|$)/.test(window.location.search)"
                             " && !/view=/.test(window.location.search)",
                             timeout=10_000)
        here = pg.evaluate("() => window.location.href")
        assert re.search(r"[?&]z=7\.0(&|$)", here)
        data = pg.evaluate("() => Array.from(dfcn.source('response').data.szz)")
        pg2, errors2 = open_app(browser, here)
        data2 = pg2.evaluate("() => Array.from(dfcn.source('response').data.szz)")
        assert data2 == data
        pg2.close()
        assert errors == [] and errors2 == []
    finally:
        pg.close()


def test_rejected_input_shows_a_message_and_session_lives(server, browser):
    url, _ = server
    pg, errors = open_app(browser, url + "?view=response&amp0=0&amp1=0")
    try:
        alert = pg.get_by_text(re.compile("Outside the model"))
        alert.first.wait_for(timeout=30_000)
        assert "nonzero" in alert.first.text_content()
        assert pg.evaluate("() => dfcn.source('response').data.x.length") == 0
        _set(pg, "dfcn.find('Spinner', 'amplitude of P0')", "value", 1.0)
        assert pg.evaluate("() => dfcn.source('response').data.x.length") > 0
        assert errors == []
    finally:
        pg.close()


def test_csv_download_holds_the_data_on_screen(page, tmp_path):
    _show(page, "response")
    with page.expect_download(timeout=60_000) as dl:
        page.get_by_text("CSV of the data on screen").click()
    path = tmp_path / "out.csv"
    dl.value.save_as(path)
    text = path.read_text()
    assert dl.value.suggested_filename == "dfcn_response.csv"
    assert "# view = response" in text and "# p = " in text
    body = [ln for ln in text.split("# table: response\n", 1)[1].splitlines()
            if not ln.startswith("#")]
    rows = list(csv.DictReader(io.StringIO("\n".join(body))))
    shown = page.evaluate("""() => { const d = dfcn.source('response').data;
        return {x: Array.from(d.x), szz: Array.from(d.szz)}; }""")
    assert [float(r["x"]) for r in rows] == shown["x"]
    assert [float(r["szz"]) for r in rows] == shown["szz"]


def test_screenshot_of_the_hvcontour_preset(page):
    name = next(k for k in FIGURE_PRESETS if "hvcontour" in k)
    _reset(page)
    before = _sync(page)
    page.evaluate("(v) => { dfcn.find('CustomSelect', 'Preset').value = v; }",
                  name)
    page.wait_for_function("() => dfcn.changes.map_image > 0", timeout=60_000)
    _wait_sync(page, before)
    page.wait_for_function(f"() => {_tabs(page)}.active == {VIEW_INDEX['map']}",
                           timeout=10_000)
    page.wait_for_timeout(1000)             # let the canvas paint
    out = ROOT / "docs" / "screenshot.png"
    out.parent.mkdir(exist_ok=True)
    page.screenshot(path=str(out))
    assert out.stat().st_size > 20_000
    assert page.errors == []


#: The explorer's default boundary data, as the URL would carry them.
DEFAULT_BC = (3.0, 3.0, 1.0, 3.0, 3.0, 1.0)

SLAB_CASES = [
    # (query, entering directions at the top, at the bottom)
    ("orientation=vertical&slab_depth=20", (0, 1, 5), (2, 3, 4)),
    ("orientation=vertical&slab_depth=1000", (0, 1, 5), (2, 3, 4)),
    ("orientation=rotated&phi_deg=-15&slab_depth=100", (0, 1, 5), (2, 3, 4)),
]


@pytest.mark.parametrize("query,top,bottom", SLAB_CASES,
                         ids=[c[0] for c in SLAB_CASES])
def test_numerical_slab_is_drawn_promptly_and_is_a_solution(server, browser,
                                                            query, top, bottom):
    url, _ = server
    t0 = time.monotonic()
    page, errors = open_app(browser, f"{url}?view=slab&{query}")
    try:
        page.wait_for_function("() => dfcn.source('slab').data.z.length > 0",
                               timeout=30_000)
        drawn = time.monotonic() - t0
        assert not page.get_by_text(re.compile("Solving")).is_visible()
        data = page.evaluate("() => { const d = dfcn.source('slab').data;"
                             " const o = {}; for (const k in d) o[k] ="
                             " Array.from(d[k]); return o; }")
    finally:
        page.close()
    # Page load included; the solve itself is a fraction of a second.
    assert drawn < 20.0, drawn
    z = np.asarray(data["z"])
    P = np.array([data[f"P{n}"] for n in range(6)])
    assert z[0] == 0.0 and z[-1] > 0.0
    for n in top:
        assert P[n, 0] == pytest.approx(DEFAULT_BC[n], rel=1e-9), n
    for n in bottom:
        assert P[n, -1] == pytest.approx(DEFAULT_BC[n], rel=1e-9), n
    szz, sxz = np.asarray(data["szz"]), np.asarray(data["sxz"])
    assert np.ptp(szz) <= 1e-9 * np.max(np.abs(szz))
    assert np.ptp(sxz) <= 1e-9 * np.max(np.abs(szz))
    assert np.all(P > 0.0)
