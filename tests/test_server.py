"""The served explorer as the network and the operating system meet it.

* SIGTERM stops the server within seconds while a slow solve is in flight
  (the solve is made slow, deterministically, by a test-only
  ``sitecustomize`` that replaces ``dfcn.slab`` with a sleeper in every Python
  process the server starts);
* Host and Origin allow-lists, probed with raw HTTP requests (DNS rebinding:
  a foreign ``Host``; a foreign ``Origin`` that claims ``Sec-Fetch-Site``);
* the session limit answers a clear 503 page, not a hang;
* the page loads nothing from outside the server (browser network log).
"""

import base64
import http.client
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from app import _driver
from app import server as app_server

ROOT = Path(__file__).resolve().parents[1]
SLOW_URL = "?orientation=vertical&view=slab"

SLEEPY_SITE = '''
import os, time
def _sleepy(*args, **kwargs):
    open(os.environ["DFCN_TEST_SLOW_MARK"], "a").write(f"{os.getpid()}\\n")
    time.sleep(600)
    raise RuntimeError("unreachable")
import sys, dfcn, dfcn.slab  # dfcn.slab is the function; the module is in sys.modules
sys.modules["dfcn.slab"].slab = dfcn.slab = _sleepy
'''


def _port(url):
    return int(url.split(":")[2].split("/")[0])


def _request(port, path, headers, method="GET", timeout=30):
    """(status, headers, body) of one raw request with exactly ``headers``."""
    connection = http.client.HTTPConnection("127.0.0.1", port, timeout=timeout)
    try:
        connection.putrequest(method, path, skip_host=True, skip_accept_encoding=True)
        for key, value in headers.items():
            connection.putheader(key, value)
        connection.endheaders()
        response = connection.getresponse()
        return response.status, dict(response.getheaders()), response.read().decode(
            errors="replace")
    finally:
        connection.close()


def _upgrade(port, host, origin, token, **extra):
    """Status of a websocket upgrade of the app (101 = accepted)."""
    headers = {"Host": host, "Upgrade": "websocket", "Connection": "Upgrade",
               "Sec-WebSocket-Version": "13",
               "Sec-WebSocket-Key": base64.b64encode(os.urandom(16)).decode(),
               "Sec-WebSocket-Protocol": f"bokeh, {token}", **extra}
    if origin is not None:
        headers["Origin"] = origin
    connection = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
    try:
        connection.putrequest("GET", "/app/ws", skip_host=True, skip_accept_encoding=True)
        for key, value in headers.items():
            connection.putheader(key, value)
        connection.endheaders()
        return connection.getresponse().status
    finally:
        connection.close()


def _token(page):
    match = re.search(r'"token":\s*"([^"]+)"', page)
    assert match, "no Bokeh session token in the app page"
    return match[1]


def _traceback_free(proc):
    log = Path(proc.log_path).read_text(errors="replace")
    assert "Traceback" not in log, log[-4000:]


@pytest.fixture(scope="module")
def served():
    """One server for the probes; no session limit (they open many pages)."""
    saved = os.environ.get("DFCN_MAX_SESSIONS")
    os.environ["DFCN_MAX_SESSIONS"] = "0"
    try:
        with _driver.serve("app") as (url, proc):
            yield url, proc
    finally:
        if saved is None:
            del os.environ["DFCN_MAX_SESSIONS"]
        else:
            os.environ["DFCN_MAX_SESSIONS"] = saved


# -- SIGTERM ------------------------------------------------------------------

