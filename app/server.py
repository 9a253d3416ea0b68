"""Server-level guards of the explorer: Host and Origin allow-lists, a session
limit, and a SIGTERM that stops the process whatever is running.

Installed once per server process by ``app/app_hooks.py`` (Bokeh's
directory-app lifecycle hooks, so it works for ``panel serve app`` and in the
container alike); per session only :func:`on_session_created` runs, before
the app builds its document.

Settings (environment variables, read when the server starts)

``DFCN_ALLOW_HOST``
    comma-separated ``host[:port]`` patterns (Bokeh's allow-list syntax, ``*``
    wildcards) that the HTTP ``Host`` header must match on every request.
    Default: the websocket origins (``--allow-websocket-origin``, by default
    ``localhost`` on the served port) plus the ``127.0.0.1`` twin of every
    ``localhost`` entry and vice versa.  Blocks DNS rebinding: a hostile page
    whose name resolves to this server sends its own name as ``Host``.
``DFCN_MAX_SESSIONS``
    most open pages one process serves; a new page beyond it gets a short
    HTML page with status 503 and ``Retry-After`` instead of a hang.  A page
    counts while its websocket is open, or until it opens (at most
    :data:`UNUSED_SESSION_S`); a closed or reloaded tab stops counting at
    once.  ``0`` = no limit.  Default 10 (see the README's capacity section).

Resources come from the server itself: Panel points a document's stylesheets
at its CDN unless the page rendering has set the document's ``dist_url``; a
document Bokeh creates for a websocket whose page session was already
discarded (under load) never gets it, so :func:`on_session_created` sets it
first.  An unused session also lives :data:`UNUSED_SESSION_S` (Bokeh: 15 s,
unless ``--unused-session-lifetime`` is given): under load a page's websocket
can arrive later than that, and a discarded session costs a second document.

The websocket ``Origin`` is checked here too, on every upgrade, against the
same list Bokeh uses: Tornado 6.6 accepts same-origin-looking requests
(``Origin`` equal to ``Host``, or ``Sec-Fetch-Site: same-origin``/``none``)
before Bokeh's own origin check is consulted.
"""

from __future__ import annotations

import asyncio
import gc
import html
import logging
import os
import signal
import sys
import threading
from dataclasses import dataclass
from urllib.parse import urlsplit

from bokeh.server.util import check_allowlist, create_hosts_allowlist
from bokeh.settings import settings as bokeh_settings
from tornado.routing import Matcher, Rule
from tornado.web import RequestHandler

log = logging.getLogger("dfcn.server")

#: Sessions per process unless ``DFCN_MAX_SESSIONS`` says otherwise.
DEFAULT_MAX_SESSIONS = 10
#: Seconds an unused session (page served, websocket not open yet, or tab
#: closed) is kept, where Bokeh's default is not overridden.
UNUSED_SESSION_S = 60
#: Seconds between SIGTERM and a forced exit if threads still hold the process.
EXIT_GRACE_S = 2.0
#: Seconds a refused page asks the browser to wait before retrying.
RETRY_AFTER_S = 30

