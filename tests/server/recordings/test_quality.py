"""Quality checks (time base, gaps, duplicates, clipping, flat runs, DC offset), resampling, codec, decimation."""

from __future__ import annotations

import numpy as np
import pytest

from roadlab_core.signal.decimate import min_max_envelope
from server.recordings import codec
from server.recordings.parsed import ParsedChannel, ParsedRecording
from server.recordings.quality import analyse_time, assess_quality
from server.recordings.resample import make_uniform, resample_uniform


def chan(
    x: np.ndarray, rate: float = 100.0, t: np.ndarray | None = None, known: bool = True
) -> ParsedChannel:
    return ParsedChannel("x", "m/s^2", "m/s^2", known, rate, np.asarray(x, float), t)


def test_uniform_time_exact_and_rounded() -> None:
    tq = analyse_time(np.arange(1000) / 256)
    assert tq.uniform and tq.sample_rate_hz == 256.0 and tq.residual_max_s < 1e-12
    rounded = np.round(np.arange(1000) / 256, 3)
    assert analyse_time(rounded).uniform


def test_jitter_gaps_and_duplicates() -> None:
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.008, 0.012, 2000))
    tq = analyse_time(t)
    assert not tq.uniform and tq.n_gaps == 0
    assert tq.jitter_std_s == pytest.approx(np.std(np.diff(t)))
    assert tq.dt_median_s == pytest.approx(0.01, rel=0.02)
    t_gap = np.concatenate([np.arange(100) * 0.01, 2.0 + np.arange(100) * 0.01])
    g = analyse_time(t_gap)
    assert (
        g.n_gaps == 1
        and g.gaps[0].start_s == pytest.approx(0.99)
        and g.gaps[0].duration_s == pytest.approx(1.01)
    )
    t_dup = np.concatenate([np.arange(50) * 0.01, [0.49], 0.5 + np.arange(50) * 0.01])
    d = analyse_time(t_dup)
    assert d.n_duplicate_timestamps == 1 and not d.uniform


def test_clipping_flat_and_dc_offset_flags() -> None:
    x = np.sin(np.linspace(0, 20 * np.pi, 4000)) * 2.0
    x = np.clip(x, -1.5, 1.5)  # flat tops at +-1.5
    q = assess_quality([chan(x)])
    c = q.channels[0]
    # oracle: count samples in runs >= 3 at exactly the max / min (slow loop)
    expected = 0
    for value in (x.max(), x.min()):
        run = 0
        for v in list(x) + [np.nan]:
            if v == value:
                run += 1
            else:
                expected += run if run >= 3 else 0
                run = 0
    assert c.clipped_samples == expected > 0
    assert "clipping" in q.flags
    assert "dc_offset" not in q.flags
    offset = assess_quality([chan(np.random.default_rng(1).normal(9.81, 1.0, 1000))])
    assert "dc_offset" in offset.flags and offset.channels[0].mean == pytest.approx(9.81, abs=0.1)
    held = np.random.default_rng(2).normal(size=1000)
    held[500:540] = held[500]
    f = assess_quality([chan(held)])
    assert f.channels[0].flat_samples == 40 and "flat_segments" in f.flags
    seg = [s for s in f.channels[0].segments if s.kind == "flat"][0]
    assert seg.start_s == pytest.approx(5.0) and seg.n_samples == 40


def test_duplicate_rows_and_unknown_unit() -> None:
    t = np.array([0.0, 0.01, 0.01, 0.02, 0.03])
    x = np.array([1.0, 2.0, 2.0, 3.0, 4.0])
    q = assess_quality([chan(x, t=t, known=False)])
    assert {"duplicate_rows", "duplicate_timestamps", "irregular_time", "unknown_unit"} <= set(q.flags)
    assert q.to_dict()["channels"][0]["n_duplicate_rows"] == 1


