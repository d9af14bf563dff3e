"""`roadlab simulate` end to end: JSON contract, refusals as one-line errors with exit 2."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from server.cli import main


def _csv(path: Path, amplitude_m: float, seconds: float = 4.0) -> Path:
    t = np.arange(0, seconds, 0.002)
    x = amplitude_m * (np.sin(2 * np.pi * 1.3 * t) + 0.25 * np.sin(2 * np.pi * 7.1 * t))
    xr = amplitude_m * (np.sin(2 * np.pi * 1.3 * (t - 0.1)) + 0.25 * np.sin(2 * np.pi * 7.1 * (t - 0.1)))
    np.savetxt(path, np.c_[t, x, xr], delimiter=",", header="t,x_front,x_rear", comments="")
    return path


def test_simulate_json_contract(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ref = _csv(tmp_path / "r.csv", 0.004)
    code = main(["simulate", "--reference", str(ref), "--controller", "pid", "--bulk-modulus-factor", "0.7",
                 "--valve-gain-factor", "1.2", "--json"])  # fmt: skip
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    for a in ("front", "rear"):
        for k in ("rmse_m", "max_error_m", "std_error_m", "u_rms_v", "relative_rmse"):
            assert isinstance(out["actuators"][a][k], float)
        assert 0 < out["actuators"][a]["rmse_m"] < 1e-3
    assert out["status"] == "completed"
    assert out["simulated_s"] > 3.9 and out["wall_s"] > 0


def test_simulate_adaptive_reports_estimates(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ref = _csv(tmp_path / "r.csv", 0.004, seconds=3.0)
    assert main(["simulate", "--reference", str(ref), "--valve-gain-factor", "1.2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    front = out["actuators"]["front"]
    assert set(front["theta_final"]) == {"f1", "f2", "f3"}
    assert front["theta_true"]["f3"] == pytest.approx(1.2)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--reference", "/nonexistent.csv"], "not found"),
        (["--bulk-modulus-factor", "-1"], "bulk-modulus-factor"),
        (["--substeps", "0"], "substeps"),
    ],
)
def test_simulate_bad_arguments(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], needle: str
) -> None:
    ref = _csv(tmp_path / "r.csv", 0.004, seconds=3.0)
    full = ["simulate", "--reference", str(ref), *args] if args[0] != "--reference" else ["simulate", *args]
    assert main(full) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err


def test_simulate_refuses_a_reference_that_cannot_be_made_safe(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ref = _csv(tmp_path / "big.csv", 0.08, seconds=3.0)  # 80 mm: beyond the stroke
    assert main(["simulate", "--reference", str(ref), "--json"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("roadlab simulate: error:") and "\n" not in err
