"""Entry point of the dfcn explorer: ``panel serve app``.

Everything is built inside this script, which Panel runs once per session:
sessions share no mutable state.  The scene lives in the URL: a link
reopens the same scene (see :func:`app.views.sync_url`, which reads the
request's query and validates every value); the URL is applied to the
state before anything is computed.
"""

import pathlib
import sys

_ROOT = pathlib.Path(__file__).resolve().parents[1]
try:  # run from a checkout without installing dfcn
    import dfcn  # noqa: F401
    import app.views  # noqa: F401
except ImportError:
    sys.path.insert(0, str(_ROOT))

import panel as pn  # noqa: E402

from app.state import Explorer  # noqa: E402
from app.views import build, sync_url  # noqa: E402

pn.extension(notifications=False)

state = Explorer()
sync_url(state)   # from the request: not pn.state.location (see sync_url)
template, scene = build(state)
template.servable(title="dfcn explorer")
