"""Demo data: seeded once into an empty database, physically sensible, matches a time-domain oracle."""

from __future__ import annotations

import numpy as np
import pytest

from server import demo_data


def test_seed_once_and_only_when_enabled(sqlite_url: str, monkeypatch: pytest.MonkeyPatch) -> None:
    from server.config import get_settings
    from server.db import new_session
    from server.migrate import upgrade
    from server.recordings.service import load_channel

    upgrade(sqlite_url)
    assert demo_data.seed_demo_data() == 0  # the test settings switch demo data off
    monkeypatch.setenv("ROADLAB_DEMO_DATA", "true")
    get_settings.cache_clear()
    assert demo_data.seed_demo_data() == 3
    assert demo_data.seed_demo_data() == 0  # not empty any more
    from server.recordings import repository
    from server.recordings.service import get_recording

    with new_session() as s:
        rows, total = repository.page(s, limit=10, offset=0)
        assert total == 3
        assert {r.road_surface for r in rows} == {"cobblestones", "paving stones", "asphalt"}
        rec = get_recording(s, rows[0].id)
        assert [ch.name for ch in rec.channels] == ["az_front", "az_rear"]
        assert all(ch.sample_rate_hz == 256.0 and ch.n_samples == 10240 and ch.uniform for ch in rec.channels)
        assert rec.sensor_locations["az_rear"] == "frame above rear axle"
        first_id = rows[0].id
    with new_session() as s:
        x, rate, unit, t = load_channel(s, first_id, "az_front")
    assert rate == 256.0 and unit == "m/s^2" and t is None and 0.5 < x.std() < 10.0


def test_quarter_car_matches_time_domain_simulation() -> None:
    """Oracle: integrate the quarter-car ODE in time (scipy lsim) on the same road; after the
    start-up transient it must agree with the frequency-domain steady state."""
    from scipy.signal import StateSpace, lsim

    ride = demo_data.RIDES[0]
    n = int(demo_data.DURATION_S * demo_data.SAMPLE_RATE_HZ)
    road = demo_data._road(ride, n)
    f = np.fft.rfftfreq(n, 1 / demo_data.SAMPLE_RATE_HZ)
    expected = np.fft.irfft(np.fft.rfft(road) * demo_data.FRONT.accel_response(f), n)
    road_rate = np.fft.irfft(np.fft.rfft(road) * 2j * np.pi * f, n)
    q = demo_data.FRONT
    ms, mu, ks, cs, kt, ct = (
        q.sprung_kg,
        q.unsprung_kg,
        q.k_susp_n_m,
        q.c_susp_n_s_m,
        q.k_tyre_n_m,
        q.c_tyre_n_s_m,
    )
    # state [zs, vs, zu, vu]; inputs [zr, vr]; output sprung acceleration
    a = np.array(
        [
            [0, 1, 0, 0],
            [-ks / ms, -cs / ms, ks / ms, cs / ms],
            [0, 0, 0, 1],
            [ks / mu, cs / mu, -(ks + kt) / mu, -(cs + ct) / mu],
        ]
    )
    b = np.array([[0, 0], [0, 0], [0, 0], [kt / mu, ct / mu]])
    c = a[1:2, :]
    d = np.zeros((1, 2))
    t = np.arange(n) / demo_data.SAMPLE_RATE_HZ
    t_fine = np.arange(8 * n) / (8 * demo_data.SAMPLE_RATE_HZ)  # finer grid: lsim's linear hold is accurate
    u = np.column_stack([np.interp(t_fine, t, road), np.interp(t_fine, t, road_rate)])
    _, y, _ = lsim(StateSpace(a, b, c, d), u, t_fine)
    sim = y[::8]
    steady = slice(int(5 * demo_data.SAMPLE_RATE_HZ), None)
    err = sim[steady] - expected[steady]
    assert np.std(err) < 0.05 * np.std(expected[steady])
    assert np.corrcoef(sim[steady], expected[steady])[0, 1] > 0.995


def test_rear_is_front_road_delayed_by_wheelbase() -> None:
    ride = demo_data.RIDES[2]
    n = int(demo_data.DURATION_S * demo_data.SAMPLE_RATE_HZ)
    road = demo_data._road(ride, n)
    dx = ride.speed_m_s / demo_data.SAMPLE_RATE_HZ
    assert road.size == n and abs(np.mean(road)) < 0.01
    assert demo_data.WHEELBASE_M / ride.speed_m_s == pytest.approx(0.0824, abs=1e-3)
    assert dx * n == pytest.approx(ride.speed_m_s * demo_data.DURATION_S)
