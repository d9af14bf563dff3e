"""RPC III reader against the files' own header statistics, point counts and rpc3-file as a second reader."""

from __future__ import annotations

import io
import warnings
from pathlib import Path

import numpy as np
import pytest

from server.errors import BadInput
from server.recordings.readers import read_recording
from server.recordings.readers.rpc3_reader import read_header

BELGIAN = "belgian-block-rpc3/belgian_block_20kph_pass02.rsp"
SAMPLES = ["rpc3-format-samples/test1.rsp", "rpc3-format-samples/SignalExample.rsp"]
G = 9.80665


def _header_stats_check(samples_si: np.ndarray, stats_si: dict[str, float]) -> None:
    """nCode NCODE_STAT1: max, min, mean, std (N-1), rms, printed with ~8 significant digits."""
    x = samples_si
    scale = max(abs(stats_si["max"]), abs(stats_si["min"]))
    step = scale / 32752  # one int16 quantisation step at full scale
    np.testing.assert_allclose(x.max(), stats_si["max"], atol=1.5 * step)
    np.testing.assert_allclose(x.min(), stats_si["min"], atol=1.5 * step)
    np.testing.assert_allclose(x.mean(), stats_si["mean"], atol=1e-5 * scale)
    np.testing.assert_allclose(x.std(ddof=1), stats_si["std"], rtol=1e-5)
    np.testing.assert_allclose(np.sqrt(np.mean(x**2)), stats_si["rms"], rtol=1e-5)


def test_belgian_block_header_counts_and_stats(shared_data: Path) -> None:
    rec = read_recording(shared_data / BELGIAN, "belgian.rsp")
    header = rec.metadata
    assert rec.format == "rpc3"
    assert len(rec.channels) == int(header["CHANNELS"]) == 6
    assert header["header_points"] == int(header["FRAMES"]) * int(header["PTS_PER_FRAME"]) == 76800
    pad = header["padding_stripped_points"]
    assert pad == 112 and header["measured_points"] == 76688
    assert "padding_stripped" in rec.quality.flags
    for ch in rec.channels:
        assert ch.unit == "m/s^2" and ch.original_unit == "g"
        assert ch.sample_rate_hz == 256.0 and ch.time_s is None
        assert ch.n_samples == 76688
        # The header statistics cover all FRAMES x PTS_PER_FRAME points, i.e. the measured
        # points plus the stripped hold of the final value: rebuild them and compare.
        full = np.concatenate([ch.samples, np.repeat(ch.samples[-1], pad)])
        _header_stats_check(full, ch.header_stats)
    lf = rec.channels[0]
    assert lf.name.startswith("WFT1@LF")
    # README oracle in g: max 13.811, min -12.298, std 2.494
    assert lf.header_stats["max"] / G == pytest.approx(13.811293, rel=1e-7)
    assert lf.samples.max() / G == pytest.approx(13.811, abs=1e-3)
    assert lf.samples.min() / G == pytest.approx(-12.298, abs=1e-3)


def test_belgian_block_padding_is_the_final_value_repeated_on_every_channel(shared_data: Path) -> None:
    """Independent look at the raw int16 groups: the last 112 declared points repeat the final one."""
    path = shared_data / BELGIAN
    with path.open("rb") as fh:
        params = read_header(fh)
    raw = np.fromfile(path, dtype="<i2", offset=int(params["NUM_HEADER_BLOCKS"]) * 512)
    n_ch, ppg = int(params["CHANNELS"]), int(params["PTS_PER_GROUP"])
    data = raw.reshape(-1, n_ch, ppg).transpose(1, 0, 2).reshape(n_ch, -1)
    declared = 76800
    assert data.shape[1] == 38 * 2048  # 37.5 groups of data, the last group half filled
    tail = data[:, declared - 113 : declared]
    assert np.all(tail == tail[:, -1:])  # 113 equal values = 1 measured + 112 repeats
    assert np.any(data[:, declared - 114] != data[:, declared - 1])
    rec = read_recording(path, "b.rsp")
    scales = [float(params[f"SCALE.CHAN_{i}"]) for i in range(1, n_ch + 1)]
    for i, ch in enumerate(rec.channels):
        np.testing.assert_array_equal(ch.samples, data[i, :76688].astype(np.float64) * scales[i] * G)


