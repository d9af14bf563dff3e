"""README's first command end to end, seen through a real browser: `roadlab demo` (server + worker +
demo pipeline + its admin) serves the web UI; headless Chromium signs in through the sign-in page
and renders every page from the live API."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from tests.e2e.browser import browser_page, shot, sign_in
from tests.e2e.harness import REPO, free_port, wait_for


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, str]]:
    """The demo's URL and its admin's password (made by the demo, read from its data dir)."""
    workdir = tmp_path_factory.mktemp("demo")
    port = free_port()
    env = {**os.environ, "ROADLAB_DATA_DIR": str(workdir), "ROADLAB_DEMO_DATA": "true"}
    env.pop("ROADLAB_DATABASE_URL", None)
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "roadlab_core.cli",
            "demo",
            "--port",
            str(port),
            "--viser-port",
            str(free_port()),
        ],
        cwd=REPO,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    url = f"http://127.0.0.1:{port}"
    try:
        wait_for(lambda: httpx.get(f"{url}/api/health", timeout=2).status_code == 200, 120, "the demo server")
        password = (workdir / "demo-admin-password.txt").read_text().strip()
        http = httpx.Client(base_url=url, timeout=5)
        r = http.post("/api/auth/login", json={"username": "demo-admin", "password": password})
        assert r.status_code == 200, r.text

        def campaign_done() -> bool:
            items = http.get("/api/campaigns").json()["items"]
            return bool(items) and items[0]["state"] == "completed"

        wait_for(campaign_done, 180, "the demo campaign to complete on the demo worker", interval_s=1)
        runs = [r for r in http.get("/api/runs").json()["items"] if r["campaign_id"]]
        assert len(runs) == 5 and all(r["state"] == "completed" for r in runs), runs
        http.close()
        yield url, password
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)


def error_shown(dom: str) -> str | None:
    m = re.search(r'<p id="error"([^>]*)>(.*?)</p>', dom, re.S)
    assert m, "error box missing from the page"
    return None if "hidden" in m.group(1) else m.group(2)


@pytest.mark.slow
def test_demo_pages_render_live_data(demo: tuple[str, str]) -> None:
    url, password = demo
    expectations = {
        "#recordings": ["Demo: cobblestones 20 km/h", "Stored recordings (3)"],
        "#recording/1": ["az_front", "m/s^2", "Export RPC III"],
        "#fit/1": ["R² [-]", "Measured vs fitted", "Amplitude spectrum"],
        "#references": ["limited by"],
        "#rigs": ["sim-1", "sim-live"],
        "#runs": ["completed"],
        "#campaigns": ["Demo durability campaign", "Fatigue damage", "done / plan k=5", "<canvas"],
        "#recording/2": ["range-mean matrix", "stored with the record"],
        "#iterations": ["New drive iteration", "Front axle target", "az_front", "no drive iterations yet"],
    }
    with browser_page("web-ui") as page:
        page.goto(f"{url}/#runs")
        page.wait_for_url(re.compile(r"/login\.html"))  # not signed in: the UI sends us to sign in
        sign_in(page, url, "demo-admin", password)
        with httpx.Client(base_url=url, timeout=5, headers={"Cookie": _cookies(page)}) as http:
            runs = [r for r in http.get("/api/runs").json()["items"] if r["campaign_id"]]
        adaptive = next(r["id"] for r in runs if r["controller"]["kind"] == "adaptive")
        expectations[f"#run/{adaptive}"] = [
            "Tracking (paper Table 3)",
            "RMSE [mm]",
            "parameter estimates",
            "<canvas",
            "Response channels (the bike on the rig)",
            "axle_front_acc",
        ]
        for hash_, needles in expectations.items():
            page.goto(f"{url}/{hash_}")
            wait_for(
                lambda n=needles: all(x in page.content() for x in n), 60, f"{hash_} to render {needles}"
            )
            dom = page.content()
            assert error_shown(dom) is None, f"{hash_}: {error_shown(dom)}"
            shot(page, hash_.strip("#").replace("/", "-"))
        assert page.errors == [], page.errors  # type: ignore[attr-defined]


def _cookies(page: Any) -> str:
    return "; ".join(f"{c['name']}={c['value']}" for c in page.context.cookies())
