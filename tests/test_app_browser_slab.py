"""Numerical slabs in the served explorer: drawn as fast as the rest of the page.

The slab view of a star without closed forms (vertical, rotated) goes
through the multiple-shooting solver; at the explorer's default data and at
deep slabs it must answer like any other view (no lasting "Solving..."),
and what it draws must be a solution: the imposed densities at the faces,
sigma_zz and sigma_xz constant in z.
"""

import re
import time

import numpy as np
import pytest

pytestmark = pytest.mark.browser

sync_api = pytest.importorskip("playwright.sync_api")

from app._driver import launch, open_app, serve  # noqa: E402

#: The explorer's default boundary data, as the URL would carry them.
DEFAULT_BC = (3.0, 3.0, 1.0, 3.0, 3.0, 1.0)

CASES = [
    # (query, entering directions at the top, at the bottom)
    ("orientation=vertical&slab_depth=20", (0, 1, 5), (2, 3, 4)),
    ("orientation=vertical&slab_depth=1000", (0, 1, 5), (2, 3, 4)),
    ("orientation=rotated&phi_deg=-15&slab_depth=100", (0, 1, 5), (2, 3, 4)),
]


@pytest.fixture(scope="module")
def server():
    with serve() as (url, proc):
        yield url, proc
        log = proc.log_path.read_text(errors="replace")
    assert "Traceback" not in log, log[-4000:]


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as pw:
        b = launch(pw)
        yield b
        b.close()


@pytest.mark.parametrize("query,top,bottom", CASES, ids=[c[0] for c in CASES])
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
