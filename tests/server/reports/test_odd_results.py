"""Results with non-finite samples or no samples at all: what is accepted (failed / aborted runs keep their
evidence), what is refused (a `completed` claim the recording contradicts), and that reports and the CSV
and RPC III downloads of everything accepted answer with a 4xx reason or strict JSON, never a 5xx."""

from __future__ import annotations

import io
import json
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from roadlab_core.wire.run_recording import RunRecording
from tests.server.runs.lab import Lab, make_recording, make_reference

N = 1200


def _strict_json(text: str) -> Any:
    """Parse refusing NaN/Infinity tokens, which are not JSON."""

    def refuse(token: str) -> None:
        raise AssertionError(f"non-JSON token {token} in the response")

    return json.loads(text, parse_constant=refuse)


def _with(rec: RunRecording, **arrays: np.ndarray) -> RunRecording:
    return replace(rec, **arrays)


def _spoiled(channel: str, rows: slice, actuator: int, value: float) -> RunRecording:
    rec = make_recording(n=N)
    arr = getattr(rec, channel).copy()
    arr[rows, actuator] = value
    return _with(rec, **{channel: arr})


class Bench(Lab):
    """A Lab with one sim rig and one registered worker."""

    def __init__(self, client: Any) -> None:
        super().__init__(client)
        self.rig_id = self.rig()["id"]
        self.worker_id = self.register()


def _leased(lab: Bench, *, start: bool = True) -> tuple[int, str]:
    run = lab.run(lab.rig_id, make_reference())
    claim = lab.claim(lab.worker_id)
    assert claim is not None and claim["run"]["id"] == run["id"]
    if start:
        assert lab.start(run["id"], claim["lease_token"]).status_code == 200
    return run["id"], claim["lease_token"]


@pytest.fixture
def lab(client) -> Bench:
    return Bench(client)


def _csv_table(text: str) -> tuple[list[str], np.ndarray]:
    lines = text.splitlines()
    header = lines[0].split(",")
    body = np.loadtxt(io.StringIO("\n".join(lines[1:])), delimiter=",", ndmin=2) if len(lines) > 1 else None
    return header, np.zeros((0, len(header))) if body is None else body


# name -> (recording, status, expected valid-sample prefix, first exported channel holding a bad sample)
ACCEPTED = {
    "+inf positions after tick 700": (_spoiled("x_m", slice(700, None), 0, np.inf), "failed", 700, "x_front"),
    "NaN command from tick 300": (_spoiled("u_v", slice(300, None), 1, np.nan), "failed", 300, "u_rear"),
    "-inf position at the first tick": (_spoiled("x_m", slice(0, 1), 1, -np.inf), "aborted", 0, "x_rear"),
    "NaN pressures only": (_spoiled("p_a_pa", slice(10, None), 0, np.nan), "failed", N, "p_a_front"),
}


@pytest.mark.parametrize("name", sorted(ACCEPTED))
def test_failed_runs_keep_non_finite_evidence_and_every_read_answers(lab: Bench, name: str) -> None:
    recording, status, valid, first_bad = ACCEPTED[name]
    run_id, token = _leased(lab)
    r = lab.upload(run_id, token, status, recording=recording, reason="safety trip: feedback")
    assert r.status_code == 200, r.text

    report = _strict_json(lab.c.get(f"/api/runs/{run_id}/report").text)
    assert report["n_samples"] == N and report["n_valid_samples"] == valid
    if valid >= 16:  # run_report.MIN_SAMPLES
        assert report["actuators"]["front"]["rmse_m"] > 0
        if valid < N:
            assert f"first {valid} of {N}" in report["notes"][0]
    else:
        assert report["actuators"] is None and "no tracking metrics" in report["notes"][0]

    csv = lab.c.get(f"/api/runs/{run_id}/channels", params={"format": "csv"})
    assert csv.status_code == 200
    header, table = _csv_table(csv.text)
    assert table.shape == (N, len(header))
    for field, stem in (("x_m", "x"), ("u_v", "u"), ("p_a_pa", "p_a")):
        for i, act in enumerate(("front", "rear")):
            column = next(k for k, h in enumerate(header) if h.startswith(f"{stem}_{act} "))
            # NaN and +-inf come back as themselves
            np.testing.assert_allclose(table[:, column], getattr(recording, field)[:, i], rtol=1e-8)

    # RPC III readers (RoadLab's own too) refuse NaN/inf: a 422 naming the channel, not a file nobody reads
    rpc = lab.c.get(f"/api/runs/{run_id}/channels", params={"format": "rpc3"})
    assert rpc.status_code == 422
    assert "non-finite" in rpc.json()["detail"] and f"'{first_bad}'" in rpc.json()["detail"]


