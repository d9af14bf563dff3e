"""Response channels in a run recording: shapes, names and units, the archive round trip, older archives."""

from __future__ import annotations

import io

import numpy as np
import pytest

from roadlab_core.wire.run_recording import RunRecording


def _recording(n: int = 5, **fields) -> RunRecording:
    z = np.zeros((n, 2))
    return RunRecording(
        t_s=np.arange(n) * 1e-3,
        ref_x_m=z,
        ref_v_m_s=z,
        ref_a_m_s2=z,
        x_m=z,
        p_a_pa=z,
        p_b_pa=z,
        u_v=z,
        **fields,
    )


def test_response_channels_survive_the_archive_with_their_names_and_units() -> None:
    rng = np.random.default_rng(3)
    resp = rng.standard_normal((5, 2))
    rec = _recording(response=resp, response_names=("wheel_pan_front_acc", "bike_pitch_rate"),
                     response_units=("m/s^2", "rad/s"))  # fmt: skip
    back = RunRecording.from_npz_bytes(rec.to_npz_bytes())
    np.testing.assert_array_equal(back.response, resp)
    assert back.response_names == ("wheel_pan_front_acc", "bike_pitch_rate")
    assert back.response_units == ("m/s^2", "rad/s")


def test_no_response_channels_is_an_empty_column_block() -> None:
    rec = _recording()
    assert rec.response.shape == (5, 0) and rec.response_names == () == rec.response_units
    back = RunRecording.from_npz_bytes(rec.to_npz_bytes())
    assert back.response.shape == (5, 0) and back.response_names == ()


def test_an_archive_from_before_response_channels_still_reads() -> None:
    rec = _recording()
    with np.load(io.BytesIO(rec.to_npz_bytes())) as z:
        old = {k: z[k] for k in z.files if not k.startswith("response")}
    buf = io.BytesIO()
    np.savez_compressed(buf, **old)
    back = RunRecording.from_npz_bytes(buf.getvalue())
    assert back.response.shape == (5, 0) and back.response_units == ()


@pytest.mark.parametrize(
    ("fields", "reason"),
    [
        ({"response": np.zeros((5, 2)), "response_names": ("a",), "response_units": ("m",)}, "shape"),
        ({"response": np.zeros((5, 1)), "response_names": ("a",), "response_units": ()}, "one unit per"),
        (
            {"response": np.zeros((5, 2)), "response_names": ("a", "a"), "response_units": ("m", "m")},
            "unique",
        ),
        ({"response": np.zeros((5, 1)), "response_names": (" ",), "response_units": ("m",)}, "non-blank"),
        ({"response": np.zeros((5, 1)), "response_names": "a", "response_units": ("m",)}, "strings"),
        (
            {"response": np.full((5, 1), "x"), "response_names": ("a",), "response_units": ("m",)},
            "real numbers",
        ),
    ],
)
def test_malformed_response_channels_are_refused_with_the_reason(fields, reason: str) -> None:
    with pytest.raises(ValueError, match=reason):
        _recording(**fields)


def test_an_archive_with_response_values_but_no_names_is_refused() -> None:
    rec = _recording(response=np.zeros((5, 1)), response_names=("a",), response_units=("m",))
    with np.load(io.BytesIO(rec.to_npz_bytes())) as z:
        partial = {k: z[k] for k in z.files if k != "response_names"}
    buf = io.BytesIO()
    np.savez_compressed(buf, **partial)
    with pytest.raises(ValueError, match="come together"):
        RunRecording.from_npz_bytes(buf.getvalue())


def test_response_channel_by_name() -> None:
    z = np.zeros((3, 2))
    rec = RunRecording(
        t_s=np.arange(3) * 1e-3, ref_x_m=z, ref_v_m_s=z, ref_a_m_s2=z, x_m=z, p_a_pa=z, p_b_pa=z, u_v=z,
        response=np.arange(6.0).reshape(3, 2), response_names=("axle_front_acc", "axle_rear_acc"),
        response_units=("m/s^2", "m/s^2"),
    )  # fmt: skip
    np.testing.assert_array_equal(rec.response_channel("axle_rear_acc"), [1.0, 3.0, 5.0])
    with pytest.raises(KeyError, match="recorded: axle_front_acc, axle_rear_acc"):
        rec.response_channel("body_acc")
