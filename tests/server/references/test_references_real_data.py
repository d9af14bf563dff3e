"""A real cobblestone record end to end: RPC III upload -> fit -> refused at scale 1 -> scaled, within limits."""

from __future__ import annotations

import io

import numpy as np
import pytest

from roadlab_core.signal.envelope import RigEnvelope


@pytest.fixture
def sqlite_client(sqlite_url):
    from server.main import create_app
    from server.migrate import upgrade
    from tests.auth_support import signed_in_client

    upgrade(sqlite_url)
    with signed_in_client(create_app()) as c:
        yield c


def test_belgian_block_needs_velocity_scaling(sqlite_client, shared_data):
    c = sqlite_client
    path = shared_data / "belgian-block-rpc3" / "belgian_block_20kph_pass02.rsp"
    r = c.post(
        "/api/recordings",
        files={"file": (path.name, path.read_bytes(), "application/octet-stream")},
        data={"speed_m_s": str(20 / 3.6)},
    )
    assert r.status_code == 201, r.text
    rec = r.json()["id"]
    lf = next(ch["name"] for ch in c.get(f"/api/recordings/{rec}/channels").json() if "LF" in ch["name"])
    fit = c.post(f"/api/recordings/{rec}/fits", json={"channel": lf, "start_s": 100.0, "end_s": 110.0}).json()
    assert fit["k"] == 72 and fit["r2"] > 0.945  # the paper's Table 1 level on a 10 s front window

    # 20 km/h cobblestones at full amplitude move the wheel far faster than the valve allows
    refused = c.post("/api/references", json={"front_fit_id": fit["id"]})
    assert refused.status_code == 422
    assert (
        "peak velocity" in refused.json()["detail"]
        and f"{RigEnvelope().max_velocity_m_s:.3g} m/s limit at scale 1" in refused.json()["detail"]
    )

    ref = c.post("/api/references", json={"front_fit_id": fit["id"], "scale_to_velocity": True}).json()
    u = ref["usage"]
    assert ref["rear_delay_s"] == pytest.approx(1.145 / (20 / 3.6))
    assert u["scale_limited_by"] == "velocity" and 0.05 < u["scale"] < 0.5
    blob = c.get(f"/api/references/{ref['id']}/samples", params={"rate": 1000, "format": "npz"}).content
    env = RigEnvelope()
    with np.load(io.BytesIO(blob)) as z:
        x, v, a = z["x_m"], z["v_m_s"], z["a_m_s2"]
        assert x.shape == (z["t_s"].size, 2)
    assert env.x_min_m <= x.min() and x.max() <= env.x_max_m
    assert np.abs(v).max() <= env.max_velocity_m_s and np.abs(v).max() > 0.99 * env.max_velocity_m_s
    assert np.abs(a).max() <= env.max_acceleration_m_s2
    np.testing.assert_allclose(x[[0, -1]], env.mid_stroke_m, atol=1e-12)
