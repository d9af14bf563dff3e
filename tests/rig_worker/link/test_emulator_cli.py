"""`roadlab rig-emulator` refuses bad input in one line; --plant takes the sim rig's keys, kinds and ranges."""

from __future__ import annotations

import pytest

from rig_worker.emulator_cli import parse_plant
from roadlab_core.cli import CliError, main


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--bind", "127.0.0.1"], "--bind must be HOST:PORT"),
        (["--bind", "127.0.0.1:0", "--loss", "1.5"], "--loss must be a probability"),
        (["--bind", "127.0.0.1:0", "--watchdog-ms", "0.5"], "--watchdog-ms must be in [2, 1000]"),
        (
            ["--bind", "127.0.0.1:0", "--plant", "valve_freq_hz=5000"],
            "plant.valve_freq_hz: must be in [10, 500]",
        ),
        (["--bind", "127.0.0.1:0", "--plant", "valve_freqhz=80"], "did you mean 'valve_freq_hz'"),
        (["--bind", "127.0.0.1:0", "--rt-priority", "0"], "--rt-priority must be in 1..99"),
    ],
)
def test_bad_input_exits_2_with_one_line(argv: list[str], message: str, capsys) -> None:
    assert main(["rig-emulator", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_plant_values_take_the_kind_of_their_parameter() -> None:
    plant = parse_plant(["io_delay_ticks=2", "with_bike=false", "coulomb_friction_n=600"])
    assert plant == {"io_delay_ticks": 2, "with_bike": False, "coulomb_friction_n": 600.0}
    with pytest.raises(CliError, match="io_delay_ticks: must be an integer"):
        parse_plant(["io_delay_ticks=1.5"])
