import os
from pathlib import Path

import pytest

# MuJoCo's offscreen renderer on a machine without a screen or GPU.
os.environ.setdefault("MUJOCO_GL", "egl")

# Debian's Chromium, driven by Playwright (no browser download): one per test worker, shared by the
# editor's and the dashboard's browser tests (they run in one xdist group).
CHROMIUM = os.environ.get("REHAB_STUDIO_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking"]


@pytest.fixture(scope="session")
def chromium():
    if not Path(CHROMIUM).exists():
        pytest.skip(f"no Chromium at {CHROMIUM} (scripts/setup --dev installs Debian's chromium)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield browser
        browser.close()