@pytest.mark.browser
def test_sigterm_stops_the_server_with_a_slow_solve_in_flight(tmp_path, monkeypatch):
    (tmp_path / "sitecustomize.py").write_text(SLEEPY_SITE)
    mark = tmp_path / "slow_started"
    monkeypatch.setenv("PYTHONPATH", str(tmp_path) + os.pathsep
                       + os.environ.get("PYTHONPATH", ""))
    monkeypatch.setenv("DFCN_TEST_SLOW_MARK", str(mark))
    playwright = pytest.importorskip("playwright.sync_api")
    with _driver.serve("app") as (url, proc), playwright.sync_playwright() as p:
        browser = _driver.launch(p)
        page = browser.new_page()
        page.goto(url + SLOW_URL)  # as a user opens it: the page's own requests
        deadline = time.monotonic() + 90
        while not (mark.exists() and mark.read_text().strip()):
            assert time.monotonic() < deadline, "the slow solve never started"
            assert proc.poll() is None
            page.wait_for_timeout(200)
        solver_pids = {int(p) for p in mark.read_text().split()}
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(8)
        except subprocess.TimeoutExpired:
            pytest.fail("panel serve still running 8 s after SIGTERM")
        elapsed = time.monotonic() - t0
        log = Path(proc.log_path).read_text(errors="replace")
        assert proc.returncode == 0, log[-3000:]
        assert elapsed < 5, elapsed
        assert "dfcn: received SIGTERM, shutting down" in log, log[-3000:]
        for pid in solver_pids - {proc.pid}:  # a solver in a child process dies too
            deadline = time.monotonic() + 5
            while Path(f"/proc/{pid}").exists() and time.monotonic() < deadline:
                time.sleep(0.1)
            assert not Path(f"/proc/{pid}").exists(), f"solver process {pid} survived"
        browser.close()


# -- Host and Origin allow-lists ---------------------------------------------

def test_foreign_host_is_refused_for_pages_and_websockets(served):
    url, proc = served
    port = _port(url)
    local = f"127.0.0.1:{port}"
    status, _, page = _request(port, "/app", {"Host": local})
    assert status == 200 and "docs_json" in page
    assert _request(port, "/app", {"Host": f"localhost:{port}"})[0] == 200
    token = _token(page)

    for host in (f"evil.example:{port}", "evil.example", f"127.0.0.1.evil.example:{port}",
                 f"localhost:{port + 1}", ""):
        status, _, body = _request(port, "/app", {"Host": host})
        assert status == 403 and "not allowed" in body, (host, status, body[:200])
        assert _request(port, "/", {"Host": host})[0] == 403, host
        assert _request(port, "/static/js/bokeh.min.js", {"Host": host})[0] == 403, host
    # DNS rebinding: the hostile page's own name as Host and as Origin.
    assert _upgrade(port, f"evil.example:{port}", f"http://evil.example:{port}", token) == 403
    # The bare liveness probe answers any Host (orchestrators probe by address).
    assert _request(port, "/liveness", {"Host": f"10.0.0.7:{port}"})[0] == 200
    assert _request(port, "/liveness?endpoint=/app",
                    {"Host": f"evil.example:{port}"})[0] == 403
    _traceback_free(proc)


@pytest.mark.parametrize("fetch_site", ["same-origin", "none", "cross-site", None])
def test_foreign_origin_cannot_open_the_websocket(served, fetch_site):
    url, proc = served
    port = _port(url)
    local = f"127.0.0.1:{port}"
    token = _token(_request(port, "/app", {"Host": local})[2])
    extra = {} if fetch_site is None else {"Sec-Fetch-Site": fetch_site}
    assert _upgrade(port, local, "http://evil.example", token, **extra) == 403
    assert _upgrade(port, local, f"http://evil.example:{port}", token, **extra) == 403
    assert _upgrade(port, local, f"http://{local}", token, **extra) == 101
    if fetch_site is None:  # no browser sends neither header
        assert _upgrade(port, local, None, token) == 101


