"""`roadlab damage`: the JSON contract (ASTM example), the Belgian-block file against the rainflow library, bad input."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rainflow

from roadlab_core.cli import main

ROOT = Path(__file__).resolve().parents[2]
ROADLAB = ROOT / ".venv" / "bin" / "roadlab"
LF = "WFT1@LF_Z_Acceler.RN_1"
ASTM = [-2, 1, -3, 5, -1, 3, -4, 4, -2]


@pytest.fixture
def astm_csv(tmp_path: Path) -> Path:
    path = tmp_path / "astm.csv"
    path.write_text("t,s\n" + "".join(f"{i * 0.01:.2f},{v}\n" for i, v in enumerate(ASTM)))
    return path


@pytest.fixture(scope="module")
def rsp(shared_data: Path) -> Path:
    return shared_data / "belgian-block-rpc3" / "belgian_block_20kph_pass02.rsp"


def _json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict:
    assert main(["damage", *argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_json_contract_in_a_subprocess(astm_csv: Path) -> None:
    cmd = [str(ROADLAB)] if ROADLAB.exists() else [sys.executable, "-m", "roadlab_core.cli"]
    args = ["damage", str(astm_csv), "--channel", "s", "--k", "3", "--k", "5", "--method", "astm",
            "--residue", "half", "--json"]  # fmt: skip
    proc = subprocess.run(cmd + args, capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["cycles"] == 4.0  # ASTM E1049-85: (3, .5) (4, 1.5) (6, .5) (8, 1) (9, .5)
    assert out["pseudo_damage"] == {
        "3": pytest.approx(1094.0, abs=1e-6),
        "5": pytest.approx(67838.0, abs=1e-6),
    }
    s = out["settings"]
    assert s["method"] == "astm" and s["residue"] == "half" and s["slopes"] == [3.0, 5.0]
    assert "range" in s["damage"] and out["unit"] == ""


def test_default_slopes_and_four_point_residue_none(
    astm_csv: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = _json(capsys, str(astm_csv), "--channel", "s", "--method", "four-point", "--residue", "none")
    assert set(out["pseudo_damage"]) == {"3", "5", "8"}
    assert out["cycles"] == 1.0 and out["pseudo_damage"]["5"] == pytest.approx(4.0**5)  # the closed (-1, 3)
    assert out["residue_points"] == 7


def test_belgian_block_against_the_rainflow_library(rsp: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = _json(capsys, str(rsp), "--channel", LF, "--class-count", "1024", "--matrix", "16")
    from server.recordings.readers import read_recording

    x = read_recording(rsp, rsp.name).channel(LF).samples  # m/s^2 (the file holds g)
    cycles = [(r, n) for r, _m, n, _a, _b in rainflow.extract_cycles(x.tolist())]
    r = np.array([c[0] for c in cycles])
    n = np.array([c[1] for c in cycles])
    assert out["unit"] == "m/s^2"
    for k in (3, 5, 8):
        assert out["pseudo_damage"][f"{k}"] == pytest.approx(float(np.sum(n * r**k)), rel=3e-3)
    assert out["max_range"] == pytest.approx(r.max(), rel=2e-3)
    assert np.sum(out["range_mean_matrix"]["counts"]) == pytest.approx(out["cycles"])
    assert np.sum(out["from_to_matrix"]["counts"]) == pytest.approx(out["cycles"])


def test_window_and_readable_summary(rsp: Path, capsys: pytest.CaptureFixture[str]) -> None:
    whole = _json(capsys, str(rsp), "--channel", LF)
    part = _json(capsys, str(rsp), "--channel", LF, "--start", "0", "--end", "100")
    assert part["window_s"][1] == pytest.approx(100.0, abs=0.01) and part["n"] == 25601
    assert 0.1 < part["pseudo_damage"]["5"] / whole["pseudo_damage"]["5"] < 0.9
    assert main(["damage", str(rsp), "--channel", LF]) == 0
    text = capsys.readouterr().out
    assert "m/s^2" in text and "C = 1" in text and "cycles" in text


@pytest.mark.parametrize(
    ("extra", "reason"),
    [
        (["--channel", "nope"], "no channel 'nope'"),
        (["--channel", "s", "--k", "0.5"], "slope k"),
        (["--channel", "s", "--class-width", "-1"], "class width"),
        (["--channel", "s", "--class-width", "1", "--class-offset", "0"], "do not cover"),
        (["--channel", "s", "--hysteresis", "-2"], "hysteresis"),
        (["--channel", "s", "--start", "5"], "after the end"),
        (["--channel", "s", "--matrix", "9999"], "--matrix"),
    ],
)
def test_bad_input_exits_2_with_one_line(
    astm_csv: Path, capsys: pytest.CaptureFixture[str], extra: list[str], reason: str
) -> None:
    assert main(["damage", str(astm_csv), *extra, "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("roadlab damage: error:")
    assert re.search(reason, lines[0])


def test_missing_file_and_bad_method_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["damage", str(tmp_path / "absent.csv"), "--json"]) == 2
    assert "no such file" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["damage", str(tmp_path / "absent.csv"), "--method", "five-point"])
    assert exc.value.code == 2
