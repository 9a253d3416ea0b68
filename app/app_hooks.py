"""Bokeh lifecycle hooks of the explorer (``panel serve app`` loads this file
once per server process, before forking ``--num-procs`` workers).

The server-level guards live in :mod:`app.server`: Host and Origin
allow-lists, the session limit, and a SIGTERM that stops the process within
seconds whatever is running.  Invalid settings stop the server at start.
"""

import os
import pathlib
import signal
import sys

try:  # run from a checkout without installing dfcn
    import app.server  # noqa: F401
except ImportError:
    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from app import server  # noqa: E402

try:
    server.Settings.from_environ()
except ValueError as error:
    print(f"dfcn: {error}", file=sys.stderr, flush=True)
    raise SystemExit(64) from None

# Workers forked by --num-procs inherit this; each tells itself apart by pid.
_PARENT_PID = os.getpid()
# Until the server's own handler is installed, and for good in the parent of
# --num-procs workers (which never runs an event loop): SIGTERM exits at once,
# also as PID 1 of a container, where the default action would be ignored.
signal.signal(signal.SIGTERM, server.exit_now)


def on_server_loaded(server_context):
    server.on_server_loaded(server_context, parent_pid=_PARENT_PID)


def on_session_created(session_context):
    server.on_session_created(session_context)
