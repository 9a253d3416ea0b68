"""The served explorer's state in the address bar, and its slow solves.

* the address bar follows every change (preset, button, number field,
  slider) with no further message from the browser;
* history: discrete changes push an entry, a drag replaces it; Back and
  Forward restore the scene;
* every URL value is checked before anything computes: the valid ones are
  kept, each invalid one is reported on the page and dropped from the
  address bar (huge digit strings included); a preset link shows its preset;
* a slow solve shows a Cancel button that stops it; an instant (closed
  form) answer never waits behind it; closing the tab kills it;
* an empty number field is a message, not a traceback;
* the server logged no traceback.
"""

import math
import os
import pathlib
import re
import time

import pytest

pytestmark = pytest.mark.browser

sync_api = pytest.importorskip("playwright.sync_api")

from app._driver import open_app, serve  # noqa: E402
from app.scene import VIEWS  # noqa: E402
from app.state import FIGURE_PRESETS  # noqa: E402

VIEW_INDEX = {v: i for i, v in enumerate(VIEWS)}
HVCONTOUR = next(k for k in FIGURE_PRESETS if "hvcontour" in k)


#: A test-only ``sitecustomize`` for the served app and its solver processes:
#: every slab on a star other than the horizontal one (a numerical solve)
#: sleeps, so that "a slow solve" is slow whatever the solver's speed.
SLOW_NUMERICAL_SLABS = """
import time
import dfcn, dfcn.slab
import sys
_slab = dfcn.slab

def _slow_unless_horizontal(star, *args, **kwargs):
    s = star if isinstance(star, dfcn.Star) else dfcn.Star(star)
    if s != dfcn.Star("horizontal"):
        time.sleep(600)
    return _slab(star, *args, **kwargs)

sys.modules["dfcn.slab"].slab = dfcn.slab = _slow_unless_horizontal
"""


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    site = tmp_path_factory.mktemp("site")
    (site / "sitecustomize.py").write_text(SLOW_NUMERICAL_SLABS)
    saved = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = str(site) + os.pathsep + (saved or "")
    # Bokeh destroys a session some time after its tab closed (defaults:
    # 15 s unused, checked every 17 s); here within about a second.
    try:
        with serve(extra=("--unused-session-lifetime", "500",
                          "--check-unused-sessions", "500")) as (url, proc):
            yield url, proc
            log = proc.log_path.read_text(errors="replace")
    finally:
        if saved is None:
            del os.environ["PYTHONPATH"]
        else:
            os.environ["PYTHONPATH"] = saved
    assert "Traceback" not in log and "AttributeError" not in log, log[-4000:]


def _app_errors(errors):
    """Console errors other than Panel's CDN stylesheets failing offline
    (the server branch serves every resource locally and tests the
    network log)."""
    return [e for e in errors if "ERR_NAME_NOT_RESOLVED" not in e]


def _search(page):
    return page.evaluate("() => window.location.search")


def _wait_search(page, pattern, timeout=5_000):
    page.wait_for_function("(p) => new RegExp(p).test(window.location.search)",
                           arg=pattern, timeout=timeout)


def _set(page, js_model, attr, value):
    page.evaluate(f"(v) => {{ const m = {js_model}; m.{attr} = v; }}", value)


RADIO = ("dfcn.models().filter(m => m.type.endsWith('RadioButtonGroup'))"
         "[{}]")
SLIDER = "dfcn.find('Slider', {!r})"
TABS = ("dfcn.models().find(m => m.type.endsWith('Tabs') && "
        f"m.tabs.length == {len(VIEWS)})")


