"""Headless Chromium (the Debian /usr/bin/chromium, driven by Playwright; no browser download) for
the browser tests, with screenshots of every page saved under test-artifacts/ (gitignored)."""

from __future__ import annotations

import re
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from tests.e2e.harness import REPO

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
ARTIFACTS = REPO / "test-artifacts"


@contextmanager
def browser_page(shots: str) -> Iterator[Any]:
    """A Playwright page (1366x900, downloads accepted); console errors are collected on page.errors."""
    from playwright.sync_api import sync_playwright

    assert CHROMIUM, "Chromium is required for the browser tests (scripts/test installs it)"
    out = ARTIFACTS / shots
    out.mkdir(parents=True, exist_ok=True)
    with sync_playwright() as p:
        # software WebGL (SwiftShader) for the live view's 3D scene
        browser = p.chromium.launch(
            executable_path=CHROMIUM,
            args=["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"],
        )
        context = browser.new_context(viewport={"width": 1366, "height": 900}, accept_downloads=True)
        page = context.new_page()
        page.set_default_timeout(60_000)  # a loaded CI machine: jobs start child processes
        page.set_default_navigation_timeout(120_000)
        page.errors = []  # type: ignore[attr-defined]
        page.on("pageerror", lambda e: page.errors.append(str(e)))  # type: ignore[attr-defined]
        page.on(
            "console", lambda m: print(f"browser console {m.type}: {m.text}") if m.type == "error" else None
        )
        page.shot_dir = out  # type: ignore[attr-defined]
        try:
            yield page
        except BaseException:
            page.screenshot(path=str(out / "failure.png"), full_page=True)
            print("page errors:", page.errors)  # type: ignore[attr-defined]
            raise
        finally:
            context.close()
            browser.close()


def shot(page: Any, name: str, *, full_page: bool = True) -> Path:
    """Save a screenshot (the live view's WebGL page: full_page=False, it renders slowly in software)."""
    path: Path = page.shot_dir / (re.sub(r"[^a-z0-9_-]+", "-", name.lower()) + ".png")
    page.wait_for_timeout(300)  # let uPlot finish drawing
    page.screenshot(path=str(path), full_page=full_page, timeout=90_000, animations="disabled")
    return path


def sign_in(page: Any, base_url: str, user: str, password: str) -> None:
    """Sign in through the sign-in page, as a person would; back on the UI with the user shown."""
    page.goto(base_url + "/login.html")
    page.fill("#login-form [name=username]", user)
    page.fill("#login-form [name=password]", password)
    page.click("#login-form button[type=submit]")
    page.wait_for_selector(f"#whoami:has-text('{user}')")