def test_no_samples_reads_answer_and_rpc3_says_why(lab: Bench) -> None:
    """N = 0: a pre-flight refusal (from claimed) and a stop right after start (from running)."""
    empty = make_recording(n=0)
    refused, token = _leased(lab, start=False)
    assert (
        lab.upload(refused, token, "failed", recording=empty, reason="pre-flight refused: x").status_code
        == 200
    )
    stopped, token = _leased(lab)
    assert lab.upload(stopped, token, "aborted", recording=empty).status_code == 200
    assert lab.get_run(stopped)["terminal_reason"] == "aborted by the worker"
    silent, token = _leased(lab)
    assert lab.upload(silent, token, "failed", recording=empty).status_code == 200
    assert lab.get_run(silent)["terminal_reason"] == "failed (the worker gave no reason)"

    for run_id in (refused, stopped, silent):
        report = _strict_json(lab.c.get(f"/api/runs/{run_id}/report").text)
        assert report["n_samples"] == 0 and report["actuators"] is None and report["duration_s"] == 0.0
        assert report["parameter_estimates"]["t_s"] == []
        csv = lab.c.get(f"/api/runs/{run_id}/channels", params={"format": "csv"})
        assert csv.status_code == 200 and csv.text.count("\n") == 1 and csv.text.startswith("t [s],")
        rpc = lab.c.get(f"/api/runs/{run_id}/channels", params={"format": "rpc3"})
        assert rpc.status_code == 422 and "fewer than two samples" in rpc.json()["detail"]


def test_one_sample_csv_has_one_row_and_rpc3_says_why(lab: Bench) -> None:
    run_id, token = _leased(lab)
    one = make_recording(n=1)
    assert lab.upload(run_id, token, "completed", recording=one).status_code == 200
    _, table = _csv_table(lab.c.get(f"/api/runs/{run_id}/channels").text)
    assert table.shape[0] == 1 and table[0, 0] == 0.0
    assert lab.c.get(f"/api/runs/{run_id}/channels", params={"format": "rpc3"}).status_code == 422
    assert _strict_json(lab.c.get(f"/api/runs/{run_id}/report").text)["actuators"] is None


REFUSED_AS_COMPLETED = {
    "no ticks": (make_recording(n=0), "N = 0"),
    "+inf position": (_spoiled("x_m", slice(700, None), 0, np.inf), "x_m at tick 700"),
    "NaN reference": (_spoiled("ref_x_m", slice(5, 6), 1, np.nan), "ref_x_m at tick 5"),
    "NaN command": (_spoiled("u_v", slice(N - 1, N), 0, np.nan), f"u_v at tick {N - 1}"),
}


def test_completed_is_refused_when_the_recording_contradicts_it(lab: Bench) -> None:
    """422 naming the tick, nothing written, the lease intact: the same data goes in as `failed`."""
    for name, (recording, needle) in REFUSED_AS_COMPLETED.items():
        run_id, token = _leased(lab)
        r = lab.upload(run_id, token, "completed", recording=recording)
        assert r.status_code == 422 and needle in r.json()["detail"], name
        assert lab.get_run(run_id)["state"] == "running" and not lab.get_run(run_id)["has_result"]
        assert lab.heartbeat(run_id, token).status_code == 200
        r = lab.upload(run_id, token, "failed", recording=recording, reason="feedback fault")
        assert r.status_code == 200, name
        report = _strict_json(lab.c.get(f"/api/runs/{run_id}/report").text)
        assert report["status"] == "failed" and report["n_samples"] == recording.n


def test_a_campaign_report_over_runs_with_odd_results_is_strict_json(lab: Bench) -> None:
    ref = make_reference()
    campaign = lab.c.post(
        "/api/campaigns",
        json={"name": "odd", "rig_id": lab.rig_id, "blocks": [{"reference_id": ref, "repetitions": 2}]},
    ).json()
    claim = lab.claim(lab.worker_id)
    run_id, token = claim["run"]["id"], claim["lease_token"]
    lab.start(run_id, token)
    spoiled = _spoiled("x_m", slice(0, 1), 0, np.nan)
    assert lab.upload(run_id, token, "failed", recording=spoiled, reason="trip").status_code == 200
    r = lab.c.get(f"/api/campaigns/{campaign['id']}/report")
    assert r.status_code == 200
    body = _strict_json(r.text)
    assert body["campaign"]["state"] == "paused"
