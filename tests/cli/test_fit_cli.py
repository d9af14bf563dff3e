"""`roadlab fit`: the JSON contract on the shared Belgian-block file, CSV channels, summaries, bad arguments."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from roadlab_core.cli import main
from roadlab_core.signal.harmonic import HarmonicSeries
from roadlab_core.signal.harmonic_fit import metrics
from roadlab_core.signal.preprocess import preprocess

ROOT = Path(__file__).resolve().parents[2]
ROADLAB = ROOT / ".venv" / "bin" / "roadlab"
LF = "WFT1@LF_Z_Acceler.RN_1"


@pytest.fixture(scope="module")
def rsp(shared_data: Path) -> Path:
    return shared_data / "belgian-block-rpc3" / "belgian_block_20kph_pass02.rsp"


def _run_json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict:
    assert main(["fit", *argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_json_contract_in_a_subprocess(rsp: Path) -> None:
    exe = str(ROADLAB) if ROADLAB.exists() else None
    cmd = [exe] if exe else [sys.executable, "-m", "roadlab_core.cli"]
    args = ["fit", str(rsp), "--channel", LF, "--start", "0", "--end", "10", "--frequencies", "72",
            "--band", "0.5", "25", "--json"]  # fmt: skip
    proc = subprocess.run(cmd + args, capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    for key in ("r2", "rmse", "mae", "frequencies_hz", "cos", "sin", "seconds"):
        assert key in out
    assert len(out["frequencies_hz"]) == len(out["cos"]) == len(out["sin"]) == 72
    assert out["unit"] == "m/s^2" and out["channel"] == LF
    assert out["window_s"] == [0.0, 10.0] and out["n"] == 2560 and out["sample_rate_hz"] == 256.0
    assert 0 < out["seconds"] < 60
    assert out["r2"] >= 0.945
    assert all(0.5 <= f <= 25.0 for f in out["frequencies_hz"])


def test_json_coefficients_reproduce_the_reported_metrics(
    rsp: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = _run_json(capsys, str(rsp), "--channel", LF, "--start", "20", "--end", "30", "--frequencies", "40")
    series = HarmonicSeries(
        np.array(out["frequencies_hz"]), np.array(out["cos"]), np.array(out["sin"]), out["t0_s"]
    )
    # independent path: the reader's own samples, preprocessed from the recorded steps' parameters
    from server.recordings.readers import read_recording

    channel = read_recording(rsp, rsp.name).channel(LF)
    pre = preprocess(channel.samples, channel.sample_rate_hz, start_s=20.0, end_s=30.0)
    r2, rmse, mae = metrics(pre.samples, series.acceleration(pre.time_s))
    assert out["r2"] == pytest.approx(r2, abs=1e-9)
    assert out["rmse"] == pytest.approx(rmse, rel=1e-9) and out["mae"] == pytest.approx(mae, rel=1e-9)
    assert [s["name"] for s in out["preprocessing"]] == [
        "detect_clipping", "detrend", "bandpass", "window", "detrend"
    ]  # fmt: skip
    assert out["r2_vs_k"][-1] == pytest.approx(out["r2"]) and len(out["r2_vs_k"]) == 40


def test_baseline_method_and_target_r2(rsp: Path, capsys: pytest.CaptureFixture[str]) -> None:
    base = _run_json(capsys, str(rsp), "--channel", LF, "--end", "10", "--method", "fft-bins")
    est = _run_json(capsys, str(rsp), "--channel", LF, "--end", "10")
    assert base["method"] == "fft-bins" and est["r2"] > base["r2"] + 0.01
    target = _run_json(
        capsys, str(rsp), "--channel", LF, "--end", "10", "--target-r2", "0.9", "--frequencies", "72"
    )
    assert target["r2"] >= 0.9 and target["reached_target"] is True and target["k"] < 72


def test_segmented_json(rsp: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = _run_json(capsys, str(rsp), "--channel", LF, "--start", "0", "--end", "30", "--segmented",
                    "--frequencies", "40")  # fmt: skip
    assert out["segmented"] is True and out["n_segments"] == 4
    assert len(out["frequencies_hz"]) == 4 and all(len(f) == 40 for f in out["frequencies_hz"])
    assert out["model"]["kind"] == "segmented"
    assert out["r2"] > 0.9


def test_csv_channel_by_column_name(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fs = 200.0
    t = np.arange(int(40 * fs)) / fs  # long enough that the window misses the filter's edge transients
    accel = 2.0 * np.cos(2 * np.pi * 3.33 * t) + 0.5 * np.sin(2 * np.pi * 11.17 * t)
    other = np.random.default_rng(0).standard_normal(t.size)
    path = tmp_path / "road.csv"
    np.savetxt(path, np.column_stack([t, other, accel]), delimiter=",", header="time_s,noise,az [m/s^2]",
               comments="")  # fmt: skip
    out = _run_json(
        capsys, str(path), "--channel", "az", "--frequencies", "2", "--start", "10", "--end", "30"
    )
    np.testing.assert_allclose(sorted(out["frequencies_hz"]), [3.33, 11.17], atol=0.005)
    assert out["r2"] > 0.999 and out["sample_rate_hz"] == pytest.approx(fs)


def test_readable_summary_has_units(rsp: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["fit", str(rsp), "--channel", LF, "--end", "10", "--frequencies", "20"]) == 0
    text = capsys.readouterr().out
    assert "R^2" in text and "RMSE" in text and "m/s^2" in text and "20 frequencies" in text


@pytest.mark.parametrize(
    ("extra", "reason"),
    [
        (["--start", "0", "--end", "400"], "outside the record"),
        (["--start", "0", "--end", "1"], "too short"),
        (["--band", "0.5", "200"], "Nyquist"),
        (["--channel", "nope"], "no channel 'nope'"),
        (["--end", "5", "--frequencies", "1000"], "2K\\+1"),
        (["--frequencies", "0"], "at least 1"),
        (["--method", "fft-bins", "--target-r2", "0.9"], "needs --method estimated"),
        (["--target-r2", "1.5"], "target R\\^2"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(
    rsp: Path, capsys: pytest.CaptureFixture[str], extra: list[str], reason: str
) -> None:
    assert main(["fit", str(rsp), *extra, "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("roadlab fit: error:")
    assert re.search(reason, lines[0])


def test_missing_file_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["fit", str(tmp_path / "absent.rsp"), "--json"]) == 2
    assert "no such file" in capsys.readouterr().err
