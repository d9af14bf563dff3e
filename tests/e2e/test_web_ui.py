"""README's first command end to end, seen through a real browser: `roadlab demo` (server + worker +
demo pipeline) serves the web UI, and headless Chromium renders every page from the live API."""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from tests.e2e.harness import REPO, free_port, wait_for

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    workdir = tmp_path_factory.mktemp("demo")
    port = free_port()
    env = {**os.environ, "ROADLAB_DATA_DIR": str(workdir), "ROADLAB_DEMO_DATA": "true"}
    env.pop("ROADLAB_DATABASE_URL", None)
    proc = subprocess.Popen(
        [sys.executable, "-m", "server.cli", "demo", "--port", str(port)],
        cwd=REPO,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    url = f"http://127.0.0.1:{port}"
    try:
        wait_for(lambda: httpx.get(f"{url}/api/health", timeout=2).status_code == 200, 120, "the demo server")

        def campaign_done() -> bool:
            items = httpx.get(f"{url}/api/campaigns", timeout=5).json()["items"]
            return bool(items) and items[0]["state"] == "completed"

        wait_for(campaign_done, 180, "the demo campaign to complete on the demo worker", interval_s=1)
        yield url
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)


def render(url: str, profile: Path) -> str:
    """The DOM after the page's scripts ran (headless Chromium, no network beyond loopback)."""
    assert CHROMIUM, "Chromium is required for the browser tests (scripts/bootstrap installs it)"
    out = subprocess.run(
        [
            CHROMIUM,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            f"--user-data-dir={profile}",
            "--virtual-time-budget=15000",
            "--dump-dom",
            url,
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    return out.stdout


def error_shown(dom: str) -> str | None:
    m = re.search(r'<p id="error" class="error"( hidden="")?>(.*?)</p>', dom, re.S)
    assert m, "error box missing from the page"
    return None if m.group(1) else m.group(2)


@pytest.mark.slow
def test_demo_pages_render_live_data(demo: str, tmp_path: Path) -> None:
    runs = httpx.get(f"{demo}/api/runs", timeout=5).json()["items"]
    assert len(runs) == 5 and all(r["state"] == "completed" for r in runs), runs
    adaptive = next(r["id"] for r in runs if r["controller"]["kind"] == "adaptive")
    expectations = {
        "#recordings": ["Demo: cobblestones 20 km/h", "Recordings (3)"],
        "#recording/1": ["az_front", "m/s^2", "Export RPC III"],
        "#fit/1": ["R² [-]", "Measured vs fitted", "Amplitude spectrum"],
        "#references": ["limited by"],
        "#rigs": ["sim-1"],
        "#runs": ["completed"],
        f"#run/{adaptive}": ["Tracking (paper Table 3)", "RMSE [mm]", "parameter estimates", "<canvas"],
        "#campaigns": ["Demo durability campaign"],
    }
    for page, needles in expectations.items():
        dom = render(f"{demo}/{page}", tmp_path / "profile")
        assert error_shown(dom) is None, f"{page}: {error_shown(dom)}"
        for needle in needles:
            assert needle in dom, f"{page}: {needle!r} not rendered"
