"""Fixtures every test package may use.

``playwright_instance``: one Playwright for the whole run. Its sync API runs an event loop for as long as it is
open, so a second ``sync_playwright()`` in the same run (a module of its own after the e2e suite) is refused;
every browser test takes this one.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    from playwright.sync_api import Playwright

CHROMIUM = os.environ.get("SONOSPINE_CHROMIUM", "/usr/bin/chromium")  # Debian's chromium (make browser)


@pytest.fixture(scope="session")
def playwright_instance() -> Iterator[Playwright]:
    from playwright.sync_api import sync_playwright

    if not Path(CHROMIUM).exists():
        pytest.fail(f"{CHROMIUM} is missing: run `make browser` (Debian's chromium package)")
    with sync_playwright() as p:
        yield p
