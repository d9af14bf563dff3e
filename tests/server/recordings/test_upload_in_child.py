"""An uploaded recording is parsed in a child process with the jobs' limits (issue 15: parsing held
the server's CPU and GIL): a parse that passes ROADLAB_JOB_TIMEOUT_S is killed and answered 422
naming the limit, nothing is stored, and the server goes on answering."""

from __future__ import annotations

import numpy as np
import pytest

from tests.server.runs.lab import configure


@pytest.fixture
def tiny_time_limit(monkeypatch: pytest.MonkeyPatch) -> None:
    configure(monkeypatch, job_timeout_s=0.05)


def test_a_parse_past_the_time_limit_is_422_and_stores_nothing(tiny_time_limit, client) -> None:
    t = np.arange(200_000) / 1000.0  # 3.5 MB: below ROADLAB_UPLOAD_JOB_MIN_BYTES, answered synchronously
    body = "t,az\n" + "\n".join(f"{a:.3f},{b:.6f}" for a, b in zip(t, np.sin(t), strict=True))
    r = client.post("/api/recordings", files={"file": ("long.csv", body.encode(), "text/csv")})
    assert r.status_code == 422, r.text
    assert "ROADLAB_JOB_TIMEOUT_S" in r.json()["detail"] and "parsing the upload" in r.json()["detail"]
    assert client.get("/api/recordings").json()["total"] == 0
    assert client.get("/api/health").status_code == 200


def test_refusals_from_the_child_keep_their_status_and_reason(client) -> None:
    r = client.post("/api/recordings", files={"file": ("x.csv", b"t,az\n0,1\n1,nan\n", "text/csv")})
    assert r.status_code == 422 and "NaN at line 3" in r.json()["detail"], r.text
