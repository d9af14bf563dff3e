"""Fatigue API on both backends: recording, reference and run damage (stored), planning, campaign progress."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import rainflow

from roadlab_core.fatigue import channel_damage
from tests.server.fits.recording_helpers import create_fit, recording_csv, upload_recording
from tests.server.runs.lab import MID_M, Lab, make_recording


def _reference(client, **shaping):
    rec = upload_recording(client, speed_m_s=11.45)
    fit = create_fit(client, rec, start_s=2.0, end_s=14.0)
    r = client.post("/api/references", json={"front_fit_id": fit["id"], **shaping})
    assert r.status_code == 201, r.text
    return rec, r.json()


def test_recording_damage_of_every_channel_against_the_rainflow_library(client):
    rec = upload_recording(client)
    r = client.get(f"/api/recordings/{rec}/damage", params={"k": [3, 5]})
    assert r.status_code == 200, r.text
    out = r.json()
    assert [c["name"] for c in out["channels"]] == ["az_front", "az_rear", "force"]
    assert out["settings"]["method"] == "astm" and out["settings"]["k"] == [3.0, 5.0]
    # independent: the library's exact count of the CSV's own column (stored as float32)
    import csv
    import io

    rows = list(csv.reader(io.StringIO(recording_csv().decode())))[1:]
    front = np.array([float(r_[1]) for r_ in rows], dtype=np.float32).astype(float)
    cyc = [(rr, n) for rr, _m, n, _a, _b in rainflow.extract_cycles(front.tolist())]
    for k in (3, 5):
        exact = sum(n * rr**k for rr, n in cyc)
        assert out["channels"][0]["pseudo_damage"][f"{k}"] == pytest.approx(exact, rel=0.01)
    m = out["channels"][0]["range_mean_matrix"]
    assert np.sum(m["counts"]) == pytest.approx(out["channels"][0]["cycles"])
    assert out["stored"] is False
    # POST stores it; GET then serves the stored result; other settings are computed anew
    stored = client.post(f"/api/recordings/{rec}/damage", json={"k": [3, 5]}).json()
    assert stored["stored"] is True and stored["channels"] == out["channels"]
    assert client.get(f"/api/recordings/{rec}/damage", params={"k": [3, 5]}).json()["stored"] is True
    four = client.get(
        f"/api/recordings/{rec}/damage", params={"method": "four-point", "residue": "none"}
    ).json()
    assert (
        four["settings"]["method"] == "four-point"
        and four["channels"][0]["cycles"] < out["channels"][0]["cycles"]
    )
    assert client.get(f"/api/recordings/{rec}/damage", params={"method": "three"}).status_code == 422
    assert client.get("/api/recordings/999999/damage").status_code == 404


def test_recording_can_still_be_deleted_after_its_damage_was_stored(client):
    rec = upload_recording(client, seed=3)
    assert client.post(f"/api/recordings/{rec}/damage").status_code == 200
    assert client.delete(f"/api/recordings/{rec}").status_code == 204


def test_reference_damage_and_damage_kept_of_a_scaled_reference(client):
    _rec, ref = _reference(client, scale=0.5)
    out = client.get(f"/api/references/{ref['id']}/damage").json()
    kept = out["kept_of_source"]
    assert kept["scale"] == pytest.approx(0.5) and kept["requested_scale"] == pytest.approx(0.5)
    assert kept["damage_kept"] == {"3": pytest.approx(1.0), "5": pytest.approx(1.0), "8": pytest.approx(1.0)}
    front = out["actuators"]["front"]
    assert set(front) == {"displacement_m", "acceleration_m_s2"}
    assert np.sum(front["displacement_m"]["range_mean_matrix"]["counts"]) == pytest.approx(
        front["displacement_m"]["cycles"]
    )
    samples = client.get(f"/api/references/{ref['id']}/samples", params={"rate": 1000}).json()
    x = np.array(samples["x_m"])[:, 0] - MID_M
    assert front["displacement_m"]["pseudo_damage"]["5"] == pytest.approx(
        channel_damage(x).pseudo_damage["5"], rel=1e-9
    )


def test_run_damage_measured_against_commanded(client):
    _rec, ref = _reference(client)
    lab = Lab(client)
    rig = lab.rig()
    run = lab.run(rig["id"], ref["id"])
    lab.execute_next(lab.register())
    out = client.get(f"/api/runs/{run['id']}/damage").json()
    rec = make_recording()
    x = rec.x_m[:, 0] - rec.x_m[:, 0].mean()
    a = out["actuators"]["front"]
    assert a["measured_x_m"]["pseudo_damage"]["5"] == pytest.approx(
        channel_damage(x).pseudo_damage["5"], rel=1e-9
    )
    assert a["measured_over_commanded"]["5"] == pytest.approx(
        a["measured_x_m"]["pseudo_damage"]["5"] / a["commanded_x_m"]["pseudo_damage"]["5"]
    )


def test_plan_and_campaign_progress_against_a_target(client):
    _rec, ref = _reference(client)
    plan = client.post("/api/campaigns/plan", json={"reference_id": ref["id"], "distance_km": 10.0}).json()
    # the reference is not scaled: one block does the road's damage over 11.45 m/s x its duration
    road_km = 11.45 * ref["duration_s"] / 1000
    assert plan["road_distance_km"] == pytest.approx(road_km)
    assert plan["repetitions"] == pytest.approx(np.ceil(10.0 / road_km), abs=1)
    assert plan["governing_channel"] in ("front", "rear") and plan["rig_time_s"] > 0
    assert {r["amplitude_factor"] for r in plan["amplitude_tradeoff"]} >= {0.8, 1.0}
    lab = Lab(client)
    rig = lab.rig()
    c = client.post(
        "/api/campaigns",
        json={"name": "d", "rig_id": rig["id"], "blocks": [{"reference_id": ref["id"], "repetitions": 3}]},
    )
    assert c.status_code == 201, c.text
    cid = c.json()["id"]
    assert client.get(f"/api/campaigns/{cid}/damage").status_code == 404  # no target yet
    assert client.put(f"/api/campaigns/{cid}/damage-target", json={"distance_km": 10.0}).status_code == 200
    worker = lab.register()
    lab.execute_next(worker)
    lab.execute_next(worker)
    out = client.get(f"/api/campaigns/{cid}/damage").json()
    block = out["blocks"][0]
    assert block["progress"]["repetitions_done"] == 2
    # the test worker uploads a 2 Hz, 10 mm sine, far less than the reference: behind plan
    assert out["behind_plan"] is True and block["progress"]["behind_channels"]
    runs = [
        r
        for r in client.get("/api/runs", params={"campaign_id": cid}).json()["items"]
        if r["state"] == "completed"
    ]
    total = sum(
        client.get(f"/api/runs/{r['id']}/damage", params={"k": [5]}).json()["actuators"]["front"][
            "measured_x_m"
        ]["pseudo_damage"]["5"]
        for r in runs
    )
    assert out["accumulated"]["front"] == pytest.approx(total)


def test_run_damage_counts_the_recorded_response_channels(client):
    _rec, ref = _reference(client)
    lab = Lab(client)
    rig = lab.rig()
    run = lab.run(rig["id"], ref["id"])
    base = make_recording()  # 2 s at 1 kHz
    acc = 3.0 * np.sin(2 * np.pi * 5.0 * base.t_s)  # 10 whole periods: 10 cycles of range 6 m/s^2
    rec = dataclasses.replace(
        base, response=acc[:, None], response_names=("wheel_pan_front_acc",), response_units=("m/s^2",)
    )
    lab.execute_next(lab.register(), recording=rec)
    out = client.get(f"/api/runs/{run['id']}/damage", params={"k": [3, 5]}).json()
    front = out["response"]["wheel_pan_front_acc"]
    assert front["unit"] == "m/s^2"
    # the counting library on the same samples, and the closed form of a sine: n (2 A)^k
    assert front["pseudo_damage"]["5"] == pytest.approx(channel_damage(acc).pseudo_damage["5"], rel=1e-9)
    # (within 5 %: ranges are counted on the default class grid, half cycles of the residue)
    assert front["pseudo_damage"]["3"] == pytest.approx(10 * 6.0**3, rel=0.05)
