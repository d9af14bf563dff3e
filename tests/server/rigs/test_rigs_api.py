"""Rigs over the API: paper defaults, validation, uniqueness, update, utilisation."""

from __future__ import annotations

import json

import pytest

from roadlab_core.rig_description import DEFAULTS
from roadlab_core.signal.envelope import Hydraulics
from tests.server.runs.lab import Lab, make_reference


def test_defaults_are_the_papers_rig(client) -> None:
    rig = Lab(client).rig("sim-defaults")
    g, lim = rig["geometry"], rig["limits"]
    assert g == {
        "wheelbase_m": 1.145,
        "stroke_m": 0.125,
        "mid_stroke_m": 0.0625,
        "piston_diameter_m": 0.080,
        "rod_diameter_m": 0.056,
        "double_rod": DEFAULTS["double_rod"],  # the simulated rig's default cylinder
    }
    # Velocity: the default plant's envelope (its derivation is tested in tests/roadlab_core/signal/test_envelope.py)
    assert lim["max_velocity_m_s"] == pytest.approx(Hydraulics().max_velocity_m_s, rel=1e-12)
    assert lim["max_acceleration_m_s2"] == pytest.approx(Hydraulics().max_acceleration_m_s2, rel=1e-12)
    assert lim["pressure_max_pa"] > 210e5
    assert rig["kind"] == "sim" and rig["plant"] == {} and rig["link_address"] is None
    assert rig["utilisation"]["busy"] is False and rig["utilisation"]["current_run_id"] is None


@pytest.mark.parametrize("double_rod", [False, True])
def test_a_udp_rigs_limits_are_those_of_the_cylinder_its_geometry_describes(client, double_rod: bool) -> None:
    geometry = {"piston_diameter_m": 0.080, "rod_diameter_m": 0.056, "double_rod": double_rod}
    rig = Lab(client).rig(f"udp-{double_rod}", kind="udp", geometry=geometry)
    assert rig["geometry"]["double_rod"] is double_rod
    # the oracle: the envelope of a simulated plant with this cylinder
    hyd = Hydraulics.from_plant({"double_rod": double_rod})
    assert rig["limits"]["max_velocity_m_s"] == pytest.approx(hyd.max_velocity_m_s, rel=1e-9)
    assert rig["limits"]["max_acceleration_m_s2"] == pytest.approx(hyd.max_acceleration_m_s2, rel=1e-9)
    given = Lab(client).rig(
        f"udp-given-{double_rod}", kind="udp", geometry=geometry, limits={"max_velocity_m_s": 0.1}
    )
    assert given["limits"]["max_velocity_m_s"] == 0.1  # a given limit stays


BAD_RIGS = [
    ({"kind": "udp"}, "link_address"),
    ({"kind": "udp", "link_address": "rig.local"}, "host:port"),
    ({"kind": "udp", "link_address": "rig.local:70000"}, "host:port"),
    ({"kind": "sim", "link_address": "10.0.0.2:5000"}, "udp rigs only"),
    (
        {"kind": "udp", "link_address": "10.0.0.2:5000", "plant": {"supply_pressure_pa": 2e7}},
        "sim rigs only",
    ),
    ({"geometry": {"rod_diameter_m": 0.09}}, "rod_diameter_m"),
    ({"geometry": {"mid_stroke_m": 0.002}}, "mid_stroke_m"),
    ({"limits": {"max_velocity_m_s": -1}}, "max_velocity_m_s"),
    ({"geometry": {"stroke_mm": 125}}, "stroke_mm"),
    ({"kind": "hydraulic"}, "kind"),
    ({"limits": {"max_velocity_m_s": float("inf")}}, "max_velocity_m_s"),
    ({"plant": {"bulk_modulus_pa": float("nan")}}, "finite"),
]


def test_bad_rigs_are_refused_with_the_reason(client) -> None:
    for body, needle in BAD_RIGS:
        text = json.dumps({"name": "bad", **body})  # allows NaN / Infinity, as a sloppy client might send
        r = client.post("/api/rigs", content=text, headers={"content-type": "application/json"})
        assert r.status_code == 422, body
        assert needle in r.text, body
    assert client.get("/api/rigs").json()["total"] == 0


def test_name_unique_update_and_list(client) -> None:
    lab = Lab(client)
    a = lab.rig("rig-a")
    lab.rig("rig-b", kind="udp", link_address="192.168.0.10:5005")
    assert client.post("/api/rigs", json={"name": "rig-a"}).status_code == 409
    assert client.patch(f"/api/rigs/{a['id']}", json={"name": "rig-b"}).status_code == 409

    r = client.patch(
        f"/api/rigs/{a['id']}",
        json={
            "limits": {"following_error_m": 0.01},
            "imperfections": {"bulk_modulus_factor": 0.7, "seed": 3},
        },
    )
    assert r.status_code == 200, r.text
    assert r.json()["limits"]["following_error_m"] == 0.01
    assert r.json()["imperfections"] == {"bulk_modulus_factor": 0.7, "seed": 3}
    assert client.patch(f"/api/rigs/{a['id']}", json={"link_address": "1.2.3.4:5"}).status_code == 422
    assert client.get("/api/rigs/9999").status_code == 404

    page = client.get("/api/rigs", params={"limit": 1}).json()
    assert page["total"] == 2 and len(page["items"]) == 1
    udp = client.get("/api/rigs", params={"kind": "udp"}).json()
    assert [r["name"] for r in udp["items"]] == ["rig-b"]


def test_utilisation_follows_the_current_run(client) -> None:
    lab = Lab(client)
    rig = lab.rig("sim-u")
    ref = make_reference()
    run = lab.run(rig["id"], ref)
    u = client.get(f"/api/rigs/{rig['id']}").json()["utilisation"]
    assert (u["busy"], u["queued_runs"]) == (False, 1)
    worker = lab.register("sim-u")
    claim = lab.claim(worker)
    assert claim is not None
    u = client.get(f"/api/rigs/{rig['id']}").json()["utilisation"]
    assert (u["busy"], u["current_run_id"], u["queued_runs"], u["workers_seen_recently"]) == (
        True,
        run["id"],
        0,
        1,
    )
    lab.start(run["id"], claim["lease_token"])
    assert lab.upload(run["id"], claim["lease_token"]).status_code == 200
    u = client.get(f"/api/rigs/{rig['id']}").json()["utilisation"]
    assert (u["busy"], u["completed_runs"]) == (False, 1)
    assert u["run_hours"] >= 0
