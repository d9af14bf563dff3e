"""`roadlab iterate` end to end on the simulated rig: a field-like target is replicated; bad input is one line, exit 2."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rig_worker.controllers.presets import preset
from rig_worker.plant.params import PlantParams
from rig_worker.sim import simulate
from rig_worker.sim.road_reference import road_reference
from roadlab_core.cli import main
from roadlab_core.signal.envelope import envelope_for_plant

CHANNELS = ("axle_front_acc", "axle_rear_acc")


@pytest.fixture(scope="module")
def field_csv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Axle accelerations of an ISO 8608 class C road (seed 31) played by an ideal rig, in g at 500 Hz."""
    lab = envelope_for_plant({"double_rod": False})
    env = lab.with_overrides(
        max_velocity_m_s=0.7 * lab.max_velocity_m_s, max_acceleration_m_s2=0.7 * lab.max_acceleration_m_s2
    )
    ref, _ = road_reference("C", 10.0, 14.0, 31, envelope=env)
    rec = simulate(ref, PlantParams(double_rod=False, imperfections=False), preset("backstepping")).recording
    acc = np.stack([rec.response_channel(c) for c in CHANNELS], axis=1) / 9.80665
    path = tmp_path_factory.mktemp("iterate") / "field.csv"
    rows = ["t,axle_front_acc [g],axle_rear_acc [g]"] + [
        f"{rec.t_s[k]:.4f},{acc[k, 0]:.7g},{acc[k, 1]:.7g}" for k in range(0, rec.n, 2)
    ]
    path.write_text("\n".join(rows) + "\n")
    return path


def test_iterate_replicates_the_target_and_writes_the_drive(field_csv: Path, tmp_path: Path, capsys) -> None:
    drive = tmp_path / "drive.csv"
    code = main(["iterate", "--target", str(field_csv), "--controller", "pid", "--identification-s", "30",
                 "--max-iterations", "4", "--drive-out", str(drive), "--json"])  # fmt: skip
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert out["channels"] == list(CHANNELS) and out["units"] == {c: "m/s^2" for c in CHANNELS}
    errors = [max(ch["rms_error"] for ch in it["channels"]) for it in out["iterations"]]
    assert errors[-1] < 0.5 * errors[0]
    assert errors[-1] < 0.10, errors
    last = out["iterations"][-1]["channels"][0]
    for key in ("trac", "rms_ratio", "sprague_geers", "psd_ratio", "damage_ratio"):
        assert key in last
    assert out["runs"] == 2 + len(out["iterations"])  # probe + identification + one run per drive
    frf = out["frf"]
    n_lines = len(frf["frequency_hz"])
    # the axle accelerations' coherence with the drives: high across the band except at its 0.5 Hz
    # edge, where a = w^2 x is so small that the accelerometer noise dominates (the used rig's noise)
    f = np.asarray(frf["frequency_hz"])
    coherence = np.asarray(frf["coherence"])  # (response, line)
    assert np.all(coherence[:, (f >= 1.0) & (f <= 30.0)] > 0.8)
    assert min(out["identification"]["min_coherence_in_band"]) == pytest.approx(
        float(np.min(coherence[:, (f >= 0.5) & (f <= 30.0)])), abs=1e-12
    )
    assert (
        len(frf["magnitude"]) == 2
        and len(frf["magnitude"][0]) == 2
        and len(frf["magnitude"][0][0]) == n_lines
    )
    assert len(frf["coherence"]) == 2 and all(0 <= c <= 1 for c in frf["coherence"][0])
    table = np.loadtxt(drive, delimiter=",", skiprows=1)
    assert table.shape[1] == 3 and np.max(np.abs(table[:, 1:])) < 0.06


def _target(path: Path, header: str, seconds: float = 12.0, dt: float = 0.001) -> Path:
    t = np.arange(0, seconds, dt)
    cols = len(header.split(",")) - 1
    np.savetxt(path, np.c_[t, *[np.sin(2 * np.pi * 3 * t)] * cols], delimiter=",", header=header, comments="")
    return path


@pytest.mark.parametrize(
    ("header", "args", "needle"),
    [
        ("t,axle_front_acc", [], "no column 'axle_rear_acc'"),
        ("t,axle_front_acc [V],axle_rear_acc [V]", [], "is in 'V'"),
        ("time_ms,axle_front_acc,axle_rear_acc", [], "no time column"),
        ("t,axle_front_acc,axle_rear_acc", ["--channels", "wheel_speed"], "wheel_speed"),
        ("t,axle_front_acc,axle_rear_acc", ["--alpha", "1.5"], "--alpha"),
        ("t,axle_front_acc,axle_rear_acc", ["--band", "30", "5"], "band"),
        ("t,axle_front_acc,axle_rear_acc", ["--plant", "bogus_key=1"], "bogus_key"),
        ("t,axle_front_acc,axle_rear_acc", ["--plant", "with_bike=false"], "with_bike"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(
    tmp_path: Path, capsys, header: str, args: list[str], needle: str
) -> None:
    target = _target(tmp_path / "t.csv", header)
    assert main(["iterate", "--target", str(target), *args]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1, err


def test_short_or_missing_target(tmp_path: Path, capsys) -> None:
    assert main(["iterate", "--target", str(tmp_path / "none.csv")]) == 2
    assert "not found" in capsys.readouterr().err
    assert (
        main(["iterate", "--target", str(_target(tmp_path / "s.csv", "t,axle_front_acc,axle_rear_acc", 2.0))])
        == 2
    )
    assert "10..600 s" in capsys.readouterr().err
