"""Slider-to-update latency of the served explorer, in a real browser.

Runs ``panel serve app`` and ``panel serve benchmarks/minimal_app.py`` (the
floor: one slider, one 1000-point line updated in place) and drives both in
headless Chromium (``/usr/bin/chromium`` through Playwright).  A latency is
measured in the page: set the widget's Bokeh model value from JavaScript and
wait until the target ColumnDataSource's data changes (a change listener
records ``performance.now()``).  This includes Panel's 50 ms widget debounce,
the websocket round trip, the server's computation and the patch being
applied in the browser (not the canvas repaint).

Reported, each as median and 95th percentile:

* explorer: p (spectrum, response and map views), depth z (response view),
  star orientation (spectrum view); the minimal app's slider;
* the same with 20 concurrent sessions (20 pages changing at once);
* server memory (RSS) after 10 and after 2000 depth updates of one session.

``--soak N`` instead opens N pages at once (each in its own browser context,
as N students would), and reports the time to the first complete page
(median, p95, max), requests that left the server and console errors, one
round of depth changes on every page, then closes them all and reports the
server's memory and CPU once their sessions are gone (idle CPU over 10 s).
The server runs without a session limit here (``DFCN_MAX_SESSIONS=0``).

Writes a Markdown table to stdout and ``benchmarks/out/app_latency.md`` and
the numbers to ``benchmarks/out/app_latency.json``.

Usage: ``python benchmarks/app_latency.py [--repeats N] [--updates N]
[--sessions N]`` or ``python benchmarks/app_latency.py --soak N``.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import platform
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from app._driver import HELPERS_JS as HELPERS, launch, open_app, rss_kib, serve  # noqa: E402

OUT = ROOT / "benchmarks" / "out"

TABS = ("dfcn.models().find(m => m.type.endsWith('Tabs') && "
        "m.tabs.length == 5)")
SLIDER = "dfcn.find('Slider', {!r})"
RADIO_ORIENTATION = ("dfcn.models().filter(m => m.type.endsWith("
                     "'RadioButtonGroup'))[0]")
VIEW_INDEX = {"phase": 0, "spectrum": 1, "response": 2, "map": 3, "slab": 4}


def _stats(ms):
    a = np.asarray(ms, dtype=float)
    return {"n": int(a.size), "median_ms": float(np.median(a)),
            "p95_ms": float(np.percentile(a, 95)), "min_ms": float(a.min()),
            "max_ms": float(a.max())}


def _show(page, view):
    idx = VIEW_INDEX[view]
    if page.evaluate(f"() => {TABS}.active") != idx:
        before = page.evaluate("() => dfcn.source('sync').data.n[0]")
        page.evaluate(f"() => {{ {TABS}.active = {idx}; }}")
        page.wait_for_function(
            f"() => dfcn.source('sync').data.n[0] > {before}", timeout=60_000)


def _timed(page, model_js, attr, value, source):
    return page.evaluate(
        f"(v) => dfcn.timed({model_js}, {attr!r}, v, {source!r})", value)


def _values(kind, n):
    """n successive widget values, each different from the one before."""
    if kind == "p":                      # log10(p - 1) from p = 1.5 .. 4
        v = np.log10(np.linspace(0.5, 3.0, 11))
    elif kind == "z":                    # log10 z from z = 0.5 .. 5
        v = np.linspace(np.log10(0.5), np.log10(5.0), 13)
    elif kind == "orientation":
        v = np.array([1, 0])
    else:                                # minimal app phase
        v = np.linspace(0.5, 9.5, 19)
    seq = np.resize(np.concatenate([v, v[-2:0:-1]]) if len(v) > 2 else v, n)
    return [int(x) if kind == "orientation" else float(x) for x in seq]


SCENARIOS = {
    # name: (view, widget JS, attribute, value kind, source)
    "p (spectrum view)": ("spectrum", SLIDER.format("fixed point p"), "value",
                          "p", "spectrum"),
    "p (response view)": ("response", SLIDER.format("fixed point p"), "value",
                          "p", "response"),
    "z (response view)": ("response", SLIDER.format("depth z"), "value", "z",
                          "response"),
    "orientation (spectrum view)": ("spectrum", RADIO_ORIENTATION, "active",
                                    "orientation", "spectrum"),
    # The heaviest view: sigma_zz on 161 x 241 points and its contours.
    "p (map view)": ("map", SLIDER.format("fixed point p"), "value", "p",
                     "map_image"),
}


def measure_single(page, name, repeats):
    view, js, attr, kind, source = SCENARIOS[name]
    _show(page, view)
    vals = _values(kind, repeats + 2)
    for v in vals[:2]:                   # warm-up
        _timed(page, js, attr, v, source)
    return [_timed(page, js, attr, v, source) for v in vals[2:]]


def measure_minimal(page, repeats):
    js = SLIDER.format("phase")
    vals = _values("minimal", repeats + 2)
    for v in vals[:2]:
        _timed(page, js, "value", v, "line")
    return [_timed(page, js, "value", v, "line") for v in vals[2:]]


def measure_concurrent(pages, js, attr, kind, source, rounds):
    """All pages change at once, ``rounds`` times; latencies of every page."""
    out = []
    vals = _values(kind, rounds + 1)
    for r in range(rounds + 1):
        for pg in pages:
            pg.evaluate(
                f"(v) => {{ window.__lat = null; dfcn.timed({js}, {attr!r}, v, "
                f"{source!r}).then(t => {{ window.__lat = t; }}); }}", vals[r])
        lat = []
        for pg in pages:
            pg.wait_for_function("() => window.__lat !== null", timeout=120_000)
            lat.append(pg.evaluate("() => window.__lat"))
        if r:                            # round 0 is the warm-up
            out.extend(lat)
    return out


def measure_memory(page, proc, updates):
    _show(page, "response")
    js = SLIDER.format("depth z")
    vals = _values("z", updates)
    for v in vals[:10]:
        _timed(page, js, "value", v, "response")
    rss10 = rss_kib(proc.pid)
    for v in vals[10:]:
        _timed(page, js, "value", v, "response")
    return rss10, rss_kib(proc.pid)


def _cpu_s(pid):
    """User + system CPU seconds of a process, from /proc."""
    fields = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def soak(browser, n, *, settle_s=80.0, idle_s=10.0):
    """N pages opened at once, one round of changes, all closed: load times,
    outside requests, console errors, memory and idle CPU afterwards."""
    with serve("app") as (url, proc):
        origin = url.rsplit("/", 1)[0]
        rss_before = rss_kib(proc.pid)
        cpu_start = _cpu_s(proc.pid)
        contexts, pages, outside, errors, t_open = [], [], [], [], {}
        t0 = time.monotonic()
        for i in range(n):
            ctx = browser.new_context(viewport={"width": 1280, "height": 720})
            ctx.on("request", lambda r: None if r.url.startswith((origin + "/", "data:", "blob:" + origin + "/"))
                   else outside.append(r.url))
            pg = ctx.new_page()
            pg.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            pg.goto(url + "?view=response", wait_until="commit", timeout=600_000)
            t_open[i] = time.monotonic()
            contexts.append(ctx)
            pages.append(pg)
        loads = []
        for i, pg in enumerate(pages):
            pg.wait_for_function(
                "() => window.Bokeh && Bokeh.documents.length > 0 && "
                "Bokeh.documents[0].get_model_by_name('response') != null",
                timeout=600_000)
            loads.append(1000 * (time.monotonic() - t_open[i]))
        all_up_s = time.monotonic() - t0
        cpu_loads = _cpu_s(proc.pid) - cpu_start
        for pg in pages:
            pg.evaluate(HELPERS)
        rss_open = rss_kib(proc.pid)
        view, js, attr, kind, source = SCENARIOS["z (response view)"]
        cpu0 = _cpu_s(proc.pid)
        changes = measure_concurrent(pages, js, attr, kind, source, 1)
        cpu_changes = _cpu_s(proc.pid) - cpu0
        for ctx in contexts:
            ctx.close()
        # Bokeh drops a closed page's session once unused for 60 s
        # (app.server.UNUSED_SESSION_S), checked every 17 s.
        time.sleep(settle_s)
        cpu0 = _cpu_s(proc.pid)
        time.sleep(idle_s)
        idle = (_cpu_s(proc.pid) - cpu0) / idle_s
        return {"pages": n, "first_load": _stats(loads), "all_up_s": all_up_s,
                "server_cpu_per_page_s": cpu_loads / n,
                "server_cpu_per_change_ms": 1000 * cpu_changes / (2 * n),
                "z_change_all_pages": _stats(changes),
                "outside_requests": len(outside), "outside_examples": sorted(set(outside))[:5],
                "console_errors": len(errors), "console_examples": errors[:5],
                "rss_before_mib": rss_before / 1024, "rss_open_mib": rss_open / 1024,
                "rss_after_close_mib": rss_kib(proc.pid) / 1024,
                "idle_cpu_after_close": idle}


def render_soak(r):
    f, z = r["first_load"], r["z_change_all_pages"]
    return "\n".join([
        f"# Soak: {r['pages']} pages at once", "",
        "| measure | value |", "|---|---:|",
        f"| first complete page, median / p95 / max (s) | {f['median_ms'] / 1e3:.1f} / "
        f"{f['p95_ms'] / 1e3:.1f} / {f['max_ms'] / 1e3:.1f} |",
        f"| all pages up (s) | {r['all_up_s']:.1f} |",
        f"| server CPU per page opened (s) | {r['server_cpu_per_page_s']:.2f} |",
        f"| server CPU per depth change of one page (ms) | "
        f"{r['server_cpu_per_change_ms']:.0f} |",
        f"| depth change on every page at once, median / p95 (ms) | {z['median_ms']:.0f} / "
        f"{z['p95_ms']:.0f} |",
        f"| requests that left the server | {r['outside_requests']} |",
        f"| console errors | {r['console_errors']} |",
        f"| server RSS before / with the pages / after closing (MiB) | "
        f"{r['rss_before_mib']:.0f} / {r['rss_open_mib']:.0f} / "
        f"{r['rss_after_close_mib']:.0f} |",
        f"| server CPU after closing (cores, 10 s) | {r['idle_cpu_after_close']:.3f} |", ""])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=40,
                    help="timed changes per scenario (single session)")
    ap.add_argument("--sessions", type=int, default=20)
    ap.add_argument("--rounds", type=int, default=5,
                    help="simultaneous changes per concurrent scenario")
    ap.add_argument("--updates", type=int, default=2000,
                    help="depth updates for the memory measurement")
    ap.add_argument("--soak", type=int, default=0, metavar="N",
                    help="only the soak: N pages at once, then all closed")
    args = ap.parse_args(argv)
    # Many pages on one server: no session limit in the benchmark.
    os.environ["DFCN_MAX_SESSIONS"] = "0"

    from playwright.sync_api import sync_playwright

    if args.soak:
        with sync_playwright() as pw:
            browser = launch(pw)
            res = soak(browser, args.soak)
            browser.close()
        md = render_soak(res)
        print(md)
        OUT.mkdir(parents=True, exist_ok=True)
        (OUT / f"app_soak_{args.soak}.md").write_text(md)
        (OUT / f"app_soak_{args.soak}.json").write_text(json.dumps(res, indent=2))
        return 0

    results = {"single": {}, "concurrent": {}, "memory": {},
               "sessions": args.sessions,
               "machine": {"python": platform.python_version(),
                           "cpus": __import__("os").cpu_count()}}
    t_start = time.time()
    with sync_playwright() as pw:
        browser = launch(pw)
        with serve("benchmarks/minimal_app.py") as (murl, _), \
                serve("app") as (aurl, aproc):
            mpage, _ = open_app(browser, murl, wait_source="line")
            apage, errors = open_app(browser, aurl)
            # Interleave explorer and floor so both see the same machine load.
            results["single"]["minimal app slider"] = _stats(
                measure_minimal(mpage, args.repeats))
            for name in SCENARIOS:
                results["single"][f"explorer {name}"] = _stats(
                    measure_single(apage, name, args.repeats))
            results["single"]["minimal app slider (again)"] = _stats(
                measure_minimal(mpage, args.repeats))
            mpage.close()

            # Memory of the explorer's server.
            rss10, rss_n = measure_memory(apage, aproc, args.updates)
            results["memory"] = {"updates": args.updates,
                                 "rss_after_10_kib": rss10,
                                 f"rss_after_{args.updates}_kib": rss_n,
                                 "growth_kib": rss_n - rss10}
            results["console_errors"] = errors

            # Concurrent sessions.
            mpages = [open_app(browser, murl, wait_source="line")[0]
                      for _ in range(args.sessions)]
            results["concurrent"]["minimal app slider"] = _stats(
                measure_concurrent(mpages, SLIDER.format("phase"), "value",
                                   "minimal", "line", args.rounds))
            for pg in mpages:
                pg.close()
            apages = [open_app(browser, aurl)[0]
                      for _ in range(args.sessions)]
            for pg in apages:
                _show(pg, "response")
            for name in ("z (response view)", "p (response view)"):
                view, js, attr, kind, source = SCENARIOS[name]
                results["concurrent"][f"explorer {name}"] = _stats(
                    measure_concurrent(apages, js, attr, kind, source,
                                       args.rounds))
            for pg in apages:
                pg.close()
            apage.close()

        browser.close()
    results["wall_s"] = time.time() - t_start

    md = render(results)
    print(md)
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "app_latency.md").write_text(md)
    (OUT / "app_latency.json").write_text(json.dumps(results, indent=2))
    return 0


def render(r):
    lines = ["# Explorer latency (slider change -> source data changed)", "",
             "Measured in headless Chromium on this machine "
             f"({r['machine']['cpus']} cores); includes Panel's 50 ms "
             "widget debounce.", "",
             "| scenario | sessions | n | median (ms) | p95 (ms) |",
             "|---|---:|---:|---:|---:|"]
    for name, s in r["single"].items():
        lines.append(f"| {name} | 1 | {s['n']} | {s['median_ms']:.1f} | "
                     f"{s['p95_ms']:.1f} |")
    for name, s in r["concurrent"].items():
        lines.append(f"| {name} | {r['sessions']} | {s['n']} | "
                     f"{s['median_ms']:.1f} | {s['p95_ms']:.1f} |")
    m = r["memory"]
    n = m["updates"]
    lines += ["", "| server memory | RSS (MiB) |", "|---|---:|",
              f"| after 10 depth updates | {m['rss_after_10_kib'] / 1024:.1f} |",
              f"| after {n} depth updates | "
              f"{m[f'rss_after_{n}_kib'] / 1024:.1f} |",
              f"| growth | {m['growth_kib'] / 1024:+.1f} |", ""]
    if r.get("console_errors"):
        lines.append(f"Console errors: {r['console_errors']}")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
