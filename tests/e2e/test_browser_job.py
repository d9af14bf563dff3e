"""The whole job through the web UI in headless Chromium, with no API call by the test itself:
upload a phone CSV without units (units given in the form) and the Belgian-block RPC III file,
fit, build a reference (refused first, then with velocity scaling), start a run and watch its
progress, abort it, run another to the end, open the report, download CSV and RPC III, plan a
campaign; every error case of issue 11 shows its message next to the form or button that caused
it. A real server and a real-time simulated-rig worker run as processes; a screenshot of every
page is saved under test-artifacts/browser-job/."""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.e2e.browser import browser_page, shot, sign_in
from tests.e2e.harness import ServerProcess, WorkerProcess, free_port, start_worker

BELGIAN = "belgian-block-rpc3/belgian_block_20kph_pass02.rsp"
pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]  # a loaded machine: the worker compiles its loop


VISER_PORT = free_port()


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[ServerProcess, WorkerProcess, Path]]:
    tmp = tmp_path_factory.mktemp("browser-job")
    server = ServerProcess(tmp, lease_seconds=4.0, env_extra={"ROADLAB_LIVE_VIEW_PORT": str(VISER_PORT)})
    server.start(timeout_s=180)  # a loaded machine
    worker = start_worker(server, "sim-browser", "--real-time")
    try:
        yield server, worker, tmp
    finally:
        worker.kill()
        server.stop()


def phone_csv(path: Path, n: int = 4000) -> Path:
    """A phone logger's export: a device-id text column, time in ms, AccZ/AccX in g without units,
    95 single samples at the +-8 g rail."""
    rng = np.random.default_rng(7)
    t_ms = np.arange(n) * 10.0
    acc = np.sin(2 * np.pi * 2.0 * t_ms / 1000) * 2.0 + 2.6 * rng.standard_normal(n)
    acc = np.clip(acc, -8.0, 8.0)
    rows = [
        f"{'Abj' if i % 3 else 'HS'},{t:.0f},{a:.4f},{0.2 * a:.4f}"
        for i, (t, a) in enumerate(zip(t_ms, acc, strict=True))
    ]
    path.write_text("ID,time_ms,AccZ,AccX\n" + "\n".join(rows) + "\n")
    return path


def form_error(page: Any, form: str) -> str:
    """The error shown under a form (fits and references run as jobs in a child process: allow time)."""
    box = page.locator(f"{form} .form-error").last
    box.wait_for(state="visible", timeout=180_000)
    return str(box.inner_text())


def upload(page: Any, path: Path, **fields: str) -> None:
    page.goto(page.base + "/#recordings")
    page.wait_for_selector("#upload-form")
    page.set_input_files("#upload-file", str(path))
    for name, value in fields.items():
        if name == "resample":
            page.check("#upload-form [name=resample]")
        else:
            page.fill(f"#upload-form [name={name}]", value)
    page.click("#upload-form button[type=submit]")


