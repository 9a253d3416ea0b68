"""The explorer at p -> 1 and at the isotropic point p = 1.

* ``?p=1`` is a valid scene; the p slider's left end is p = 1, labelled
  as the isotropic point, and a drag to it lands p = 1 in the address bar;
* at p = 1 the response view draws the Flamant comparison and hides the
  two-Gaussian (low-q) one with its reason; sigma_zz(0) at z = 10 agrees
  with the independent quadrature quoted in issue 12;
* near p = 1 the response and map windows are the field's own extent: the
  peak (its width at half maximum) is a sensible fraction of the window,
  the field at the window's edges is small, and the readout gives the
  slow tail outside it.
"""

import math
import re

import numpy as np
import pytest

from app import url
from app.scene import N_MAP_X, PARTS, Scene
from app.state import Explorer

#: The peak's width at half maximum, as a fraction of the window, at least.
PEAK_FRACTION = 0.03
#: |sigma_zz| at the window's edges, relative to the peak, at most.
EDGE_FRACTION = 0.02


def _half_max_fraction(x, y):
    """(width where |y| >= max / 2) / (window width), and the edge level."""
    x, a = np.asarray(x, float), np.abs(np.asarray(y, float))
    sel = x[a >= 0.5 * a.max()]
    edge = max(a[0], a[-1]) / a.max()
    return (sel.max() - sel.min()) / (x.max() - x.min()), edge


def _scene(**values):
    sc = Scene(Explorer(**values))
    sc.refresh()
    return sc


# -- the model (no browser) ----------------------------------------------------

def test_p_1_is_a_valid_scene_in_the_url():
    values, problems = url.decode("?p=1&view=map")
    assert values == {"p": 1.0, "view": "map"} and problems == []
    _, problems = url.decode("?p=0.999")
    assert problems == ["p=0.999 refused: p is a number from 1 to 1001"]


def test_isotropic_point_matches_the_independent_quadrature():
    # Issue 12's independent quadrature: horizontal star, P0 = P1 =
    # exp(-x^2 / 0.4) (a load of zero net force), z = 10:
    # sigma_zz(0) = 0.0036870.
    sc = _scene(view="response", p=1.0, z=10.0)
    assert sc.current["fixed"].readouts["fixed point"] == \
        "p = 1, the isotropic point (A = 0)"
    cols = sc.current["response"].sources["response"]
    assert np.interp(0.0, cols["x"], cols["szz"]) == \
        pytest.approx(0.0036870, abs=2e-7)


def test_isotropic_point_shows_flamant_and_says_why_no_two_gaussian():
    sc = _scene(view="response", orientation="vertical", p=1.0, z=2.0,
                amp0=1.0, amp1=0.0, width=0.09)
    data = sc.current["response"]
    assert data.message is None
    cols = data.sources["response"]
    fl, szz = cols["flamant"], cols["szz"]
    # At p = 1 the response carries no net force (force balance: the
    # integral of sigma_zz over all x is 0, the core's positive force
    # balanced by the algebraic tails), so Flamant's half-plane under the
    # same force is drawn, and is 0; the readout says why.
    assert data.readouts["total force (Fz, Fx)"] == "0, 0"
    assert np.max(np.abs(fl)) < 1e-12 * np.max(np.abs(szz))    # rounding
    assert "the net force is 0" in data.readouts["Flamant"]
    assert np.all(np.isnan(cols["asym"])) and not data.meta["asymptote"]
    assert "does not exist at the isotropic point" in \
        data.readouts["two-Gaussian asymptote"]
    assert szz.max() > 0 and szz.min() < 0          # core and negative tails
    # Near p = 1 the net force is small but not 0: Flamant integrates to
    # it, and the two-Gaussian form is drawn again.
    sc.state.p = 1.001
    data = sc.current["response"]
    cols = data.sources["response"]
    force = float(data.readouts["total force (Fz, Fx)"].split(",")[0])
    assert force > 0 and "Flamant" not in data.readouts
    assert 0.9 * force < float(np.trapezoid(cols["flamant"], cols["x"])) \
        < force
    assert data.meta["asymptote"] and np.all(np.isfinite(cols["asym"]))


