"""`roadlab simulate` end to end: JSON contract, refusals as one-line errors with exit 2."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from rig_worker.controllers.presets import DEFAULT
from rig_worker.simulate_cli import add_arguments
from roadlab_core.cli import main
from tests.rig_worker.rigs import OLD_DEFAULT_CLI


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
    args = ["simulate", "--reference", str(ref), "--controller", "adaptive", "--valve-gain-factor", "1.2"]
    assert main([*args, "--json"]) == 0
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


def test_simulate_identify_recovers_the_true_valve(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ref = _csv(tmp_path / "r.csv", 0.004, seconds=5.0)
    code = main(["simulate", "--reference", str(ref), "--controller", "adaptive", "--valve-freq-hz", "95",
                 "--io-delay-ticks", "2", "--bulk-modulus-factor", "0.7", "--valve-gain-factor", "1.2",
                 "--identify", "--json", *OLD_DEFAULT_CLI])  # fmt: skip
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert out["plant"]["valve_freq_hz"] == 95.0 and out["plant"]["io_delay_ticks"] == 2
    assert isinstance(out["actuators"]["front"]["rmse_m"], float)  # the contract's fields stay
    ident = out["identification"]
    assert ident["true_valve"] == {"valve_freq_hz": 95.0, "valve_zeta": 0.7, "io_delay_ticks": 2}
    for a in ("front", "rear"):
        entry = ident["actuators"][a]
        assert entry["valve_freq_hz"] == pytest.approx(95.0, rel=0.05)
        assert entry["r2"] > 0.9 and entry["valve_at_search_bound"] is False
        assert entry["valve_zeta"] == pytest.approx(0.7, rel=0.1)
        assert entry["io_delay_ticks"] == 2
        assert abs(entry["theta_error_pct"]["f1"]) < 5 and abs(entry["theta_error_pct"]["f3"]) < 5
        assert entry["theta"]["f3"] == pytest.approx(0.7 * 1.2, rel=0.05)
        # told the datasheet valve, the same regression is far off: the number the option exists for
        assert abs(entry["nominal_theta_error_pct"]["f1"]) > 20
    assert ident["valve_model"]["valve_model_delay_ticks"] == 2


def test_simulate_identify_table_and_datasheet_model_for_the_controller(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ref = _csv(tmp_path / "r.csv", 0.004, seconds=3.0)
    assert (
        main(
            [
                "simulate",
                "--reference",
                str(ref),
                "--controller",
                "adaptive",
                "--valve-zeta",
                "0.55",
                "--identify",
                *OLD_DEFAULT_CLI,
            ]
        )  # fmt: skip
        == 0
    )
    text = capsys.readouterr().out
    assert "identification (" in text and "zeta 0.55" in text and "f3 err %" in text
    assert (
        main(
            [
                "simulate",
                "--reference",
                str(ref),
                "--controller",
                "adaptive",
                "--valve-freq-hz",
                "65",
                "--json",
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    gains, design = out["controller"]["gains"], out["design_model"]
    # the on-line identifier is designed from the datasheet, not from the simulated rig's true valve
    assert gains["valve_model_freq_hz"] is None  # None: the design model's valve
    assert (design["valve_freq_hz"], design["valve_zeta"], design["io_delay_ticks"]) == (80.0, 0.7, 1)
    assert out["plant"]["valve_freq_hz"] == 65.0


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--valve-freq-hz", "0"], "valve-freq-hz"),
        (["--valve-zeta", "nan"], "valve-zeta"),
        (["--io-delay-ticks", "9"], "io-delay-ticks"),
    ],  # fmt: skip
)
def test_simulate_bad_valve_options(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], needle: str
) -> None:
    ref = _csv(tmp_path / "r.csv", 0.004, seconds=3.0)
    assert main(["simulate", "--reference", str(ref), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err


def test_simulate_plant_options_set_the_true_rig(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ref = _csv(tmp_path / "r.csv", 0.004, seconds=3.0)
    args = ["simulate", "--reference", str(ref), "--controller", "pid", "--json"]
    # the rig the preset was tuned for (rigid pan) made symmetric, with a 2 % null bias
    assert (
        main([*args, *OLD_DEFAULT_CLI, "--plant", "valve_null_bias=0.02", "--plant", "double_rod=true"]) == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["plant"]["valve_null_bias"] == 0.02 and out["plant"]["double_rod"] is True
    assert out["status"] == "completed"


@pytest.mark.parametrize(
    ("option", "needle"),
    [
        ("no_such_key=1", "plant.no_such_key: unknown plant parameter"),
        ("valve_null_bias=0.5", "plant.valve_null_bias: must be in [-0.1, 0.1] 1, got 0.5"),
        ("io_delay_ticks=1.5", "plant.io_delay_ticks: must be an integer"),
        ("double_rod=maybe", "plant.double_rod: must be true or false"),
        ("valve_null_bias", "expected KEY=VALUE"),
    ],
)
def test_simulate_plant_options_are_checked_like_the_api(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], option: str, needle: str
) -> None:
    from roadlab_core.rig_description import plant_problems

    ref = _csv(tmp_path / "r.csv", 0.004, seconds=2.0)
    assert main(["simulate", "--reference", str(ref), "--plant", option]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err
    key, _, value = option.partition("=")
    if value and key != "io_delay_ticks" and key != "double_rod":  # the API's own message, word for word
        (api,) = plant_problems({key: float(value)})
        assert api in err


def test_the_default_controller_is_the_presets_default() -> None:
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    assert parser.get_default("controller") == DEFAULT
