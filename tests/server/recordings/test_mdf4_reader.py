"""MDF4 reader on every ASAM example file: names, units, conversions, counts, values against known signals."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest

from server.errors import BadInput
from server.recordings.readers import read_recording

DIR = "mdf4-asam-examples"
ALL = [
    "ETAS_SimpleSorted.mf4",
    "Vector_CANape.MF4",
    "Vector_LinearConversion.mf4",
    "Vector_MinimumFile.MF4",
    "Vector_RealTypes.MF4",
    "Vector_SingleDZ_Deflate.mf4",
]


@pytest.mark.parametrize("name", ALL)
def test_every_example_reads_and_matches_asammdf(shared_data: Path, name: str) -> None:
    """Every non-master numeric channel is returned with asammdf's converted values and timestamps."""
    from asammdf import MDF

    path = shared_data / DIR / name
    rec = read_recording(path, name)
    assert rec.format == "mdf4" and rec.metadata["mdf_version"].startswith("4.")
    mdf = MDF(path)
    expected = {}
    for gi, group in enumerate(mdf.groups):
        for ci, ch in enumerate(group.channels):
            if ch.channel_type in (2, 3):
                continue
            sig = mdf.get(group=gi, index=ci)
            expected[ch.name] = sig
    assert sorted(c.name for c in rec.channels) == sorted(expected)
    for ch in rec.channels:
        sig = expected[ch.name]
        np.testing.assert_array_equal(ch.samples, sig.samples.astype(np.float64))
        assert ch.n_samples == len(sig.timestamps)
        t = ch.time_s if ch.time_s is not None else ch.start_s + np.arange(ch.n_samples) / ch.sample_rate_hz
        np.testing.assert_allclose(t, sig.timestamps, atol=1e-9, rtol=1e-12)
    mdf.close()


def test_known_signals(shared_data: Path) -> None:
    deflate = read_recording(shared_data / DIR / "Vector_SingleDZ_Deflate.mf4", "x.mf4")
    sine = deflate.channel("Sine data")
    assert sine.n_samples == 10000 and sine.sample_rate_hz == 10.0 and sine.time_s is None
    np.testing.assert_allclose(sine.samples, np.sin(np.arange(10000)), atol=1e-12)
    np.testing.assert_array_equal(deflate.channel("Sawtooth data").samples, np.arange(10000) % 20)

    linear = read_recording(shared_data / DIR / "Vector_LinearConversion.mf4", "x.mf4").channel(
        "Data channel"
    )
    np.testing.assert_allclose(
        linear.samples, -4.8 - 3.2 * np.arange(10), rtol=1e-12
    )  # raw 0..9, phys = -4.8 - 3.2 raw

    real = read_recording(shared_data / DIR / "Vector_RealTypes.MF4", "x.mf4")
    ramp = -10 + 0.1 * np.arange(202)
    np.testing.assert_allclose(real.channel("Counter_DOUBLE_LE").samples, ramp, atol=1e-12)
    np.testing.assert_array_equal(
        real.channel("Counter_DOUBLE_BE").samples, real.channel("Counter_DOUBLE_LE").samples
    )
    np.testing.assert_allclose(real.channel("Counter_FLOAT_BE").samples, ramp, atol=2e-5)  # float32 counter

    canape = read_recording(shared_data / DIR / "Vector_CANape.MF4", "x.mf4")
    counter = canape.channel("dwordCounter")
    np.testing.assert_array_equal(counter.samples, 124637 + 10 * np.arange(102))
    assert counter.sample_rate_hz == pytest.approx(10.0) and counter.start_s == pytest.approx(0.02022)
    assert canape.channel("channel1").sample_rate_hz == pytest.approx(100.0)  # groups keep their own rates


@pytest.mark.filterwarnings(
    "ignore::pytest.PytestUnraisableExceptionWarning"
)  # asammdf.__del__ on a half-built object
def test_file_object_and_garbage(shared_data: Path) -> None:
    data = (shared_data / DIR / "Vector_RealTypes.MF4").read_bytes()
    rec = read_recording(io.BytesIO(data), "upload.mf4")
    assert len(rec.channels) == 4
    with pytest.raises(BadInput, match="MDF"):
        read_recording(io.BytesIO(b"MDF     4.10    " + b"\xff" * 200), "x.mf4")
    with pytest.raises(BadInput):
        read_recording(io.BytesIO(data[:3000]), "x.mf4")