def test_allow_host_and_origin_are_configurable(tmp_path, monkeypatch):
    monkeypatch.setenv("DFCN_ALLOW_HOST", "dfcn.example.org, *.lab.example:443")
    with _driver.serve("app", extra=["--allow-websocket-origin=dfcn.example.org"]) as (url, _):
        port = _port(url)
        assert _request(port, "/app", {"Host": f"127.0.0.1:{port}"})[0] == 403
        status, _, page = _request(port, "/app", {"Host": "dfcn.example.org"})
        assert status == 200
        assert _request(port, "/app", {"Host": "a.lab.example:443"})[0] == 200
        assert _request(port, "/app", {"Host": "a.lab.example:80"})[0] == 403
        token = _token(page)
        assert _upgrade(port, "dfcn.example.org", "https://dfcn.example.org", token) == 101
        assert _upgrade(port, "dfcn.example.org", "https://evil.example", token,
                        **{"Sec-Fetch-Site": "same-origin"}) == 403


@pytest.mark.parametrize("environ, message", [
    ({"DFCN_ALLOW_HOST": " , "}, "DFCN_ALLOW_HOST must list at least one"),
    ({"DFCN_ALLOW_HOST": "a b"}, "DFCN_ALLOW_HOST entries are host[:port]"),
    ({"DFCN_ALLOW_HOST": "http://a"}, "DFCN_ALLOW_HOST entries are host[:port]"),
    ({"DFCN_ALLOW_HOST": "a:b"}, "DFCN_ALLOW_HOST"),
    ({"DFCN_MAX_SESSIONS": "-1"}, "DFCN_MAX_SESSIONS must be an integer in [0, 100000]"),
    ({"DFCN_MAX_SESSIONS": "1e3"}, "DFCN_MAX_SESSIONS must be an integer"),
])
def test_invalid_settings_are_refused(environ, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        app_server.Settings.from_environ(environ)


def test_default_hosts_pair_localhost_and_loopback():
    assert app_server.default_hosts(["localhost:5006"]) == ("localhost:5006", "127.0.0.1:5006")
    assert app_server.default_hosts(["dfcn.example.org:80"]) == ("dfcn.example.org:80",)


def test_invalid_setting_stops_panel_serve():
    env = dict(os.environ, DFCN_MAX_SESSIONS="many",
               PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    result = subprocess.run([sys.executable, "-m", "panel", "serve", "app",
                             "--port", str(_driver.free_port())],
                            cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert result.returncode == 64, (result.returncode, result.stderr[-2000:])
    assert "DFCN_MAX_SESSIONS must be an integer" in result.stderr


# -- Session limit ------------------------------------------------------------

def test_session_limit_answers_a_clear_page_and_a_closed_page_frees_its_place(monkeypatch):
    import panel.models  # noqa: F401  (the document's Panel models, client side)
    from bokeh.client import pull_session

    monkeypatch.setenv("DFCN_MAX_SESSIONS", "2")
    with _driver.serve("app") as (url, proc):
        port = _port(url)
        host = {"Host": f"127.0.0.1:{port}"}
        with pull_session(url=url):  # an open page
            assert _request(port, "/app", host)[0] == 200  # served, not connected yet
            t0 = time.monotonic()
            status, headers, body = _request(port, "/app", host)
            assert time.monotonic() - t0 < 5
            assert status == 503 and "is full" in body and "2 open pages" in body, (status, body)
            assert headers.get("Retry-After") == str(app_server.RETRY_AFTER_S)
            # What is not a new page still answers.
            assert _request(port, "/liveness", host)[0] == 200
            assert _request(port, "/static/js/bokeh.min.js", host)[0] == 200
        time.sleep(2.5)  # the server notices the closed websocket within a second
        assert _request(port, "/app", host)[0] == 200
        assert _request(port, "/app", host)[0] == 503
        _traceback_free(proc)


# -- Nothing from outside -----------------------------------------------------

def test_a_session_opened_by_websocket_alone_uses_local_resources(served):
    """The document Bokeh makes when a page's websocket arrives after its session
    was discarded (under load) never goes through the page rendering: its
    stylesheets must still point at this server, not at Panel's CDN."""
    import panel.models  # noqa: F401  (the document's Panel models, client side)
    from bokeh.client import pull_session
    from bokeh.models import ImportedStyleSheet

    url, proc = served
    with pull_session(url=url) as session:
        sheets = [m.url for m in session.document.models if isinstance(m, ImportedStyleSheet)]
    assert sheets, "no stylesheet in the document"
    outside = [u for u in sheets if "://" in u or u.startswith("//")]
    assert not outside, outside[:5]
    _traceback_free(proc)


@pytest.mark.browser
def test_page_loads_nothing_from_outside(served):
    playwright = pytest.importorskip("playwright.sync_api")
    url, proc = served
    origin = url.rsplit("/", 1)[0]
    with playwright.sync_playwright() as p:
        browser = _driver.launch(p)
        try:
            requests = []
            context = browser.new_context()
            context.on("request", lambda r: requests.append(r.url))
            page = context.new_page()
            errors = []
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            for query in ("", "?view=spectrum", "?view=map", "?view=slab"):
                page.goto(url + query)
                page.wait_for_function(
                    "() => window.Bokeh && Bokeh.documents.length > 0 && "
                    "Bokeh.documents[0].get_model_by_name('sync') != null", timeout=90_000)
                page.wait_for_load_state("networkidle")
            outside = [u for u in requests
                       if not u.startswith((origin + "/", "data:", f"blob:{origin}/"))]
            assert requests and not outside, outside
            assert not errors, errors
        finally:
            browser.close()
    _traceback_free(proc)


# -- Container entry point, run directly with a stub python ---------------------

ENTRYPOINT = ROOT / "docker" / "entrypoint.sh"


def _entrypoint(tmp_path, **environ):
    """(exit status, argv given to python one per line, stderr) of docker/entrypoint.sh
    with ``environ``, a stub ``python`` on PATH recording its arguments."""
    stub = tmp_path / "bin"
    stub.mkdir(exist_ok=True)
    (stub / "python").write_text('#!/bin/sh\nfor a in "$@"; do printf "%s\\n" "$a"; done\n'
                                 'printf "DFCN_ALLOW_HOST=%s\\n" "${DFCN_ALLOW_HOST-unset}"\n'
                                 'printf "DFCN_MAX_SESSIONS=%s\\n" "${DFCN_MAX_SESSIONS-unset}"\n')
    (stub / "python").chmod(0o755)
    env = {"PATH": f"{stub}:/usr/bin:/bin", **environ}
    result = subprocess.run(["sh", str(ENTRYPOINT)], env=env, capture_output=True,
                            text=True, timeout=30)
    return result.returncode, result.stdout.splitlines(), result.stderr


def _option(argv, name):
    return [argv[i + 1] for i, a in enumerate(argv) if a == name]


def test_entrypoint_defaults(tmp_path):
    code, argv, err = _entrypoint(tmp_path)
    assert code == 0, err
    assert argv[:4] == ["-m", "panel", "serve", "app"]
    assert _option(argv, "--port") == ["5006"] and _option(argv, "--num-procs") == ["1"]
    assert _option(argv, "--allow-websocket-origin") == ["localhost:5006", "127.0.0.1:5006"]
    assert "DFCN_ALLOW_HOST=unset" in argv and "DFCN_MAX_SESSIONS=unset" in argv


def test_entrypoint_normalises(tmp_path):
    code, argv, err = _entrypoint(
        tmp_path, DFCN_PORT=" 00080 ", DFCN_NUM_PROCS="002", DFCN_MAX_SESSIONS="010",
        DFCN_ALLOW_WEBSOCKET_ORIGIN=" a.example , b.example:0443,*.lab.example:*,",
        DFCN_ALLOW_HOST="a.example:080 ,b.example")
    assert code == 0, err
    assert _option(argv, "--port") == ["80"] and _option(argv, "--num-procs") == ["2"]
    assert _option(argv, "--allow-websocket-origin") == ["a.example", "b.example:443",
                                                         "*.lab.example:*"]
    assert "DFCN_ALLOW_HOST=a.example:80,b.example" in argv
    assert "DFCN_MAX_SESSIONS=10" in argv
    code, argv, err = _entrypoint(tmp_path, DFCN_PORT="00080")
    assert _option(argv, "--allow-websocket-origin") == ["localhost:80", "127.0.0.1:80"]


@pytest.mark.parametrize("setting, message", [
    ("DFCN_PORT=http", "DFCN_PORT must be an integer in [1, 65535]"),
    ("DFCN_PORT=70000", "DFCN_PORT must be an integer in [1, 65535]"),
    ("DFCN_PORT=0", "DFCN_PORT must be an integer in [1, 65535]"),
    ("DFCN_PORT=99999999999999999999", "DFCN_PORT must be an integer in [1, 65535]"),
    ("DFCN_NUM_PROCS=-1", "DFCN_NUM_PROCS must be an integer >= 0"),
    ("DFCN_NUM_PROCS=100000", "DFCN_NUM_PROCS must be an integer >= 0"),
    ("DFCN_NUM_PROCS=1.5", "DFCN_NUM_PROCS must be an integer >= 0"),
    ("DFCN_MAX_SESSIONS=-3", "DFCN_MAX_SESSIONS must be an integer in [0, 100000]"),
    ("DFCN_ALLOW_WEBSOCKET_ORIGIN=a b,c", "without scheme, path or spaces, got 'a b'"),
    ("DFCN_ALLOW_WEBSOCKET_ORIGIN=https://dfcn.example.org", "without scheme"),
    ("DFCN_ALLOW_WEBSOCKET_ORIGIN= , ", "must list at least one host[:port]"),
    ("DFCN_ALLOW_WEBSOCKET_ORIGIN=a.example:99999", "port outside [1, 65535]"),
    ("DFCN_ALLOW_WEBSOCKET_ORIGIN=:80", "has no host"),
    ("DFCN_ALLOW_HOST=a b", "DFCN_ALLOW_HOST entries are host[:port]"),
    ("DFCN_ALLOW_HOST=,", "DFCN_ALLOW_HOST must list at least one host[:port]"),
])
def test_entrypoint_refuses_with_a_message(tmp_path, setting, message):
    name, value = setting.split("=", 1)
    code, argv, err = _entrypoint(tmp_path, **{name: value})
    assert code == 64 and not argv, (code, argv, err)
    assert err.startswith("dfcn-serve: ") and name in err and message in err, err


def test_sigterm_to_the_parent_stops_every_worker():
    """``--num-procs 2``: SIGTERM to the parent stops the forked workers too."""
    port = _driver.free_port()
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-m", "panel", "serve", "app", "--port", str(port),
                             "--num-procs", "2", "--liveness"], cwd=ROOT, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        children = []
        while len(children) < 2:
            assert time.monotonic() < deadline and proc.poll() is None, "workers did not start"
            children = [int(p) for p in Path(f"/proc/{proc.pid}/task/{proc.pid}/children")
                        .read_text().split()]
            time.sleep(0.5)
        while True:  # both workers serve
            try:
                if _request(port, "/liveness", {"Host": f"localhost:{port}"}, timeout=5)[0] == 200:
                    break
            except OSError:
                pass
            assert time.monotonic() < deadline, "no /liveness"
            time.sleep(0.5)
        proc.send_signal(signal.SIGTERM)
        proc.wait(10)
        deadline = time.monotonic() + 5
        while any(Path(f"/proc/{c}").exists() for c in children):
            alive = [c for c in children if Path(f"/proc/{c}").exists()
                     and Path(f"/proc/{c}/stat").read_text().split()[2] != "Z"]
            if not alive:
                break
            assert time.monotonic() < deadline, f"workers {alive} survived their parent"
            time.sleep(0.1)
    finally:
        for pid in [proc.pid] + children:
            try:
                os.kill(pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        proc.wait(10)