def test_whole_job_in_the_browser(stack, shared_data: Path) -> None:  # type: ignore[no-untyped-def]
    server, worker, tmp = stack
    with browser_page("browser-job") as page:
        page.base = server.url
        page.goto(server.url + "/#recordings")
        page.wait_for_url(re.compile(r"/login\.html"))  # not signed in yet: to the sign-in page
        shot(page, "00-sign-in")
        sign_in(page, server.url, server.admin_name, server.admin_password)
        page.goto(server.url + "/#recordings")
        page.wait_for_selector("#upload-form")
        shot(page, "01-recordings-empty")

        # ---- upload errors, each shown under the upload form in words
        (tmp / "empty.csv").write_bytes(b"")
        upload(page, tmp / "empty.csv")
        assert "empty file" in form_error(page, "#upload-form")
        (tmp / "image.csv").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)) * 8)
        upload(page, tmp / "image.csv")
        assert "binary data, not text" in form_error(page, "#upload-form")
        (tmp / "one.csv").write_text("AccZ\n1.0\n2.0\n3.0\n")
        upload(page, tmp / "one.csv")
        assert "no time column found" in form_error(page, "#upload-form")
        shot(page, "02-upload-error")

        # ---- a phone CSV without units: the unit given in the form, text column skipped, rails found
        phone = phone_csv(tmp / "phone-cobbles.csv")
        upload(page, phone, units_all="g", road_surface="cobblestones", speed_m_s="5.556")
        page.wait_for_url(re.compile(r"#recording/\d+"))
        page.wait_for_selector("figure.plot")
        body = page.inner_text("main")
        assert "AccZ" in body and "m/s^2" in body
        assert "column 1 'ID' holds text" in body
        assert re.search(r"\d+ samples at the upper rail 78\.45", body), body
        assert "clipped (sensor at its rail)" in body and "unit missing" not in body
        phone_page = page.url
        shot(page, "03-recording-phone")

        upload(page, phone)  # the same file again
        assert "already uploaded" in form_error(page, "#upload-form")

        # ---- a unit corrected later in the channel table (PATCH), shown in the notes
        page.goto(phone_page)
        page.wait_for_selector("figure.plot")
        row = page.locator("tr", has_text="AccX")
        row.locator("input.unit-input").fill("furlong")
        row.locator("button", has_text="set").click()
        row.locator(".form-error").wait_for(state="visible")
        assert "unknown unit 'furlong'" in str(row.locator(".form-error").inner_text())
        row.locator("input.unit-input").fill("m/s^2")
        row.locator("button", has_text="set").click()
        page.wait_for_selector("text=unit of 'AccX' corrected from g to m/s^2")

        # ---- a logger with an irregular time base: RPC III export refused beside the button, the
        # re-upload with "resample" refused with the way out, a resampled copy made on the page
        irregular = tmp / "irregular-logger.csv"
        t_irr = np.cumsum(np.random.default_rng(3).uniform(0.5, 1.5, 1500)) / 200.0
        irregular.write_text(
            "time [s],az [m/s^2]\n"
            + "\n".join(f"{t:.6f},{np.sin(2 * np.pi * 3 * t):.6f}" for t in t_irr)
            + "\n"
        )
        upload(page, irregular)
        page.wait_for_url(re.compile(r"#recording/\d+"))
        page.wait_for_selector("figure.plot")
        irregular_page = page.url
        page.click("#export-rpc3")
        refusal = page.locator(".actions .form-error").first
        refusal.wait_for(state="visible")
        assert "Resample" in refusal.inner_text()
        upload(page, irregular, resample="true")
        assert "Resample to a new recording" in form_error(page, "#upload-form")
        page.wait_for_selector(".dup-link a")
        shot(page, "03b-reupload-resample-refused")
        page.goto(irregular_page)
        page.wait_for_selector("#resample-form")
        page.click("#resample-form button[type=submit]")
        page.wait_for_function(
            f"() => location.href !== {irregular_page!r} && /#recording\\/\\d+/.test(location.hash)"
        )
        page.wait_for_selector("text=This is a resampled copy of")
        assert "irregular (own timestamps)" not in page.inner_text("main")
        shot(page, "03c-recording-resampled")
        with page.expect_download() as rsp_dl:
            page.click("#export-rpc3")
        assert Path(rsp_dl.value.path()).read_bytes()[:6] == b"FORMAT"

        # ---- the Belgian-block RPC III file
        upload(page, shared_data / BELGIAN, speed_m_s="5.556", road_surface="Belgian block")
        page.wait_for_url(re.compile(r"#recording/\d+"))
        page.wait_for_selector("figure.plot")
        assert "RPC3" in page.inner_text("main")
        shot(page, "04-recording-rpc3")

        # ---- fit: errors first, then a 10 s window of the left front wheel
        page.click("text=Fit a window")
        page.wait_for_selector("#fit-form")
        lf = page.eval_on_selector(
            "#fit-form select[name=channel]", "s => [...s.options].find(o => o.value.includes('LF')).value"
        )
        page.select_option("#fit-form select[name=channel]", lf)
        page.fill("#fit-form [name=start_s]", "400")
        page.fill("#fit-form [name=end_s]", "410")
        page.click("#fit-form button[type=submit]")
        assert "400" in form_error(page, "#fit-form")
        page.fill("#fit-form [name=start_s]", "100")
        page.fill("#fit-form [name=end_s]", "110")
        page.fill("#fit-form [name=k]", "5000")
        page.click("#fit-form button[type=submit]")
        assert form_error(page, "#fit-form").strip()
        shot(page, "05-fit-error")
        page.fill("#fit-form [name=k]", "72")
        page.click("#fit-form button[type=submit]")
        page.wait_for_url(re.compile(r"#fit/\d+"), timeout=180_000)
        page.wait_for_selector("text=Amplitude spectrum")
        body = page.inner_text("main")
        assert "RMSE [m/s^2]" in body and "residual" in body
        shot(page, "06-fit")

        # ---- reference: refused at scale 1 (velocity), the reason next to the form; then scaled
        page.click("text=Build a reference from this fit")
        page.wait_for_selector("#reference-form")
        page.click("#reference-form button[type=submit]")
        refusal = form_error(page, "#reference-form")
        assert "peak velocity" in refusal and "tick “scale down to the velocity limit”" in refusal
        shot(page, "07-reference-refused")
        page.check("#reference-form [name=scale_to_velocity]")
        # a dry run first: x/v/a against the rig's limit lines, nothing stored
        page.click("#reference-form button.preview-button")
        page.wait_for_selector(".reference-preview figure.plot", timeout=180_000)
        preview = page.inner_text(".reference-preview")
        assert "Preview (not stored)" in preview and "limited by velocity" in preview
        assert page.locator("#reference-form .form-error").is_hidden()
        shot(page, "07b-reference-preview")
        page.click("#reference-form button[type=submit]")
        page.wait_for_url(re.compile(r"#reference/\d+"), timeout=180_000)
        page.wait_for_selector("text=Against the rig's limits")
        page.wait_for_selector("figure.plot")
        assert "limited by velocity" in page.inner_text("main")
        shot(page, "08-reference")

        # ---- a run: progress, live view link, abort. The worker registers its rig once its loop is
        # compiled (numba; a fresh checkout compiles for a minute or two): wait for it on the rigs page
        ref_page = page.url
        page.goto(server.url + "/#rigs")
        page.wait_for_selector("text=sim-browser", timeout=400_000)
        page.goto(ref_page)
        page.wait_for_selector("text=Run this reference on a rig")
        page.click("text=Run this reference on a rig")
        page.wait_for_selector("#run-form")
        shot(page, "09-run-new")
        page.click("#run-form button[type=submit]")
        page.wait_for_url(re.compile(r"#run/\d+"))
        page.wait_for_selector(".state-running", timeout=240_000)  # the first worker start compiles the loop
        page.wait_for_function(
            "() => { const b = document.querySelector('.run-live .progress');"
            " return b && +b.getAttribute('aria-valuenow') >= 5; }",
            timeout=60_000,
        )
        assert page.locator("#live-view-link").count() == 1
        page.wait_for_selector("text=RMSE so far [mm]")
        shot(page, "10-run-running")
        page.click("button.abort")
        page.wait_for_selector(".state-aborted", timeout=60_000)
        assert page.locator("button.abort").count() == 0
        shot(page, "11-run-aborted")

        # ---- another run of the same reference to the end: report, downloads
        page.goto(server.url + "/#references")
        page.click("text=run it")
        page.wait_for_selector("#run-form")
        page.click("#run-form button[type=submit]")
        page.wait_for_url(re.compile(r"#run/\d+"))
        page.wait_for_selector(".state-completed", timeout=120_000)
        page.wait_for_selector("text=Tracking (paper Table 3)")
        body = page.inner_text("main")
        assert "RMSE [mm]" in body and "none: the supervisor did not trip" in body
        shot(page, "12-run-report")
        with page.expect_download() as csv_dl:
            page.click("text=Download channels (CSV)")
        assert csv_dl.value.suggested_filename.endswith(".csv")
        with page.expect_download() as rpc_dl:
            page.click("text=Download channels (RPC III)")
        rpc = Path(rpc_dl.value.path())
        assert rpc.read_bytes()[:6] == b"FORMAT"

        # ---- pages that list things
        for name in ("runs", "rigs", "references"):
            page.goto(f"{server.url}/#{name}")
            page.wait_for_selector("section.card")
            shot(page, f"13-{name}")
        page.goto(server.url + "/#rigs")
        page.wait_for_selector("text=sim-browser")
        assert re.search(r"idle|busy with run", page.inner_text("main"))

        # ---- a campaign: built in the form, runs, then pausing the completed campaign is refused
        page.goto(server.url + "/#campaigns")
        page.wait_for_selector("#campaign-form")
        page.fill("#campaign-form [name=name]", "Cobblestones once")
        # the damage planner in the builder: "equivalent to 1 km" (0.1 km a repetition) fills the repetitions
        page.fill("#campaign-form [name=target_km]", "1")
        page.fill("#campaign-form [name=road_km]", "0.1")
        page.click("#campaign-form .plan-button")
        page.wait_for_selector("#campaign-form .block-plan table")
        assert int(page.input_value("#campaign-form [name=reps]")) >= 1
        page.fill("#campaign-form [name=reps]", "1")  # one run is enough here
        page.click("#campaign-form button[type=submit]")
        page.wait_for_selector("text=#1 Cobblestones once")
        shot(page, "14-campaigns")
        page.wait_for_selector(".campaign .state-completed", timeout=120_000)
        page.locator(".campaign button", has_text="Pause").click()
        msg = page.locator(".campaign .form-error").first
        msg.wait_for(state="visible")
        assert "completed" in msg.inner_text()
        shot(page, "15-campaign-pause-refused")

        # ---- the audit log (admins): the campaign just made, by the signed-in admin, from loopback
        page.click("#nav-audit")
        page.wait_for_selector("text=campaign.create")
        row = page.locator("tr", has_text="campaign.create").first
        assert server.admin_name in row.inner_text() and "127.0.0.1" in row.inner_text()
        shot(page, "16-audit-log")

        assert page.errors == [], page.errors  # type: ignore[attr-defined]
    assert worker.proc.poll() is None, worker.log()


