"""Shared test configuration: floating-point trouble fails loudly; one
headless Chromium per browser-test module."""

import numpy as np
import pytest


@pytest.fixture(autouse=True)
def _raise_on_float_errors():
    old = np.seterr(all="raise", under="ignore")
    yield
    np.seterr(**old)


@pytest.fixture(scope="module")
def browser():
    """Debian's Chromium through Playwright (nothing is downloaded)."""
    sync_api = pytest.importorskip("playwright.sync_api")
    from app._driver import launch

    with sync_api.sync_playwright() as pw:
        b = launch(pw)
        yield b
        b.close()
