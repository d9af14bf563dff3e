"""Run and campaign reports against analytic oracles; CSV and RPC III downloads round-trip."""

from __future__ import annotations

import dataclasses
import io
import math

import numpy as np
import pytest

from server.recordings.readers.rpc3_reader import read_rpc3
from tests.server.runs.lab import Lab, make_recording, make_reference

AMP_M = 1e-3  # error amplitude of make_recording: e = AMP cos(2 pi 2 t)


def _finish_one(lab: Lab, rig_id: int, recording, safety_events=None, status="completed") -> int:
    run = lab.run(rig_id, make_reference())
    claim = lab.claim(lab.register())
    lab.start(run["id"], claim["lease_token"])
    r = lab.upload(run["id"], claim["lease_token"], status, recording=recording, safety_events=safety_events)
    assert r.status_code == 200, r.text
    return run["id"]


def test_run_report_matches_analytic_values(client) -> None:
    lab = Lab(client)
    rig = lab.rig()
    rec = make_recording(n=5000, theta=1.2)  # 10 whole periods of 2 Hz at 1 kHz
    events = [
        {"code": 2, "name": "following_error", "actuator": 1, "t_s": 4.2, "value": 0.031, "message": "x"}
    ]
    run_id = _finish_one(lab, rig["id"], rec, safety_events=events)
    report = client.get(f"/api/runs/{run_id}/report").json()
    assert report["n_samples"] == 5000 and report["rate_hz"] == pytest.approx(1000.0)
    front, rear = report["actuators"]["front"], report["actuators"]["rear"]
    for act in (front, rear):
        assert act["rmse_m"] == pytest.approx(AMP_M / math.sqrt(2), rel=1e-9)
        assert act["max_error_m"] == pytest.approx(AMP_M, rel=1e-9)
        assert act["std_error_m"] == pytest.approx(AMP_M / math.sqrt(2), rel=1e-9)
        assert sum(act["error_histogram"]["counts"]) == 5000
    assert front["u_rms_v"] == pytest.approx(0.5 / math.sqrt(2), rel=1e-9)
    assert rear["u_rms_v"] == pytest.approx(0.25 / math.sqrt(2), rel=1e-9)
    # reference RMS about its mean: 10 mm / sqrt 2 front, 8 mm / sqrt 2 rear
    assert front["relative_rmse"] == pytest.approx(AMP_M / 0.01, rel=1e-9)
    assert rear["relative_rmse"] == pytest.approx(AMP_M / 0.008, rel=1e-9)

    # x = ref - AMP cos: amplitude sqrt(1 + (AMP/A)^2), lag atan(AMP/A) at 2 Hz (A = 10 mm front)
    fr = front["frequency_response"]
    k = int(np.argmin(np.abs(np.array(fr["frequency_hz"]) - 2.0)))
    assert fr["frequency_hz"][k] == pytest.approx(2.0)
    assert fr["amplitude_ratio"][k] == pytest.approx(math.hypot(1, 0.1), rel=1e-3)
    assert fr["phase_deg"][k] == pytest.approx(-math.degrees(math.atan(0.1)), abs=0.05)
    spectra = front["spectra"]
    assert spectra["frequency_hz"][int(np.argmax(spectra["reference_psd_m2_hz"]))] == pytest.approx(2.0)
    assert max(spectra["frequency_hz"]) <= 50.0

    est = report["parameter_estimates"]
    assert est["names"] == ["f1", "f2", "f3"]
    assert len(est["t_s"]) <= 1000 and est["t_s"][-1] == pytest.approx(rec.t_s[-1])
    assert est["estimates"]["front"]["f3"][-1] == pytest.approx(1.2)
    tail = np.linspace(1.0, 1.2, 5000)[-500:]
    assert est["final"]["rear"]["f3"] == pytest.approx(tail.mean(), rel=1e-12)
    assert est["true"]["front"] == {"f1": 1.0, "f2": 1.0, "f3": 1.0}
    assert report["safety_events"][0]["name"] == "following_error"
    assert report["traceability"]["reference_id"] == report["run"]["reference_id"]
    assert report["run"]["state"] == "completed"


def test_report_of_a_run_that_ended_in_nan_feedback(client) -> None:
    lab = Lab(client)
    rig = lab.rig()
    rec = make_recording(n=3000)
    x = rec.x_m.copy()
    x[2000:, 0] = np.nan
    bad = type(rec)(**{**{f: getattr(rec, f) for f in rec.__dataclass_fields__}, "x_m": x})
    run_id = _finish_one(lab, rig["id"], bad, status="failed")
    report = client.get(f"/api/runs/{run_id}/report").json()
    assert report["n_valid_samples"] == 2000
    assert report["actuators"]["front"]["rmse_m"] == pytest.approx(AMP_M / math.sqrt(2), rel=1e-9)
    assert "first 2000 of 3000" in report["notes"][0]


def test_report_before_upload_is_404(client) -> None:
    lab = Lab(client)
    run = lab.run(lab.rig()["id"], make_reference())
    r = client.get(f"/api/runs/{run['id']}/report")
    assert r.status_code == 404 and "no result" in r.json()["detail"]
    assert client.get(f"/api/runs/{run['id']}/channels").status_code == 404


