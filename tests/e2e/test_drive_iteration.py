"""A drive iteration through the API with a real `roadlab serve` and a real `roadlab worker` on the
simulated rig (the bike's axle accelerations): short target, short identification, two updates.
Every drive is a run the worker claims, plays under its safety supervisor and reports; the step
between runs is the server's job. The error must fall from the first drive to the last, and the
final drive must be a reference a run can play."""

from __future__ import annotations

import io

import numpy as np
import pytest

from tests.e2e.conftest import Lab
from tests.e2e.harness import wait_for

pytestmark = pytest.mark.slow

RATE_HZ = 500.0
DURATION_S = 11.0


def _target_csv() -> bytes:
    """Axle accelerations a road could give: a few components 2-12 Hz, front and rear different [m/s^2]."""
    t = np.arange(int(DURATION_S * RATE_HZ)) / RATE_HZ
    front = (
        1.5 * np.sin(2 * np.pi * 2.3 * t)
        + 0.8 * np.sin(2 * np.pi * 5.1 * t + 1.0)
        + 0.5 * np.sin(2 * np.pi * 11.7 * t)
    )
    rear = (
        1.2 * np.sin(2 * np.pi * 2.3 * t + 0.6)
        + 0.9 * np.sin(2 * np.pi * 7.3 * t)
        + 0.4 * np.sin(2 * np.pi * 9.6 * t + 2.0)
    )
    buf = io.StringIO()
    buf.write("t [s],acc_front [m/s^2],acc_rear [m/s^2]\n")
    for row in zip(t, front, rear, strict=True):
        buf.write(",".join(f"{v:.9g}" for v in row) + "\n")
    return buf.getvalue().encode()


def test_an_iteration_through_the_api_with_a_real_worker(lab: Lab) -> None:
    rig = lab.rig()
    resp = lab.api.http.post(
        "/api/recordings",
        files={"file": ("axles.csv", _target_csv(), "text/csv")},
        data={"name": "axle target"},
    )
    recording = lab.api._check(resp)
    lab.worker(rig)
    it = lab.api.post(
        "/api/iterations",
        {
            "recording_id": recording["id"],
            "rig_id": rig["id"],
            "channels": {"axle_front_acc": "acc_front", "axle_rear_acc": "acc_rear"},
            "controller": {"kind": "pid"},
            "settings": {"identification_s": 10, "max_iterations": 2, "damage_tolerance": None},
        },
    )
    done = wait_for(
        lambda: (
            (x := lab.api.get(f"/api/iterations/{it['id']}"))["state"]
            not in ("queued", "identifying", "iterating")
            and x
        ),
        400,
        "the drive iteration to end",
        interval_s=0.5,
    )
    assert done["state"] in ("completed", "stopped"), (done["state"], done["stop_reason"])
    kinds = [s["kind"] for s in done["steps"]]
    assert kinds[:2] == ["probe", "identification"] and 2 <= kinds.count("drive") <= 3
    runs = [lab.api.run(s["run_id"]) for s in done["steps"]]
    assert all(r["state"] == "completed" and r["controller"]["kind"] == "pid" for r in runs)
    errors = done["convergence"]["worst_rms_error"]
    assert errors[-1] < 0.6 * errors[0], errors
    assert done["final_reference_id"] is not None
    frf = lab.api.get(f"/api/iterations/{it['id']}/frf")
    assert len(frf["magnitude"]) == 2 and len(frf["magnitude"][0]) == 2 and frf["frequency_hz"][0] > 0
    run = lab.run(rig["id"], done["final_reference_id"], controller={"kind": "pid"})
    assert (
        lab.api.wait_run(run["id"], {"completed", "failed", "aborted", "interrupted"}, 120)["state"]
        == "completed"
    )