@pytest.mark.parametrize("p", [1.0, 1.0001, 1.001, 3.0])
@pytest.mark.parametrize("z", [0.1, 1.0, 10.0])
def test_response_window_is_the_fields_own_extent(p, z):
    sc = _scene(view="response", p=p, z=z)
    data = sc.current["response"]
    assert data.message is None
    cols = data.sources["response"]
    frac, edge = _half_max_fraction(cols["x"], cols["szz"])
    assert frac >= PEAK_FRACTION, (p, z, frac)
    assert edge <= EDGE_FRACTION, (p, z, edge)
    assert "of its peak" in data.readouts["window"]
    tail = data.readouts["slow tail"]
    assert re.match(r"outside, at most [0-9.]+% of the peak", tail)
    assert ("algebraic at the isotropic point" in tail) == (p == 1.0)
    if p != 1.0:
        assert re.search(r"range D/c = [0-9.e+]+", tail)


@pytest.mark.parametrize("p", [1.0, 1.0001, 1.001])
def test_map_window_is_the_fields_own_extent(p):
    sc = _scene(view="map", p=p, map_depth=6.0)
    data = sc.current["map"]
    assert data.message is None
    img = data.sources["map_image"]["image"][0]
    x = data.meta["x"]
    # The window is the extent at the largest depth (shallower, the peak
    # is narrower, as it is).
    frac, edge = _half_max_fraction(x, img[-1])
    assert frac >= PEAK_FRACTION and edge <= EDGE_FRACTION, (p, frac, edge)
    assert re.match(r"outside, at most [0-9.]+% of the peak",
                    data.readouts["slow tail"])
    # The image is placed on the window it was computed on.
    geo = data.sources["map_image"]
    assert geo["x"][0] == x[0] and geo["dw"][0] == pytest.approx(x[-1] - x[0])


@pytest.mark.parametrize("p", [1.0, 1.001])
def test_map_preview_near_p_1_has_the_same_window(p):
    sc = _scene(view="map", p=p, map_depth=6.0)
    full = sc.current["map"]
    pre = sc.compute("map", PARTS["map"].preview)
    assert pre.message is None and "the full map follows" in \
        pre.readouts["preview"]
    x_full, x_pre = full.meta["x"], pre.meta["x"]
    assert x_pre[0] == pytest.approx(x_full[0], rel=0.1)
    assert x_pre[-1] == pytest.approx(x_full[-1], rel=0.1)
    img = pre.sources["map_image"]["image"][0]
    frac, edge = _half_max_fraction(x_pre, img[-1])
    assert frac >= PEAK_FRACTION and edge <= EDGE_FRACTION
    # The coarse map samples the same field.
    deep = full.sources["map_image"]["image"][0][-1]
    assert np.interp(0.0, x_pre, img[-1]) == pytest.approx(
        np.interp(0.0, x_full, deep), rel=1e-3)


def test_a_depth_change_near_p_1_reuses_the_solver_and_the_window():
    sc = _scene(view="response", p=1.0001, z=1.0)
    ev = sc.solver()
    sc.state.z = 2.0
    sc.state.z = 1.0
    assert sc.solver() is ev
    assert sc.current["response"].message is None
    assert ev.nearest_window(1.0)[0] == 1.0


def test_bad_input_with_jobs_is_a_message_not_a_traceback():
    from app import work
    state = Explorer(view="response", amp0=0.0, amp1=0.0)
    sc = Scene(state, jobs=work.Jobs(), defer=lambda fn: fn())
    sc.refresh()
    assert "nonzero" in sc.current["response"].message
    state.view = "map"
    assert "nonzero" in sc.current["map"].message


# -- the page -------------------------------------------------------------------

sync_api = pytest.importorskip("playwright.sync_api")

from app._driver import open_app, serve  # noqa: E402


@pytest.fixture(scope="module")
def server():
    with serve() as (address, proc):
        yield address
        log = proc.log_path.read_text(errors="replace")
    assert "Traceback" not in log, log[-4000:]


P_SLIDER = "dfcn.find('Slider', 'fixed point p')"