def test_csv_and_rpc3_downloads_round_trip(client) -> None:
    lab = Lab(client)
    rec = make_recording(n=1500)
    run_id = _finish_one(lab, lab.rig()["id"], rec)
    r = client.get(f"/api/runs/{run_id}/channels", params={"format": "csv"})
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    header = r.text.splitlines()[0].split(",")
    table = np.loadtxt(io.StringIO(r.text), delimiter=",", skiprows=1)
    assert header[:3] == ["t [s]", "ref_x_front [m]", "ref_x_rear [m]"]
    col = {name: table[:, i] for i, name in enumerate(header)}
    np.testing.assert_allclose(col["t [s]"], rec.t_s, atol=1e-9)
    np.testing.assert_allclose(col["x_rear [m]"], rec.x_m[:, 1], rtol=1e-8)
    np.testing.assert_allclose(col["p_a_front [Pa]"], rec.p_a_pa[:, 0], rtol=1e-8)
    np.testing.assert_allclose(col["e_front [m]"], rec.ref_x_m[:, 0] - rec.x_m[:, 0], rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(col["theta_f3_rear [1]"], rec.theta[:, 1, 2], rtol=1e-8)

    r = client.get(f"/api/runs/{run_id}/channels", params={"format": "rpc3"})
    assert r.status_code == 200
    channels, _meta = read_rpc3(io.BytesIO(r.content))
    by_name = {c.name: c for c in channels}
    assert by_name["u_front"].sample_rate_hz == pytest.approx(1000.0)
    np.testing.assert_allclose(by_name["u_front"].samples, rec.u_v[:, 0], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(by_name["x_front"].samples, rec.x_m[:, 0], rtol=1e-6)
    assert client.get(f"/api/runs/{run_id}/channels", params={"format": "mat"}).status_code == 422


def test_campaign_report_drift_and_totals(client) -> None:
    lab = Lab(client)
    rig = lab.rig()
    worker = lab.register()
    r = client.post(
        "/api/campaigns",
        json={
            "name": "wear",
            "rig_id": rig["id"],
            "blocks": [{"reference_id": make_reference(), "repetitions": 5}],
        },
    )
    camp = r.json()
    n = 2000
    for k in range(5):  # error grows 0.1 mm per run, f3 estimate by 0.02 per run: a wearing rig
        assert lab.execute_next(
            worker, recording=make_recording(n=n, error_amp_m=AMP_M + 1e-4 * k, theta=1 + 0.02 * k)
        )
    report = client.get(f"/api/campaigns/{camp['id']}/report").json()
    assert report["campaign"]["state"] == "completed"
    assert [r["repetition"] for r in report["runs"]] == [1, 2, 3, 4, 5]
    assert report["totals"]["runs"] == 5 and report["totals"]["by_state"] == {"completed": 5}
    assert report["totals"]["recorded_s"] == pytest.approx(5 * (n - 1) / 1000.0)
    assert report["totals"]["rig_hours"] == pytest.approx(report["totals"]["run_time_s"] / 3600.0)
    rmse = report["drift"]["tracking"]["front"]["rmse_m"]
    assert rmse["n_runs"] == 5
    assert rmse["slope_per_100_runs"] == pytest.approx(100 * 1e-4 / math.sqrt(2), rel=1e-6)
    assert rmse["first"] == pytest.approx(AMP_M / math.sqrt(2), rel=1e-9)
    tail_mean = np.linspace(0.0, 1.0, n)[-200:].mean()  # final f3 = 1 + 0.02 k * tail_mean
    f3 = report["drift"]["estimates"]["rear"]["f3"]
    assert f3["slope_per_100_runs"] == pytest.approx(100 * 0.02 * tail_mean, rel=1e-9)
    assert report["drift"]["estimates"]["front"]["f1"]["slope_per_100_runs"] == pytest.approx(
        100 * 0.02, rel=1e-9
    )
    block = report["blocks"][0]
    assert block["completed"] == 5 and len(block["runs"]) == 5
    assert block["runs"][2]["table3"]["rear"]["max_error_m"] == pytest.approx(AMP_M + 2e-4, rel=1e-9)


def test_response_channels_reach_the_report_and_the_downloads(client) -> None:
    lab = Lab(client)
    base = make_recording(n=2000)
    t = base.t_s
    acc = np.column_stack(
        [3.0 * np.sin(2 * np.pi * 5 * t), np.full(t.size, -0.5)]
    )  # rms 3/sqrt(2); mean -0.5
    rec = dataclasses.replace(
        base,
        response=acc,
        response_names=("wheel_pan_front_acc", "bike_pitch_rate"),
        response_units=("m/s^2", "rad/s"),
    )
    run_id = _finish_one(lab, lab.rig()["id"], rec)
    response = client.get(f"/api/runs/{run_id}/report").json()["response"]
    front = response["wheel_pan_front_acc"]
    assert front["unit"] == "m/s^2" and front["n"] == 2000
    assert front["rms"] == pytest.approx(3.0 / math.sqrt(2.0), rel=1e-3)  # 10 whole periods of 5 Hz
    assert front["peak_abs"] == pytest.approx(3.0, rel=1e-3)
    assert (
        response["bike_pitch_rate"]["mean"] == pytest.approx(-0.5)
        and response["bike_pitch_rate"]["unit"] == "rad/s"
    )
    r = client.get(f"/api/runs/{run_id}/channels", params={"format": "csv"})
    header = r.text.splitlines()[0].split(",")
    table = np.loadtxt(io.StringIO(r.text), delimiter=",", skiprows=1)
    col = {name: table[:, i] for i, name in enumerate(header)}
    np.testing.assert_allclose(col["wheel_pan_front_acc [m/s^2]"], acc[:, 0], rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(col["bike_pitch_rate [rad/s]"], acc[:, 1], rtol=1e-8)