def test_belgian_block_agrees_with_rpc3_file(shared_data: Path) -> None:
    import rpc3
    import rpc3.rpc3 as impl

    impl.progressbar = False
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref, _ = rpc3.read(str(shared_data / BELGIAN))
    rec = read_recording(shared_data / BELGIAN, "b.rsp")
    for ours, theirs in zip(rec.channels, ref, strict=True):
        assert ours.name == theirs.name
        assert ours.n_samples == theirs.data.size  # rpc3-file strips the same 112 points
        np.testing.assert_allclose(ours.samples / G, theirs.data, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("rel", SAMPLES)
def test_format_samples_match_header_stats(shared_data: Path, rel: str) -> None:
    rec = read_recording(shared_data / rel, Path(rel).name)
    assert rec.metadata["header_points"] == 2048 == rec.metadata["measured_points"]
    assert rec.metadata["padding_stripped_points"] == 0
    units = [(c.original_unit, c.unit) for c in rec.channels]
    assert units == [("N", "N"), ("m/s^2", "m/s^2"), ("N", "N"), ("N", "N"), ("mm", "m")]
    for ch in rec.channels:
        assert ch.sample_rate_hz == 250.0
        _header_stats_check(ch.samples, ch.header_stats)


def _write(tmp_path: Path, channels: list[np.ndarray], *, omit_samples: bool, name: str = "x.rsp") -> Path:
    import rpc3
    import rpc3.rpc3 as impl

    impl.progressbar = False
    out = tmp_path / name
    chans = [rpc3.Channel(name=f"c{i}", unit="g", dt=1 / 256, data=d) for i, d in enumerate(channels)]
    rpc3.write(str(out), chans, datatype=float, pts_per_group=256, omit_samples_param=omit_samples)
    return out


def test_hold_on_every_channel_is_stripped_but_not_on_one(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=1000), rng.normal(size=1000)
    # 1000 points -> 4 frames of 256 = 1024 declared; the writer repeats the final value 24 times.
    rec = read_recording(_write(tmp_path, [a, b], omit_samples=True), "x.rsp")
    assert rec.channels[0].n_samples == 1000 and rec.metadata["padding_stripped_points"] == 24
    np.testing.assert_allclose(rec.channels[0].samples, a.astype(np.float32) * G, rtol=1e-7)
    # a real flat end on only one channel is data, not padding
    a2 = a.copy()
    a2[-50:] = a2[-50]
    rec2 = read_recording(_write(tmp_path, [a2, b[:1000]], omit_samples=True, name="y.rsp"), "y.rsp")
    assert rec2.channels[0].n_samples == 1000
    # with SAMPLES in the header the count is taken from it
    rec3 = read_recording(_write(tmp_path, [a, b], omit_samples=False, name="z.rsp"), "z.rsp")
    assert rec3.channels[1].n_samples == 1000 and rec3.metadata["padding_stripped_points"] == 24


def test_truncated_and_garbage_rpc3_are_4xx(shared_data: Path) -> None:
    data = (shared_data / BELGIAN).read_bytes()
    with pytest.raises(BadInput, match="truncated"):
        read_recording(io.BytesIO(data[:200_000]), "b.rsp")
    with pytest.raises(BadInput, match="NUM_HEADER_BLOCKS"):
        read_recording(
            io.BytesIO(
                data[:128] + b"NUM_HEADER_BLOCKS".ljust(32, b"\0") + b"x".ljust(96, b"\0") + data[256:4000]
            ),
            "b.rsp",
        )
    with pytest.raises(BadInput, match="not an RPC III file"):
        read_recording(io.BytesIO(b"\0" * 4096), "b.rsp")
