"""Fits API on both backends: create (metrics, frequencies, coefficients, spectra), list, read with overlay, 4xx."""

from __future__ import annotations

import numpy as np
import pytest

from tests.server.fits.recording_helpers import FRONT, RATE_HZ, create_fit, upload_recording


def test_fit_recovers_the_known_sinusoids(client):
    rec = upload_recording(client)
    fit = create_fit(client, rec, k=3, start_s=2.0, end_s=12.0)
    assert fit["recording_id"] == rec and fit["unit"] == "m/s^2" and fit["method"] == "estimated"
    assert fit["start_s"] == pytest.approx(2.0) and fit["end_s"] == pytest.approx(12.0)
    assert fit["n_samples"] == int(10 * RATE_HZ) and fit["sample_rate_hz"] == pytest.approx(RATE_HZ)
    assert fit["r2"] > 0.999 and fit["rmse"] < 0.03 and fit["mae"] < 0.03
    f = np.array(fit["frequencies_hz"])
    amp = np.hypot(fit["cos"], fit["sin"])
    np.testing.assert_allclose(f, [p[0] for p in FRONT], atol=0.01)  # well below the 0.1 Hz bin of 10 s
    np.testing.assert_allclose(amp, [p[1] for p in FRONT], rtol=0.02)
    assert [row["frequency_hz"] for row in fit["coefficients"]] == pytest.approx(f.tolist())
    assert len(fit["r2_vs_k"]) == 3 and fit["r2_vs_k"][-1] == pytest.approx(fit["r2"])
    spectra = fit["spectrum"]
    assert len(spectra["frequencies_hz"]) == len(spectra["measured"]) == len(spectra["residual"]) <= 1024
    peak = spectra["frequencies_hz"][int(np.argmax(spectra["measured"]))]
    assert peak == pytest.approx(3.0, abs=0.2)
    names = [s["name"] for s in fit["preprocessing"]]
    assert "bandpass" in names and "window" in names
    assert fit["parameters"]["k"] == 3 and fit["parameters"]["band_hz"] == [0.5, 25.0]
    assert fit["overlay"] is None


def test_list_read_overlay_and_delete(client):
    rec = upload_recording(client)
    a = create_fit(client, rec, k=3, start_s=0.0, end_s=10.0)
    b = create_fit(client, rec, channel="az_rear", k=2, method="fft-bins", start_s=0.0, end_s=10.0)
    page = client.get(f"/api/recordings/{rec}/fits", params={"limit": 1}).json()
    assert page["total"] == 2 and len(page["items"]) == 1 and page["items"][0]["id"] == b["id"]
    assert "cos" not in page["items"][0]
    only_rear = client.get(f"/api/recordings/{rec}/fits", params={"channel": "az_rear"}).json()
    assert [i["id"] for i in only_rear["items"]] == [b["id"]]

    full = client.get(f"/api/fits/{a['id']}", params={"include": "overlay", "max_points": 5000}).json()
    ov = full["overlay"]
    assert not ov["decimated"] and len(ov["t_s"]) == a["n_samples"]
    measured, fitted = np.array(ov["measured"]), np.array(ov["fitted"])
    r2 = 1 - np.sum((measured - fitted) ** 2) / np.sum((measured - measured.mean()) ** 2)
    assert r2 == pytest.approx(a["r2"], abs=1e-9)  # the replayed preprocessing gives the fitted samples again
    small = client.get(f"/api/fits/{a['id']}", params={"include": "overlay", "max_points": 300}).json()[
        "overlay"
    ]
    assert small["decimated"] and len(small["t_s"]) <= 300
    assert max(small["measured_max"]) == pytest.approx(measured.max())  # peaks survive decimation
    assert min(small["fitted_min"]) == pytest.approx(fitted.min())
    assert full["frequencies_hz"] == a["frequencies_hz"]

    assert client.delete(f"/api/fits/{b['id']}").status_code == 204
    assert client.get(f"/api/fits/{b['id']}").status_code == 404


def test_segmented_fit(client):
    rec = upload_recording(client)
    fit = create_fit(client, rec, k=4, segmented=True, window_s=8.0, overlap_s=2.0)
    assert fit["segmented"] and len(fit["segments"]) >= 2
    assert len(fit["frequencies_hz"]) == len(fit["segments"])  # one list per segment
    assert fit["k"] == sum(s["k"] for s in fit["segments"])
    assert fit["r2"] > 0.95 and fit["coefficients"] == [] and fit["r2_vs_k"] is None
    assert fit["model"]["kind"] == "segmented"


def test_target_r2_picks_a_small_k(client):
    rec = upload_recording(client)
    fit = create_fit(client, rec, k=20, target_r2=0.9, start_s=0.0, end_s=10.0)
    assert fit["k"] < 20 and fit["r2"] >= 0.9 and fit["parameters"]["reached_target"] is True


@pytest.mark.parametrize(
    ("body", "status", "needle"),
    [
        ({"k": 200, "start_s": 0.0, "end_s": 1.0, "band_hz": [2.0, 25.0]}, 422, "K <= N/2"),
        ({"band_hz": [0.5, 200.0]}, 422, "Nyquist"),
        ({"start_s": 5.0, "end_s": 100.0}, 422, "outside the record"),
        ({"start_s": 0.0, "end_s": 1.0}, 422, "too short"),
        ({"channel": "nope"}, 404, "nope"),
        ({"method": "fft-bins", "target_r2": 0.9}, 422, "target_r2"),
        ({"start_s": 5.0, "end_s": 4.0}, 422, "after start_s"),
        ({"k": 0}, 422, "k"),
        ({"band_hz": [1e-9, 1.0]}, 422, "band_hz"),  # a singular filter design, not a 500
    ],
)
def test_bad_parameters_give_clear_4xx(client, body, status, needle):
    rec = upload_recording(client)
    r = client.post(f"/api/recordings/{rec}/fits", json={"channel": "az_front", "k": 3, **body})
    assert r.status_code == status, r.text
    assert needle in r.text


def test_out_of_range_ids_are_4xx(client):
    for path in (
        "/api/fits/{}",
        "/api/references/{}",
        "/api/references/{}/samples",
        "/api/recordings/{}/fits",
    ):
        for value in ("0", "-1", str(2**31), str(2**63), str(2**64)):
            assert client.get(path.format(value)).status_code == 422, (path, value)
    assert client.get("/api/references", params={"offset": 2**63}).status_code == 422
    assert client.get("/api/references", params={"fit_id": 2**63}).status_code == 422
    r = client.post("/api/references", json={"front_fit_id": 2**31, "delay_s": 0.1})
    assert r.status_code == 422
    big_offset = client.get("/api/references", params={"offset": 2**62}).json()
    assert big_offset["items"] == []


def test_unknown_recording_and_fit(client):
    assert client.post("/api/recordings/999/fits", json={"channel": "az_front"}).status_code == 404
    assert client.get("/api/recordings/999/fits").status_code == 404
    assert client.get("/api/fits/999").status_code == 404
    assert client.delete("/api/fits/999").status_code == 404


def test_recording_with_fits_cannot_be_deleted(client):
    rec = upload_recording(client)
    fit = create_fit(client, rec, start_s=0.0, end_s=10.0)
    r = client.delete(f"/api/recordings/{rec}")
    assert r.status_code == 409 and "fits" in r.text
    assert client.delete(f"/api/fits/{fit['id']}").status_code == 204
    assert client.delete(f"/api/recordings/{rec}").status_code == 204
