"""The page's own floor for a slider drag: Panel's 50 ms debounce or not.

In headless Chromium, in one run: the minimal Panel app with Panel's
``FloatSlider`` (``benchmarks/minimal_app.py``), the same app with the
explorer's ``LiveSlider`` (``?live=1``, leading-edge debounce) and the
explorer's depth slider in the response view.  A latency is measured in the page with
``app._driver``'s ``timed()``: set the slider's model value and wait until
the target ColumnDataSource changes.  A burst (20 values set 5 ms apart,
like a fast drag) checks that the last value is what the page ends with.

``python benchmarks/bench_app_drag.py [--quick]``
"""

from __future__ import annotations

import math
import pathlib
import sys

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from app._driver import launch, open_app, serve  # noqa: E402

SLIDER = "dfcn.find('Slider', {!r})"


def _timed(page, js, value, source):
    return page.evaluate(
        f"(v) => dfcn.timed({js}, 'value', v, {source!r})", value)


def _series(page, js, values, source):
    for v in values[:2]:                       # warm-up
        _timed(page, js, v, source)
    return [_timed(page, js, v, source) for v in values[2:]]


def _burst(page, js, values, source, column):
    """Set ``values`` 5 ms apart; the source's last data must be the last
    value's (returns the final column's first entry and the change count)."""
    return page.evaluate(
        """async ([js, values, source, column]) => {
             const m = eval(js), s = dfcn.source(source);
             let n = 0; s.properties.data.change.connect(() => { n += 1; });
             for (const v of values) {
               m.value = v; await new Promise(r => setTimeout(r, 5)); }
             await new Promise(r => setTimeout(r, 1500));
             return [s.data[column][0], n]; }""",
        [js, values, source, column])


def run(quick: bool) -> dict:
    from playwright.sync_api import sync_playwright
    n = 8 if quick else 25
    res = {}
    with serve("benchmarks/minimal_app.py") as (murl, _), \
            serve() as (aurl, _), sync_playwright() as pw:
        browser = launch(pw)
        pages = {
            "minimal, Panel FloatSlider (50 ms debounce)":
                (open_app(browser, murl, wait_source="line")[0], "phase",
                 "line"),
            "minimal, LiveSlider (leading-edge debounce)":
                (open_app(browser, murl + "?live=1", wait_source="line")[0],
                 "phase", "line"),
            "explorer, depth z (response view)":
                (open_app(browser, aurl)[0], "depth z", "response"),
        }
        for name, (page, title, source) in pages.items():
            vals = (list(np.linspace(0.5, 9.5, n + 2)) if source == "line"
                    else list(np.linspace(math.log10(0.5), math.log10(5.0),
                                          n + 2)))
            ms = _series(page, SLIDER.format(title), [float(v) for v in vals],
                         source)
            res[name] = {"median_ms": float(np.median(ms)),
                         "p95_ms": float(np.percentile(ms, 95)), "n": len(ms)}
        page, title, source = pages[
            "minimal, LiveSlider (leading-edge debounce)"]
        burst = [float(v) for v in np.linspace(1.0, 3.0, 20)]
        first, count = _burst(page, SLIDER.format(title), burst, source, "y")
        res["burst"] = {"last_value_shown": bool(
            abs(first - math.sin(burst[-1])) < 1e-12), "updates": count,
            "values": len(burst)}
        page, title, source = pages["explorer, depth z (response view)"]
        zs = [float(v) for v in np.linspace(0.0, 0.6, 20)]
        _, count = _burst(page, SLIDER.format(title), zs, source, "x")
        page.wait_for_timeout(500)
        z_url = page.evaluate("() => new URLSearchParams("
                              "window.location.search).get('z')")
        res["explorer burst"] = {
            "last_value_shown": z_url is not None and abs(
                float(z_url) - 10 ** zs[-1]) < 1e-9 * 10 ** zs[-1],
            "updates": count, "values": len(zs)}
        browser.close()
    return res


def report(res: dict) -> str:
    lines = ["## Slider drag: the page's own floor", "",
             "| page | median (ms) | p95 (ms) | n |", "|---|---|---|---|"]
    for name, r in res.items():
        if "burst" not in name:
            lines.append(f"| {name} | {r['median_ms']:.1f} | "
                         f"{r['p95_ms']:.1f} | {r['n']} |")
    base = res["minimal, Panel FloatSlider (50 ms debounce)"]["median_ms"]
    live = res["minimal, LiveSlider (leading-edge debounce)"]["median_ms"]
    lines += ["", f"LiveSlider / FloatSlider (minimal app): {live / base:.2f}."]
    for name in ("burst", "explorer burst"):
        b = res[name]
        lines.append(f"{name.capitalize()}: {b['values']} values 5 ms apart "
                     f"gave {b['updates']} updates; last value shown: "
                     f"{'yes' if b['last_value_shown'] else 'NO'}.")
    return "\n".join(lines)


if __name__ == "__main__":
    print(report(run("--quick" in sys.argv)))