def test_live_view_during_a_run(stack) -> None:  # type: ignore[no-untyped-def]
    """A run queued from the UI on a real-time worker with its live view: the run page links to the
    view, the view shows the run (status, abort) and returns to idle after it. Screenshots of both."""
    server, _, _ = stack
    live = start_worker(server, "sim-live-view", "--real-time", viser_port=VISER_PORT)
    try:
        with browser_page("browser-job") as page:
            sign_in(page, server.url, server.admin_name, server.admin_password)
            page.goto(server.url + "/#rigs")
            page.wait_for_selector("text=sim-live-view", timeout=120_000)
            for _ in range(3):  # three 10 s runs back to back: time enough to open the view during one
                page.goto(server.url + "/#references")
                page.click("text=run it")
                page.wait_for_selector("#run-form")
                rig = page.eval_on_selector(
                    "#run-form select[name=rig_id]",
                    "s => [...s.options].find(o => o.text.includes('sim-live-view')).value",
                )
                page.select_option("#run-form select[name=rig_id]", rig)
                page.click("#run-form button[type=submit]")
                page.wait_for_url(re.compile(r"#run/\d+"))
                page.wait_for_selector("#live-view-link")
            href = page.get_attribute("#live-view-link", "href")
            assert href == f"http://127.0.0.1:{VISER_PORT}/"
            viewer = page.context.new_page()
            viewer.shot_dir = page.shot_dir
            viewer.goto(href)
            try:
                # while a run is in flight: its status (run, RMSE) and the abort button, together
                viewer.wait_for_function(
                    "() => /run \\d+ on/.test(document.body.innerText)"
                    " && document.body.innerText.includes('RMSE front')"
                    " && [...document.querySelectorAll('button')].some("
                    "b => b.innerText.includes('Abort run') && b.offsetParent !== null)",
                    timeout=120_000,
                )
            finally:
                shot(viewer, "16-live-view-running", full_page=False)
            page.wait_for_selector(".state-completed", timeout=120_000)
            viewer.wait_for_selector("text=the last one has ended", timeout=30_000)
            assert not viewer.locator("text=Abort run (fade out)").first.is_visible()
            shot(viewer, "17-live-view-idle", full_page=False)
            # replay the stored run in the same view (no abort: nothing runs on the rig)
            run_id = page.url.rsplit("/", 1)[1]
            viewer.locator("input.mantine-NumberInput-input").first.fill(run_id)  # viser's number input
            viewer.locator("button", has_text="Replay stored run").click()
            viewer.wait_for_selector(f"text=replay of run {run_id}", timeout=60_000)
            assert not viewer.locator("text=Abort run (fade out)").first.is_visible()
            shot(viewer, "18-live-view-replay", full_page=False)
    finally:
        live.kill()
