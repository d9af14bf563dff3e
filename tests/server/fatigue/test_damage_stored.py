"""Damage stored with the record when it is created (k = 3, 5, 8), served by /damage, the run report and
the campaign report; a record without it (created before migration 0009) gets it on its first read."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from roadlab_core.cli import main
from roadlab_core.fatigue import channel_damage
from server.db import new_session
from server.recordings.models import Recording
from server.references.models import RigReference
from server.runs.models import RunResult
from tests.server.fatigue.test_damage_api import _reference
from tests.server.runs.lab import Lab, make_recording

KS = ("3", "5", "8")
RATE_HZ = 200.0


def _sine_csv(amplitude: float, seed: int) -> bytes:
    """s: a sine of `amplitude` at 2 Hz over 10 s (20 periods); n: noise. Values exact in float32, so the
    stored recording holds what the file holds."""
    t = np.arange(int(10 * RATE_HZ)) / RATE_HZ
    s = np.float32(amplitude * np.sin(2 * np.pi * 2.0 * t)).astype(float)
    n = np.random.default_rng(seed).normal(0, 1.0, t.size).astype(np.float32).astype(float)
    rows = "".join(f"{a!r},{b!r},{c!r}\n" for a, b, c in zip(t.tolist(), s.tolist(), n.tolist(), strict=True))
    return ("t [s],s [m],n [m/s^2]\n" + rows).encode()


def _column(model: type, key: int) -> dict | None:
    with new_session() as session:
        row = session.get(model, key)
        assert row is not None
        return row.damage


def _cli(capsys: pytest.CaptureFixture[str], path: Path, channel: str) -> dict:
    assert main(["damage", str(path), "--channel", channel, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("asynchronous", [False, True], ids=["parsed-in-child", "job"])
def test_recording_damage_is_stored_at_upload_and_equals_the_cli(
    client, tmp_path: Path, capsys: pytest.CaptureFixture[str], asynchronous: bool
) -> None:
    data = _sine_csv(0.5, seed=int(asynchronous))
    params = {"async": "true"} if asynchronous else {}
    r = client.post("/api/recordings", params=params, files={"file": ("sine.csv", data, "text/csv")})
    if r.status_code == 202:  # the job path: wait for its record
        from tests.server.fits.recording_helpers import created

        rec_id = created(client, r)["id"]
    else:
        assert r.status_code == 201, r.text
        rec_id = r.json()["id"]
    stored = _column(Recording, rec_id)
    assert stored is not None, "counted when the recording was created, before any read"
    assert [c["name"] for c in stored["channels"]] == ["s", "n"]
    out = client.get(f"/api/recordings/{rec_id}/damage").json()
    assert out["stored"] is True and out["recording_id"] == rec_id
    assert out["settings"]["k"] == [3.0, 5.0, 8.0] and out["settings"]["method"] == "astm"
    path = tmp_path / "sine.csv"
    path.write_bytes(data)
    for i, name in enumerate(("s", "n")):
        cli = _cli(capsys, path, name)
        assert out["channels"][i]["cycles"] == cli["cycles"]
        for k in KS:
            assert out["channels"][i]["pseudo_damage"][k] == pytest.approx(cli["pseudo_damage"][k], rel=1e-12)
    # the sine's closed form: 20 cycles of range 2 A = 1 m (the residue's two half ranges of A aside)
    for k in KS:
        assert out["channels"][0]["pseudo_damage"][k] == pytest.approx(
            19.5 + 2 * 0.5 * 0.5 ** int(k), rel=0.02
        )


def test_a_unit_change_counts_the_recording_again(client) -> None:
    r = client.post("/api/recordings", files={"file": ("u.csv", _sine_csv(0.5, seed=7), "text/csv")})
    rec_id = r.json()["id"]
    before = client.get(f"/api/recordings/{rec_id}/damage").json()["channels"][0]["pseudo_damage"]["3"]
    assert client.patch(f"/api/recordings/{rec_id}/channels/s", json={"unit": "mm"}).status_code == 200
    assert _column(Recording, rec_id) is None
    after = client.get(f"/api/recordings/{rec_id}/damage").json()
    assert after["channels"][0]["unit"] == "m"
    assert after["channels"][0]["pseudo_damage"]["3"] == pytest.approx(before * 1e-9, rel=1e-4)  # (1e-3)^3
    assert _column(Recording, rec_id) is not None  # kept on that first read


def test_reference_damage_is_stored_by_its_job_and_equals_a_recount(client) -> None:
    _rec, ref = _reference(client)
    stored = _column(RigReference, ref["id"])
    assert stored is not None and set(stored["actuators"]) == {"front", "rear"}
    out = client.get(f"/api/references/{ref['id']}/damage").json()
    assert out["stored"] is True
    # other matrix bins: counted afresh from the rebuilt reference, the same damage
    again = client.get(f"/api/references/{ref['id']}/damage", params={"matrix_bins": 8}).json()
    assert again["stored"] is False
    for act in ("front", "rear"):
        for q in ("displacement_m", "acceleration_m_s2"):
            for k in KS:
                assert out["actuators"][act][q]["pseudo_damage"][k] == pytest.approx(
                    again["actuators"][act][q]["pseudo_damage"][k], rel=1e-9
                )


def _run_with_response(client, ref_id: int) -> tuple[int, np.ndarray]:
    lab = Lab(client)
    run = lab.run(lab.rig()["id"], ref_id)
    base = make_recording()  # 2 s at 1 kHz
    acc = 3.0 * np.sin(2 * np.pi * 5.0 * base.t_s)  # 10 periods: 10 cycles of range 6 m/s^2
    rec = dataclasses.replace(base, response=acc[:, None], response_names=("axle_front_acc",),
                              response_units=("m/s^2",))  # fmt: skip
    lab.execute_next(lab.register(), recording=rec)
    return run["id"], acc


def test_run_report_holds_the_damage_of_the_measured_motion_and_the_response(client) -> None:
    _rec, ref = _reference(client)
    run_id, acc = _run_with_response(client, ref["id"])
    assert _column(RunResult, run_id) is not None, "counted when the result was accepted"
    report = client.get(f"/api/runs/{run_id}/report").json()
    d = report["damage"]
    assert d["stored"] is True and d["run_id"] == run_id and d["settings"]["k"] == [3.0, 5.0, 8.0]
    x = make_recording().x_m[:, 0]
    front = d["actuators"]["front"]
    assert front["measured_x_m"]["pseudo_damage"]["5"] == pytest.approx(
        channel_damage(x - x.mean()).pseudo_damage["5"], rel=1e-9
    )
    assert front["measured_over_commanded"]["3"] == pytest.approx(
        front["measured_x_m"]["pseudo_damage"]["3"] / front["commanded_x_m"]["pseudo_damage"]["3"]
    )
    axle = d["response"]["axle_front_acc"]
    assert axle["unit"] == "m/s^2"
    assert axle["pseudo_damage"]["3"] == pytest.approx(10 * 6.0**3, rel=0.05)  # n (2 A)^k
    assert client.get(f"/api/runs/{run_id}/damage").json()["actuators"] == d["actuators"]


def test_records_without_damage_get_it_on_their_first_read(client) -> None:
    """As after migration 0009: the column is empty; the first read counts and keeps it."""
    rec_id, ref = _reference(client)
    run_id, _ = _run_with_response(client, ref["id"])
    with new_session() as session:
        for model, key in ((Recording, rec_id), (RigReference, ref["id"]), (RunResult, run_id)):
            session.get(model, key).damage = None
        session.commit()
    report = client.get(f"/api/runs/{run_id}/report").json()
    assert report["damage"]["stored"] is True and "axle_front_acc" in report["damage"]["response"]
    assert _column(RunResult, run_id) is not None
    assert client.get(f"/api/references/{ref['id']}/damage").json()["stored"] is True
    assert _column(RigReference, ref["id"]) is not None
    assert client.get(f"/api/recordings/{rec_id}/damage").json()["stored"] is True
    assert _column(Recording, rec_id) is not None


def test_campaign_report_accumulates_damage_per_block_against_the_plan(client) -> None:
    _rec, ref = _reference(client)
    lab = Lab(client)
    rig = lab.rig()
    c = client.post("/api/campaigns", json={"name": "d", "rig_id": rig["id"],
                                            "blocks": [{"reference_id": ref["id"], "repetitions": 3}]})  # fmt: skip
    assert c.status_code == 201, c.text
    cid = c.json()["id"]
    empty = client.get(f"/api/campaigns/{cid}/report").json()["damage"]
    assert empty["behind_plan"] is False and empty["blocks"][0]["completed_runs_counted"] == 0
    worker = lab.register()
    lab.execute_next(worker)
    lab.execute_next(worker)
    d = client.get(f"/api/campaigns/{cid}/report").json()["damage"]
    assert d["target"] is None and d["k"] == list(KS) and d["behind_threshold"] == 0.9
    block = d["blocks"][0]
    front = block["channels"]["front"]
    runs = [r for r in client.get("/api/runs", params={"campaign_id": cid}).json()["items"]
            if r["state"] == "completed"]  # fmt: skip
    assert len(runs) == 2 == block["completed_runs_counted"]
    per_rep = client.get(f"/api/references/{ref['id']}/damage").json()["actuators"]["front"]["displacement_m"]
    for k in KS:
        measured = [client.get(f"/api/runs/{r['id']}/report").json()["damage"]["actuators"]["front"]
                    ["measured_x_m"]["pseudo_damage"][k] for r in runs]  # fmt: skip
        assert front["accumulated"][k] == pytest.approx(sum(measured), rel=1e-12)
        assert front["planned_so_far"][k] == pytest.approx(2 * per_rep["pseudo_damage"][k], rel=1e-12)
        assert front["target"][k] == pytest.approx(3 * per_rep["pseudo_damage"][k], rel=1e-12)
        assert front["ratio_to_plan"][k] == pytest.approx(sum(measured) / (2 * per_rep["pseudo_damage"][k]))
    # behind plan: an actuator whose measured damage falls below 90 % of the plan's at k = 5 (the test
    # worker uploads the same 10 mm sine, whatever the reference asks: one actuator over, one under)
    ratios = {a: block["channels"][a]["ratio_to_plan"]["5"] for a in ("front", "rear")}
    behind = sorted(a for a, r in ratios.items() if r < 0.9)
    assert behind, ratios
    assert block["behind_channels"] == behind and d["behind_plan"] is True
    assert all(block["channels"][a]["behind_plan"] is (a in behind) for a in ratios)
    # over-testing: the other actuator's ratio well above the plan (default threshold 1.5)
    over = sorted(a for a, r in ratios.items() if r > 1.5)
    assert block["over_channels"] == over and d["over_testing"] is bool(over) and d["over_threshold"] == 1.5
    # the accumulated rainflow matrix: every measured cycle of both runs, on one grid
    acc = d["channels"]["front"]["accumulated_range_mean_matrix"]
    run_cycles = sum(
        np.sum(client.get(f"/api/runs/{r['id']}/damage").json()["actuators"]["front"]["measured_x_m"]
               ["range_mean_matrix"]["counts"]) for r in runs
    )  # fmt: skip
    assert np.sum(acc["counts"]) == pytest.approx(run_cycles, rel=1e-12) and len(acc["counts"]) == 16
    assert d["channels"]["front"]["accumulated"]["5"] == pytest.approx(front["accumulated"]["5"])
    # a km target: the plan's target per block (as POST /campaigns/plan computes it); a threshold below
    # the ratio: not behind
    put = client.put(f"/api/campaigns/{cid}/damage-target",
                     json={"distance_km": 10.0, "k": 5, "behind_threshold": 1e-9})  # fmt: skip
    assert put.status_code == 200, put.text
    plan = client.post("/api/campaigns/plan", json={"reference_id": ref["id"], "distance_km": 10.0}).json()
    d = client.get(f"/api/campaigns/{cid}/report").json()["damage"]
    front = d["blocks"][0]["channels"]["front"]
    assert front["target"]["5"] == pytest.approx(plan["target"]["front"], rel=1e-6)
    assert d["behind_plan"] is False and d["target"]["distance_km"] == 10.0
    bad = client.put(f"/api/campaigns/{cid}/damage-target", json={"distance_km": 10.0, "over_threshold": 0.5})
    assert bad.status_code == 422 and "over_threshold" in bad.text
    assert d["channels"]["front"]["fraction_of_target"]["5"] == pytest.approx(
        front["accumulated"]["5"] / plan["target"]["front"], rel=1e-6
    )


def test_a_resampled_copy_is_stored_with_its_damage(client) -> None:
    """The resample job counts the copy (its own samples) and stores it with the new recording."""
    src = client.post("/api/recordings", files={"file": ("r.csv", _sine_csv(0.5, seed=11), "text/csv")})
    r = client.post(f"/api/recordings/{src.json()['id']}/resample", json={"rate_hz": 100.0})
    assert r.status_code == 201, r.text
    copy = r.json()["id"]
    stored = _column(Recording, copy)
    assert stored is not None
    out = client.get(f"/api/recordings/{copy}/damage").json()
    again = client.get(f"/api/recordings/{copy}/damage", params={"matrix_bins": 8}).json()  # a recount
    assert out["stored"] is True and again["stored"] is False
    for c, d in zip(out["channels"], again["channels"], strict=True):
        assert c["pseudo_damage"] == pytest.approx(d["pseudo_damage"], rel=1e-12)
    # the sine survives halving its rate: 19.5 cycles of 1 m, to the class grid
    assert out["channels"][0]["pseudo_damage"]["3"] == pytest.approx(19.5 + 0.125, rel=0.03)