FULL_PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>dfcn explorer: server full</title></head>
<body style="font-family: sans-serif; max-width: 40em; margin: 3em auto; line-height: 1.5">
<h1>The dfcn explorer is full</h1>
<p>This server already has {n} open pages, its limit. Please try again in a
minute (close a tab you no longer use), or ask whoever runs it to start more
processes or containers.</p>
</body></html>
"""


@dataclass(frozen=True)
class Settings:
    """Server settings read from the environment.

    Attributes
    ----------
    allow_host : tuple of str or None
        ``DFCN_ALLOW_HOST`` as Bokeh host patterns (``name:port``), or None
        for the default (the websocket origins, see the module docstring).
    max_sessions : int
        ``DFCN_MAX_SESSIONS``; 0 means no limit.
    """

    allow_host: tuple[str, ...] | None
    max_sessions: int

    @classmethod
    def from_environ(cls, environ=os.environ):
        """Parse the settings; ValueError naming the variable if one is invalid."""
        raw = environ.get("DFCN_ALLOW_HOST")
        hosts = None
        if raw is not None:
            entries = [e.strip() for e in raw.split(",")]
            for entry in entries:
                if any(c.isspace() for c in entry) or "/" in entry:
                    raise ValueError("DFCN_ALLOW_HOST entries are host[:port] without "
                                     f"scheme, path or spaces, got {entry!r}")
            entries = [e for e in entries if e]
            if not entries:
                raise ValueError(f"DFCN_ALLOW_HOST must list at least one host[:port], got {raw!r}")
            try:
                hosts = tuple(create_hosts_allowlist(entries, None))
            except ValueError as error:
                raise ValueError(f"DFCN_ALLOW_HOST: {error}") from None
        raw = environ.get("DFCN_MAX_SESSIONS", str(DEFAULT_MAX_SESSIONS)).strip()
        if not raw.isdigit() or int(raw) > 100_000:
            raise ValueError("DFCN_MAX_SESSIONS must be an integer in [0, 100000] "
                             f"(0 = no limit), got {raw!r}")
        return cls(allow_host=hosts, max_sessions=int(raw))


def default_hosts(origins):
    """The ``Host`` allow-list implied by the websocket origins: each origin,
    and ``127.0.0.1`` for ``localhost`` (and back) on the same port."""
    hosts = list(origins)
    twins = {"localhost": "127.0.0.1", "127.0.0.1": "localhost"}
    for entry in origins:
        name, _, port = entry.rpartition(":")
        if name in twins:
            hosts.append(f"{twins[name]}:{port}")
    return tuple(dict.fromkeys(hosts))


class Guard:
    """What every request must pass before Bokeh or Panel sees it."""

    def __init__(self, tornado_app, settings):
        self.tornado_app = tornado_app
        self.settings = settings
        self.prefix = getattr(tornado_app, "prefix", "") or ""
        self.app_paths = {self.prefix + route for route in tornado_app.applications}
        self.app_paths |= {path.rstrip("/") + "/" for path in self.app_paths}
        self._connected = set()

    def origins(self):
        return set(bokeh_settings.allowed_ws_origin() or self.tornado_app.websocket_origins)

    def hosts(self):
        return self.settings.allow_host or default_hosts(sorted(self.origins()))

    def _live_sessions(self):
        for ctx in self.tornado_app.applications.values():
            yield from ctx.sessions

    def watch_connections(self):
        """Remember which sessions have had a websocket (run every second)."""
        live = {}
        for session in self._live_sessions():
            live[session.id] = session
            if session.connection_count > 0:
                self._connected.add(session.id)
        self._connected &= live.keys()

    def sessions(self):
        """Open pages: connected, or served and not connected yet."""
        self.watch_connections()
        return sum(1 for s in self._live_sessions()
                   if s.connection_count > 0 or s.id not in self._connected)

    def refusal(self, request):
        """``(status, reason)`` to refuse ``request`` with, or None to let it through."""
        host = request.headers.get("Host", "").strip().lower()
        if request.path == self.prefix + "/liveness" and "endpoint" not in request.query_arguments:
            return None  # orchestrators probe by address, and the answer says nothing
        if not host or not check_allowlist(host, self.hosts()):
            return 403, f"Host {host!r} is not allowed (DFCN_ALLOW_HOST)"
        if request.headers.get("Upgrade", "").lower() == "websocket":
            origin = request.headers.get("Origin")
            if origin is not None:
                netloc = urlsplit(origin).netloc.lower()
                if not netloc or not check_allowlist(netloc, self.origins()):
                    return 403, f"Origin {origin!r} is not allowed (--allow-websocket-origin)"
        elif (request.method in ("GET", "HEAD") and request.path in self.app_paths
              and self.settings.max_sessions
              and self.sessions() >= self.settings.max_sessions):
            return 503, "full"
        return None


class _Refused(Matcher):
    def __init__(self, guard):
        self.guard = guard

    def match(self, request):
        refusal = self.guard.refusal(request)
        if refusal is None:
            return None
        return {"target_kwargs": {"status": refusal[0], "reason": refusal[1],
                                  "guard": self.guard}}


class RefusedHandler(RequestHandler):
    """Answers a refused request: 403 with a reason, or the 'server full' page."""

    def initialize(self, status, reason, guard):
        self.status, self.reason, self.guard = status, reason, guard

    def _refuse(self):
        self.set_status(self.status)
        self.set_header("Cache-Control", "no-store")
        if self.status == 503:
            self.set_header("Retry-After", str(RETRY_AFTER_S))
            self.set_header("Content-Type", "text/html; charset=utf-8")
            self.finish(FULL_PAGE.format(n=self.guard.settings.max_sessions))
            log.warning("session limit %d reached: refused a new page",
                        self.guard.settings.max_sessions)
        else:
            self.set_header("Content-Type", "text/plain; charset=utf-8")
            self.finish(self.reason + "\n")
            log.warning("refused %s %s: %s", self.request.method,
                        html.escape(self.request.path), self.reason)

    get = head = post = put = delete = patch = options = _refuse

    def check_xsrf_cookie(self):
        pass


def find_tornado_app(application_context):
    """The Bokeh Tornado application serving ``application_context``.

    Bokeh hands lifecycle hooks no reference to it, so it is looked up among
    the live objects, once per process.
    """
    from bokeh.server.tornado import BokehTornado
    for obj in gc.get_objects():
        if isinstance(obj, BokehTornado) and any(
                ctx is application_context for ctx in obj.applications.values()):
            return obj
    raise RuntimeError("no Bokeh Tornado application serves this app")


def install_guard(tornado_app, settings):
    """Put the guard in front of every route of ``tornado_app``."""
    guard = Guard(tornado_app, settings)
    tornado_app.default_router.rules.insert(0, Rule(_Refused(guard), RefusedHandler))
    return guard


def _shutdown_work():
    """Kill the slow solves of every session (``app.work.shutdown``, if the
    work module is loaded in this process)."""
    work = sys.modules.get("app.work")
    shutdown = getattr(work, "shutdown", None)
    if shutdown is not None:
        try:
            shutdown()
        except Exception:  # the exit must not depend on it
            log.exception("app.work.shutdown failed")


def _exit_soon(grace):
    """Leave the process after ``grace`` seconds even if non-daemon threads
    (a solve in a worker thread) would keep the interpreter waiting."""
    timer = threading.Timer(grace, lambda: (sys.stdout.flush(), sys.stderr.flush(),
                                            os._exit(0)))
    timer.daemon = True
    timer.start()


def exit_now(signum=None, frame=None):
    """A ``signal.signal`` handler: leave at once (the workers of a
    ``--num-procs`` parent follow it, see :func:`_die_with_parent`)."""
    print("dfcn: received SIGTERM, exiting", file=sys.stderr, flush=True)
    os._exit(0)


def on_sigterm(loop=None):
    """Stop this server process now: kill the slow solves, stop the event loop
    (Bokeh then stops the server), and exit within :data:`EXIT_GRACE_S`."""
    print("dfcn: received SIGTERM, shutting down", file=sys.stderr, flush=True)
    _shutdown_work()
    _exit_soon(EXIT_GRACE_S)
    (loop or asyncio.get_event_loop()).stop()


def _die_with_parent():
    """In a worker forked by ``--num-procs``, get SIGTERM when the parent dies
    (Linux ``prctl(PR_SET_PDEATHSIG)``), so stopping the parent stops all."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        log.warning("could not tie this worker to its parent process")


