"""The reference API's damage options: keep-damage mode, a damage floor and fatigue editing (422 with
the reason for bad settings), stored with their report, rebuilt from their samples, planned on the road."""

from __future__ import annotations

import numpy as np
import pytest

from roadlab_core.fatigue import channel_damage
from tests.server.fatigue.test_damage_api import _reference
from tests.server.fits.recording_helpers import create_fit, upload_recording
from tests.server.runs.lab import MID_M

FAST = {"scale": 4.0, "scale_to_fit": True, "scale_to_acceleration": True}  # the road x 4 is too fast


@pytest.fixture
def fit(client) -> dict:
    rec = upload_recording(client, speed_m_s=11.45)
    return create_fit(client, rec, start_s=2.0, end_s=14.0)


def _post(client, fit: dict, **body):
    return client.post("/api/references", json={"front_fit_id": fit["id"], **body})


@pytest.mark.parametrize(
    ("body", "reason"),
    [({"mode": "all"}, "mode"), ({"min_damage_kept": 0}, "min_damage_kept"), ({"min_damage_kept": 1.5}, "min_damage_kept"),
     ({"edit_keep": 0.2}, "edit_keep"), ({"edit_window_s": 0}, "edit_window_s"), ({"edit_fade_s": -1}, "edit_fade_s")],
)  # fmt: skip
def test_bad_damage_settings_are_422_with_the_field(client, fit: dict, body: dict, reason: str) -> None:
    r = _post(client, fit, **body)
    assert r.status_code == 422 and reason in r.text, r.text


def test_floor_keep_damage_and_editing_through_the_api(client, fit: dict) -> None:
    # global scaling to the velocity limit, and a floor it does not meet: 422 naming the remedy
    scaled = _post(client, fit, **FAST, scale_to_velocity=True)
    assert scaled.status_code == 201, scaled.text
    lam = scaled.json()["usage"]["scale"] / 4.0
    assert lam < 0.9
    floor = _post(client, fit, **FAST, scale_to_velocity=True, min_damage_kept=0.99)
    assert floor.status_code == 422 and "below the 99 % floor" in floor.text and "keep_damage" in floor.text
    # keep-damage: stored with its report, rebuilt from its samples, within the rig's limits
    r = _post(client, fit, **FAST, mode="keep_damage")
    assert r.status_code == 201, r.text
    ref = r.json()
    rep = ref["options"]["damage_shaping"]
    assert rep["mode"] == "keep_damage" and rep["counted"] is True
    assert set(rep["damage_kept"]) == {"front", "rear"} and rep["max_deviation_m"]["front"] > 0
    assert rep["global_scaling"]["scale"] == pytest.approx(lam * 4.0, rel=1e-6)
    assert ref["usage"]["velocity_pct"] <= 100.0
    samples = client.get(f"/api/references/{ref['id']}/samples", params={"rate": 1000}).json()
    assert np.abs(np.array(samples["v_m_s"])).max() <= ref["usage"]["max_velocity_m_s"]
    d = client.get(f"/api/references/{ref['id']}/damage").json()
    assert d["kept_of_source"]["damage_kept"]["5"] == pytest.approx(rep["worst_damage_kept"]["5"])
    assert d["kept_of_source"]["mode"] == "keep_damage"
    # the damage of the stored reference is that of its rebuilt samples (independent count)
    x = np.array(samples["x_m"])[:, 0] - MID_M
    assert d["actuators"]["front"]["displacement_m"]["pseudo_damage"]["5"] == pytest.approx(
        channel_damage(x).pseudo_damage["5"], rel=1e-6
    )
    # keep-damage with a floor it cannot meet: 422 with what global scaling would keep
    high = _post(client, fit, **FAST, mode="keep_damage", min_damage_kept=0.999)
    assert high.status_code == 422 and "scaling the whole reference would keep" in high.text


def test_an_edited_reference_is_shorter_keeps_the_damage_and_plans_on_its_road(client) -> None:
    _rec, plain = _reference(client)
    fit = {"id": plain["front_fit_id"]}
    r = _post(client, fit, edit_keep=0.95, edit_window_s=0.5)
    assert r.status_code == 201, r.text
    ref = r.json()
    ed = ref["options"]["damage_shaping"]["editing"]
    assert ed["time_saved_s"] > 0 and ref["duration_s"] < plain["duration_s"]
    assert ed["time_saved_s"] == pytest.approx(ed["source_duration_s"] - ed["edited_duration_s"])
    kept = ref["options"]["damage_shaping"]["worst_damage_kept"]
    assert kept["5"] > 0.9 and kept["3"] > 0.9
    # planned on the road it stands for: the unedited duration, the road's damage = block / kept
    plan = client.post("/api/campaigns/plan", json={"reference_id": ref["id"], "distance_km": 10.0}).json()
    road_s = ref["options"]["damage_shaping"]["road_duration_s"]
    assert road_s == pytest.approx(plain["duration_s"]) and abs(road_s - ed["source_duration_s"]) <= 2e-3
    assert plan["road_distance_km"] == pytest.approx(11.45 * road_s / 1000, rel=1e-9)
    block = plan["block_damage"]["front"]
    assert plan["target"]["front"] == pytest.approx(
        block
        / ref["options"]["damage_shaping"]["damage_kept"]["front"]["5"]
        * 10.0
        / plan["road_distance_km"]
    )
    bad_k = client.post("/api/campaigns/plan", json={"reference_id": ref["id"], "distance_km": 10.0, "k": 4})
    assert bad_k.status_code == 422 and "known at k = 3, 5, 8" in bad_k.text
    # a window too long for the reference: the editing's reason, 422
    long = _post(client, fit, edit_keep=0.95, edit_window_s=20.0)
    assert long.status_code == 422 and "three" in long.text and "edit_window_s" in long.text, long.text


def test_upload_form_takes_the_damage_options_and_a_target_without_road_speed_is_a_block_problem(
    client,
) -> None:
    from tests.server.references.test_references_api import _displacement_csv
    from tests.server.runs.lab import Lab

    files = {"file": ("ref.csv", _displacement_csv(), "text/csv")}
    bad = client.post("/api/references/upload", files=files, data={"mode": "all"})
    assert bad.status_code == 422 and "mode" in bad.text
    r = client.post("/api/references/upload", files=files, data={"mode": "keep_damage", "fade_s": "0.5"})
    assert r.status_code == 201, r.text
    ref = r.json()
    rep = ref["options"]["damage_shaping"]
    # a 10 mm 1.2 Hz sine is well within the rig: kept whole
    assert rep["mode"] == "keep_damage" and min(rep["worst_damage_kept"].values()) > 0.99
    # an upload has no road speed: a km target cannot be planned for it, and the report says so per block
    rig = Lab(client).rig()
    c = client.post("/api/campaigns", json={"name": "u", "rig_id": rig["id"],
                                            "blocks": [{"reference_id": ref["id"], "repetitions": 2}]})  # fmt: skip
    assert c.status_code == 201, c.text
    cid = c.json()["id"]
    assert client.put(f"/api/campaigns/{cid}/damage-target", json={"distance_km": 10.0}).status_code == 200
    report = client.get(f"/api/campaigns/{cid}/report")
    assert report.status_code == 200, report.text
    block = report.json()["damage"]["blocks"][0]
    assert "no damage target for this block" in block["problem"] and "road_km" in block["problem"]
    plan = client.post("/api/campaigns/plan", json={"reference_id": ref["id"], "distance_km": 10.0})
    assert plan.status_code == 422 and "road_km" in plan.text
