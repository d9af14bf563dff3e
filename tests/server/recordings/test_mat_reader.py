"""MATLAB reader on files written by scipy.io.savemat."""

from __future__ import annotations

import io

import numpy as np
import pytest
import scipy.io

from server.errors import BadInput
from server.recordings.readers import read_recording

G = 9.80665


def mat(**variables) -> io.BytesIO:  # type: ignore[no-untyped-def]
    buf = io.BytesIO()
    scipy.io.savemat(buf, variables)
    buf.seek(0)
    return buf


def test_time_vector_units_struct_and_suffix() -> None:
    t = np.arange(512) / 256
    rec = read_recording(
        mat(t=t, az_front_g=np.sin(t), az_rear=np.cos(t), units={"az_rear": "m/s^2"}), "r.mat"
    )
    assert rec.format == "mat"
    front, rear = rec.channel("az_front_g"), rec.channel("az_rear")
    assert front.unit == "m/s^2" and front.original_unit == "g"  # from the name suffix _g
    np.testing.assert_allclose(front.samples, np.sin(t) * G)
    assert rear.original_unit == "m/s^2"
    np.testing.assert_allclose(rear.samples, np.cos(t))
    assert front.sample_rate_hz == pytest.approx(256.0) and front.time_s is None


def test_sample_rate_variable_and_matrix_columns() -> None:
    data = np.arange(300.0).reshape(100, 3)
    rec = read_recording(mat(acc=data, fs=200.0), "r.mat")
    assert [c.name for c in rec.channels] == ["acc_1", "acc_2", "acc_3"]
    np.testing.assert_array_equal(rec.channel("acc_2").samples, data[:, 1])
    assert all(c.sample_rate_hz == 200.0 for c in rec.channels)
    rec_dt = read_recording(mat(x=np.arange(10.0), dt=0.01), "r.mat")
    assert rec_dt.channels[0].sample_rate_hz == pytest.approx(100.0)


def test_struct_fields_are_flattened() -> None:
    rec = read_recording(
        mat(front={"az_g": np.ones(20), "t": np.arange(20) * 0.1}), "r.mat", time_column="front.t"
    )
    (ch,) = rec.channels
    assert ch.name == "front.az_g" and ch.unit == "m/s^2"
    np.testing.assert_allclose(ch.samples, G)


def test_mat_errors() -> None:
    with pytest.raises(BadInput, match="mismatched channel lengths"):
        read_recording(mat(t=np.arange(10.0), a=np.arange(10.0), b=np.arange(9.0)), "r.mat")
    with pytest.raises(BadInput, match="no time vector and no sample rate"):
        read_recording(mat(a=np.arange(10.0)), "r.mat")
    with pytest.raises(BadInput, match="NaN at sample 3"):
        read_recording(mat(a=np.array([1, 2, 3, np.nan, 5.0]), fs=10.0), "r.mat")
    with pytest.raises(BadInput, match="complex"):
        read_recording(mat(a=np.arange(4) * 1j, fs=10.0), "r.mat")
    with pytest.raises(BadInput, match="v7.3"):
        read_recording(io.BytesIO(b"MATLAB 7.3 MAT-file, Platform: GLNXA64" + b"\0" * 600), "r.mat")
    with pytest.raises(BadInput, match="MATLAB"):
        read_recording(io.BytesIO(b"MATLAB 5.0 MAT-file" + b"\x07" * 300), "r.mat")
    with pytest.raises(BadInput, match="non-monotonic"):
        read_recording(mat(t=np.array([0, 1, 0.5, 2.0]), a=np.arange(4.0)), "r.mat")


def test_decompression_bomb_is_refused_before_loading(monkeypatch: pytest.MonkeyPatch) -> None:
    from server.config import get_settings
    from server.errors import TooLarge

    monkeypatch.setenv("ROADLAB_MAX_DECODED_BYTES", str(2**20))
    get_settings.cache_clear()
    try:
        buf = io.BytesIO()
        scipy.io.savemat(buf, {"a": np.zeros(200_000), "fs": 100.0}, do_compression=True)
        assert len(buf.getvalue()) < 10_000  # zeros compress to almost nothing
        buf.seek(0)
        with pytest.raises(TooLarge, match="inflates to more than 1 MiB"):  # stopped while inflating
            read_recording(buf, "bomb.mat")
        buf = io.BytesIO()  # uncompressed, nested: counted by the arrays' dimensions at every depth
        scipy.io.savemat(buf, {"s": {"t": {"a": np.zeros(70_000)}, "b": np.zeros(70_000)}, "fs": 1.0})
        with pytest.raises(TooLarge, match="at least 140,00[01] values declared"):
            read_recording(buf, "nested.mat")
    finally:
        get_settings.cache_clear()
