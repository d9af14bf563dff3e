"""`python -m roadlab_core.cli` (what the e2e harness and `scripts/` run) reports errors as the `roadlab` script does."""

from __future__ import annotations

import subprocess
import sys


def test_module_entry_point_gives_a_one_line_error_and_exit_2(tmp_path) -> None:  # type: ignore[no-untyped-def]
    missing = tmp_path / "nope.csv"
    proc = subprocess.run(
        [sys.executable, "-m", "roadlab_core.cli", "fit", str(missing)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"roadlab fit: error: no such file: {missing}"
    assert "Traceback" not in proc.stderr
