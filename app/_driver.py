"""Drive a served Panel app from headless Chromium (browser tests, benchmark).

Nothing here is used by the app itself.  :func:`serve` starts ``panel serve``
on a free port and waits on its liveness endpoint; :func:`launch` starts the
system Chromium through Playwright (nothing is downloaded); :func:`open_app`
opens a page, waits for the Bokeh document and installs :data:`HELPERS_JS`:

``window.dfcn.find(type, title)``
    the Bokeh model of a widget by its type and (the start of) its title;
``window.dfcn.source(name)``
    a named ColumnDataSource;
``window.dfcn.watch(names)``
    count data changes of the named sources in ``window.dfcn.changes``;
``window.dfcn.timed(model, attr, value, source)``
    set ``model[attr] = value`` and resolve with the milliseconds until the
    source's data next changes (``performance.now()`` in a change listener).
"""

from __future__ import annotations

import contextlib
import os
import pathlib
import socket
import subprocess
import sys
import time
import urllib.request

ROOT = pathlib.Path(__file__).resolve().parents[1]

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]

HELPERS_JS = r"""
() => {
  const doc = Bokeh.documents[0];
  const models = () => Array.from(doc._all_models ? doc._all_models.values()
                                                  : doc.all_models);
  const typeOf = (m) => m.type ?? m.constructor.__qualified__ ?? m.constructor.name;
  window.dfcn = {
    doc,
    models,
    find(type, title) {
      const hits = models().filter(m => typeOf(m).endsWith(type) &&
        (title === undefined || String(m.title ?? m.label ?? "").startsWith(title)));
      if (hits.length !== 1)
        throw new Error(`found ${hits.length} ${type} models titled ${title}`);
      return hits[0];
    },
    source(name) {
      const s = doc.get_model_by_name(name);
      if (s == null) throw new Error(`no source named ${name}`);
      return s;
    },
    changes: {},
    watch(names) {
      for (const n of names) {
        const s = this.source(n);
        this.changes[n] = 0;
        s.properties.data.change.connect(() => { this.changes[n] += 1; });
      }
    },
    timed(model, attr, value, sourceName) {
      const s = this.source(sourceName);
      return new Promise((resolve) => {
        let done = false;
        const t0 = performance.now();
        s.properties.data.change.connect(() => {
          if (!done) { done = true; resolve(performance.now() - t0); }
        });
        model[attr] = value;
      });
    },
  };
  return true;
}
"""


def free_port():
    with contextlib.closing(socket.socket()) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def serve(app="app", *, port=None, log_path=None, extra=(), timeout=60.0):
    """Run ``panel serve <app>`` on 127.0.0.1; yields ``(url, process)``.

    ``app`` is a path relative to the repository root.  The server's output
    goes to ``log_path`` (a temporary file when omitted), available as
    ``process.log_path`` for checking that no traceback was logged.
    """
    port = port or free_port()
    log_path = pathlib.Path(log_path or f"/tmp/dfcn_serve_{port}.log")
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep
               + os.environ.get("PYTHONPATH", ""))
    with open(log_path, "wb") as log:
        proc = subprocess.Popen(
            [sys.executable, "-m", "panel", "serve", app, "--port", str(port),
             f"--allow-websocket-origin=127.0.0.1:{port}", "--liveness",
             *extra],
            cwd=ROOT, stdout=log, stderr=subprocess.STDOUT, env=env)
    proc.log_path = log_path
    try:
        deadline = time.monotonic() + timeout
        while True:
            try:
                with urllib.request.urlopen(
                        f"http://127.0.0.1:{port}/liveness", timeout=2) as r:
                    if r.status == 200:
                        break
            except OSError:
                pass
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError("panel serve did not come up:\n"
                                   + log_path.read_text(errors="replace"))
            time.sleep(0.2)
        name = pathlib.Path(app).stem
        yield f"http://127.0.0.1:{port}/{name}", proc
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)


def launch(playwright):
    """The system Chromium, headless."""
    return playwright.chromium.launch(executable_path=CHROMIUM,
                                      args=CHROMIUM_ARGS)


def open_app(browser, url, *, viewport=(1500, 1000), timeout=60_000,
             wait_source="sync"):
    """Open ``url``; return ``(page, console_errors)`` once the app is up."""
    page = browser.new_page(viewport={"width": viewport[0],
                                      "height": viewport[1]})
    errors = []
    page.on("console", lambda m: errors.append(m.text)
            if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url)
    page.wait_for_function(
        "(name) => window.Bokeh && Bokeh.documents.length > 0 && "
        "Bokeh.documents[0].get_model_by_name(name) != null",
        arg=wait_source, timeout=timeout)
    page.evaluate(HELPERS_JS)
    return page, errors


def rss_kib(pid):
    """Resident set size of a process (KiB), from /proc."""
    for line in pathlib.Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise RuntimeError(f"no VmRSS for pid {pid}")