def _wait_data(page, source, timeout=60_000):
    page.wait_for_function(
        f"() => dfcn.source({source!r}).data.x && "
        f"dfcn.source({source!r}).data.x.length > 0", timeout=timeout)


def _idle(page, timeout=60_000):
    """Wait until no view says it is solving."""
    page.wait_for_function(
        "() => !Array.from(document.querySelectorAll('*')).some("
        "e => e.shadowRoot == null && e.children.length == 0 && "
        "/Solving/.test(e.textContent))", timeout=timeout)


@pytest.mark.browser
def test_p_slider_reaches_the_isotropic_point(server, browser):
    pg, errors = open_app(browser, server + "?view=response")
    try:
        start = pg.evaluate(f"() => {P_SLIDER}.start")
        pg.evaluate(f"(v) => {{ {P_SLIDER}.value = v; }}", start)
        pg.wait_for_function(
            "() => /[?&]p=1(\\.0)?(&|$)/.test(window.location.search)",
            timeout=20_000)
        pg.get_by_text("the isotropic point (A = 0)").first.wait_for(
            timeout=20_000)
        label = pg.evaluate(
            f"() => {P_SLIDER}.format.code")
        assert "isotropic" in label
        # One notch up is p = 1.0001.
        step = pg.evaluate(f"() => {P_SLIDER}.step")
        pg.evaluate(f"(v) => {{ {P_SLIDER}.value = v; }}", start + step)
        pg.wait_for_function(
            "() => /[?&]p=1\\.0001(&|$)/.test(window.location.search)",
            timeout=20_000)
        assert errors == []
    finally:
        pg.close()


@pytest.mark.browser
def test_isotropic_response_page_draws_flamant_not_two_gaussian(server,
                                                                browser):
    pg, errors = open_app(browser, server + "?view=response&p=1&z=10")
    try:
        _wait_data(pg, "response")
        assert pg.get_by_text("From the link, ignored").count() == 0
        assert pg.evaluate(f"() => {P_SLIDER}.value") == \
            pytest.approx(pg.evaluate(f"() => {P_SLIDER}.start"))
        fl = pg.evaluate("() => Array.from(dfcn.source('response')"
                         ".data.flamant)")
        assert all(v is not None and math.isfinite(v) for v in fl)
        hidden = pg.evaluate(
            "() => dfcn.models().filter(m => m.type && m.type.endsWith("
            "'GlyphRenderer') && m.glyph && m.glyph.y && "
            "m.glyph.y.field == 'asym').map(m => m.visible)")
        assert hidden == [False]
        assert errors == []
    finally:
        pg.close()


@pytest.mark.browser
@pytest.mark.parametrize("p", [1.0001, 1.001])
def test_near_isotropic_windows_in_the_page(server, browser, p, tmp_path):
    pg, errors = open_app(browser, server + f"?view=response&p={p}")
    try:
        _wait_data(pg, "response")
        x = pg.evaluate("() => Array.from(dfcn.source('response').data.x)")
        szz = pg.evaluate("() => Array.from(dfcn.source('response').data.szz)")
        frac, edge = _half_max_fraction(x, szz)
        assert frac >= PEAK_FRACTION and edge <= EDGE_FRACTION
        pg.close()
        pg, errors = open_app(browser, server + f"?view=map&p={p}")
        pg.wait_for_function(
            "() => dfcn.source('map_image').data.image && "
            "dfcn.source('map_image').data.image.length > 0",
            timeout=120_000)
        geo = pg.evaluate("() => { const d = dfcn.source('map_image').data;"
                          " return [d.x[0], d.dw[0]]; }")
        img = pg.evaluate("() => Array.from(dfcn.source('map_image')"
                          ".data.image[0])")
        row = np.asarray(img, float)[-N_MAP_X:]      # the deepest row
        assert geo[0] < 0 < geo[0] + geo[1]             # the load's x = 0
        xs = geo[0] + geo[1] * np.linspace(0.0, 1.0, row.size)
        frac, edge = _half_max_fraction(xs, row)
        assert frac >= PEAK_FRACTION and edge <= EDGE_FRACTION
        assert errors == []
    finally:
        pg.close()