def test_resample_linear_is_exact_on_lines_and_close_on_sines() -> None:
    rng = np.random.default_rng(5)
    t = np.sort(rng.uniform(0, 10, 3000))
    y, rate, start = resample_uniform(t, 3.0 * t + 1.0)
    grid = start + np.arange(y.size) / rate
    np.testing.assert_allclose(y, 3.0 * grid + 1.0, rtol=1e-12, atol=1e-12)
    assert rate == pytest.approx(1.0 / np.median(np.diff(t)))
    t2 = np.arange(5000) / 1000 + rng.uniform(-2e-4, 2e-4, 5000)
    t2.sort()
    y2, rate2, s2 = resample_uniform(t2, np.sin(2 * np.pi * 5 * t2))
    g2 = s2 + np.arange(y2.size) / rate2
    np.testing.assert_allclose(y2, np.sin(2 * np.pi * 5 * g2), atol=2e-3)


def test_resample_to_other_rate_uses_polyphase() -> None:
    t = np.arange(10000) / 1000.0
    y, rate, _ = resample_uniform(t, np.sin(2 * np.pi * 3 * t), rate_hz=256.0)
    assert rate == pytest.approx(256.0, rel=1e-3)
    g = np.arange(y.size) / rate
    inner = slice(50, -50)  # polyphase edge effects
    np.testing.assert_allclose(y[inner], np.sin(2 * np.pi * 3 * g[inner]), atol=1e-2)


def test_make_uniform_keeps_original_flags() -> None:
    t = np.concatenate([np.arange(100) * 0.01, 1.5 + np.arange(100) * 0.01])
    ch = chan(np.arange(200.0), t=t)
    rec = ParsedRecording("csv", [ch], {}, assess_quality([ch]))
    out = make_uniform(rec)
    assert out.channels[0].time_s is None
    assert {"gaps", "irregular_time", "resampled"} <= set(out.quality.flags)
    assert out.quality.uniform


def test_codec_round_trip() -> None:
    x = np.random.default_rng(3).normal(size=100_003) * 1e3
    np.testing.assert_array_equal(
        codec.decode(codec.encode(x, codec.SAMPLES_ENCODING), codec.SAMPLES_ENCODING), x.astype(np.float32)
    )
    t = np.cumsum(np.random.default_rng(4).uniform(0, 1, 1000)) + 1.7e9
    np.testing.assert_array_equal(codec.decode(codec.encode(t, codec.TIME_ENCODING), codec.TIME_ENCODING), t)
    smooth = np.sin(np.arange(100_000) / 100.0).astype(np.float32)
    assert len(codec.encode(smooth, codec.SAMPLES_ENCODING)) < 0.8 * smooth.nbytes


def test_envelope_preserves_peaks_against_slow_oracle() -> None:
    rng = np.random.default_rng(9)
    x = rng.normal(size=10_007)
    x[1234] = 50.0
    x[8000] = -40.0
    t = np.arange(x.size) / 256.0
    env = min_max_envelope(t, x, 300)
    assert env.decimated and env.t.size <= 300
    assert env.max.max() == 50.0 and env.min.min() == -40.0
    edges = np.linspace(0, x.size, 301).astype(int)
    for k in range(300):  # slow, obvious oracle
        seg = x[edges[k] : edges[k + 1]]
        assert env.max[k] == seg.max() and env.min[k] == seg.min()
        assert env.value[k] == pytest.approx(seg.mean())
    small = min_max_envelope(t[:10], x[:10], 300)
    assert not small.decimated and np.array_equal(small.value, x[:10])


def test_summary_stats_against_numpy_and_without_overflow() -> None:
    from server.recordings.quality import summary_stats

    x = np.random.default_rng(8).normal(3.0, 2.0, 10_000)
    s = summary_stats(x)
    assert s["mean"] == pytest.approx(np.mean(x), rel=1e-12)
    assert s["std"] == pytest.approx(np.std(x), rel=1e-12)
    assert s["rms"] == pytest.approx(np.sqrt(np.mean(x**2)), rel=1e-12)
    huge = np.array([1e308, 1.5e308, -1e308, 1.7e308])
    h = summary_stats(huge)
    assert all(np.isfinite(v) for v in h.values())
    assert h["mean"] == pytest.approx(np.mean(huge / 1e300) * 1e300, rel=1e-12)