def _descendants(pid):
    """Process ids below ``pid`` (the forkserver and its job children)."""
    children = {}
    for stat in pathlib.Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if fields[0] != "Z":
            children.setdefault(int(fields[1]), []).append(
                int(stat.parent.name))
    out, todo = [], [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            out.append(c)
            todo.append(c)
    return out


def _jobs(proc):
    """Job processes of the server: children of its forkserver."""
    return [p for p in _descendants(proc.pid)
            if p not in _descendants_of_depth1(proc.pid)]


def _descendants_of_depth1(pid):
    kids = []
    for stat in pathlib.Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            kids.append(int(stat.parent.name))
    return kids


def _wait(pred, timeout=10.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.1)
    return False


def test_address_bar_follows_each_change_unprompted(server, browser):
    url, _ = server
    pg, errors = open_app(browser, url)
    try:
        assert _search(pg) == ""
        _set(pg, "dfcn.find('CustomSelect', 'Preset')", "value", HVCONTOUR)
        # No further browser message: only the server's push.
        _wait_search(pg, r"^\?figure=Fig\.\+hvcontour")
        here = pg.evaluate("() => window.location.href")
        _set(pg, RADIO.format(0), "active", 2)                 # rotated
        _wait_search(pg, r"^\?view=map&orientation=rotated&p=2\.0")
        _set(pg, "dfcn.find('Spinner', 'amplitude of P0')", "value", 0.5)
        _wait_search(pg, r"amp0=0\.5")
        _set(pg, SLIDER.format("depth z"), "value", math.log10(4.0))
        _wait_search(pg, r"[?&]z=4\.0")
        # The preset link reopens the preset, named as such.
        pg2, errors2 = open_app(browser, here)
        pg2.wait_for_function(
            f"() => {TABS}.active == {VIEW_INDEX['map']} && "
            f"dfcn.find('CustomSelect', 'Preset').value == {HVCONTOUR!r}",
            timeout=30_000)
        pg2.close()
        assert _app_errors(errors + errors2) == []
    finally:
        pg.close()


def test_history_back_and_forward_restore_the_scene(server, browser):
    url, _ = server
    pg, errors = open_app(browser, url + "?view=spectrum")
    try:
        n0 = pg.evaluate("() => history.length")
        _set(pg, RADIO.format(0), "active", 1)                 # vertical
        _wait_search(pg, "orientation=vertical")
        for z in (2.0, 3.0, 5.0):                              # one drag
            _set(pg, SLIDER.format("depth z"), "value", math.log10(z))
            _wait_search(pg, rf"[?&]z={z}(&|$)")
        assert pg.evaluate("() => history.length") == n0 + 2
        pg.evaluate("() => history.back()")                    # before drag
        pg.wait_for_function(f"() => {SLIDER.format('depth z')}.value == 0",
                             timeout=10_000)
        assert pg.evaluate(f"() => {RADIO.format(0)}.active") == 1
        assert "orientation=vertical" in _search(pg)
        pg.evaluate("() => history.back()")                    # the start
        pg.wait_for_function(f"() => {RADIO.format(0)}.active == 0",
                             timeout=10_000)
        assert _search(pg) == "?view=spectrum"
        pg.get_by_text("star: horizontal").wait_for(timeout=10_000)
        pg.evaluate("() => history.forward()")
        pg.wait_for_function(f"() => {RADIO.format(0)}.active == 1",
                             timeout=10_000)
        pg.get_by_text("star: vertical").wait_for(timeout=10_000)
        assert _app_errors(errors) == []
    finally:
        pg.close()


def test_bad_url_values_are_reported_and_dropped(server, browser):
    url, _ = server
    digits = "9" * 5000
    pg, errors = open_app(
        browser, url + "?view=spectrum&phi_deg=45&orientation=rotated"
        f"&tilt_deg=true&p=1e8&z={digits}&q_scale=log&{digits}=1")
    try:
        note = pg.get_by_text(re.compile("From the link, ignored"))
        note.wait_for(timeout=30_000)
        text = note.text_content()
        for words in ("phi_deg=45 refused: phi_deg is a number from -30 to 0",
                      "tilt_deg=true refused", "p=1e8 refused",
                      "z=999999999999999999999999… refused",
                      "'999999999999999999999999…' is not a setting"):
            assert words in text
        _wait_search(pg, r"^\?view=spectrum&orientation=rotated&q_scale=log$")
        # The slider and the computation agree: p is the default.
        assert pg.evaluate(f"() => {SLIDER.format('fixed point p')}.value") \
            == pytest.approx(math.log10(2.0))
        pg.get_by_text("star: rotated, φ = −15°").wait_for(timeout=10_000)
        # An empty number field is a message too, and the value stays.
        _set(pg, "dfcn.find('Spinner', 'amplitude of P0')", "value", None)
        pg.get_by_text(re.compile("amplitude of P0: empty is not a number "
                                  "from -100 to 100; kept 1")) \
            .wait_for(timeout=10_000)
        pg.wait_for_function(
            "() => dfcn.find('Spinner', 'amplitude of P0').value == 1",
            timeout=10_000)
        assert _app_errors(errors) == []
    finally:
        pg.close()


def test_slow_solve_has_cancel_and_stops_with_its_tab(server, browser):
    url, proc = server
    pg, errors = open_app(browser, url + "?view=slab&orientation=vertical")
    try:
        pg.get_by_text(re.compile("Solving")).wait_for(timeout=30_000)
        cancel = pg.get_by_role("button", name="Cancel the solve")
        cancel.wait_for(timeout=10_000)
        assert _wait(lambda: len(_jobs(proc)) == 1)
        cancel.click()
        pg.get_by_text(re.compile("Cancelled: no solution is drawn")) \
            .wait_for(timeout=10_000)
        assert _wait(lambda: _jobs(proc) == [])
        assert not cancel.is_visible()
        assert pg.evaluate("() => dfcn.source('slab').data.z.length") == 0
        # Solve again, then close the tab mid-solve: the job dies with it.
        _set(pg, "dfcn.find('Spinner', 'P0 at z = 0')", "value", 500000)
        pg.get_by_text(re.compile("Solving")).wait_for(timeout=30_000)
        assert _wait(lambda: len(_jobs(proc)) == 1)
        assert _app_errors(errors) == []
    finally:
        pg.close()
    assert _wait(lambda: _jobs(proc) == [], timeout=20)


def test_closed_form_slab_never_waits_behind_a_numerical_one(server, browser):
    url, _ = server
    pg, errors = open_app(browser, url + "?view=slab&orientation=vertical"
                          "&slab_depth=20")
    try:
        pg.get_by_text(re.compile("Solving")).wait_for(timeout=30_000)
        t0 = time.monotonic()
        _set(pg, RADIO.format(0), "active", 0)                 # horizontal
        pg.wait_for_function("() => dfcn.source('slab').data.z.length > 0",
                             timeout=10_000)
        assert time.monotonic() - t0 < 10
        pg.get_by_text("type: I").wait_for(timeout=10_000)
        assert not pg.get_by_text(re.compile("Solving")).is_visible()
        assert _app_errors(errors) == []
    finally:
        pg.close()