def on_session_created(session_context):
    """Point the new document's Panel resources at this server, before the
    app builds anything in it (Panel falls back to its CDN otherwise)."""
    from panel.io.resources import LOCAL_DIST
    doc = getattr(session_context, "_document", None)
    if doc is not None:
        doc._template_variables.setdefault("dist_url", LOCAL_DIST)


def _keep_unused_sessions(tornado_app):
    from bokeh.server.tornado import DEFAULT_UNUSED_LIFETIME_MS
    attr = "_unused_session_lifetime_milliseconds"
    if getattr(tornado_app, attr, None) == DEFAULT_UNUSED_LIFETIME_MS:
        setattr(tornado_app, attr, 1000 * UNUSED_SESSION_S)


def on_server_loaded(server_context, *, parent_pid=None):
    """Install the guard and the SIGTERM handler in this server process."""
    settings = Settings.from_environ()
    tornado_app = find_tornado_app(server_context.application_context)
    guard = install_guard(tornado_app, settings)
    _keep_unused_sessions(tornado_app)
    from tornado.ioloop import PeriodicCallback
    guard.watcher = PeriodicCallback(guard.watch_connections, 1000)
    guard.watcher.start()
    loop = asyncio.get_event_loop()
    # Replaces Bokeh's handler (which only stops the loop; the interpreter then
    # waits for every worker thread).
    loop.add_signal_handler(signal.SIGTERM, on_sigterm, loop)
    if parent_pid is not None and os.getpid() != parent_pid:
        _die_with_parent()
        if os.getppid() != parent_pid:  # the parent died before prctl
            on_sigterm(loop)
    log.info("dfcn: hosts %s, websocket origins %s, at most %s sessions",
             ",".join(guard.hosts()), ",".join(sorted(guard.origins())),
             settings.max_sessions or "unlimited")
    return guard
