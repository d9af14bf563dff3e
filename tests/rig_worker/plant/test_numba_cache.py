"""The compiled loop's cache is dropped when a source it inlines changes, wherever numba keeps it."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest
from numba import config

from rig_worker import numba_cache


@pytest.mark.parametrize("custom_dir", [False, True], ids=["beside-source", "NUMBA_CACHE_DIR"])
def test_stale_entries_are_deleted_where_numba_reads_them(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, custom_dir: bool
) -> None:
    root = tmp_path / "rig_worker"
    for pkg in ("plant", "controllers", "sim", "safety"):
        (root / pkg).mkdir(parents=True)
        (root / pkg / "mod.py").write_text("x = 1\n")
    monkeypatch.setattr(numba_cache, "_ROOT", root)
    monkeypatch.setattr(config, "CACHE_DIR", str(tmp_path / "numba-cache") if custom_dir else "")
    controllers = root / "controllers"
    # numba's user-provided locator: <dir>/<package>_<sha1 of the package directory>
    where = (
        tmp_path / "numba-cache" / f"controllers_{hashlib.sha1(str(controllers).encode()).hexdigest()}"
        if custom_dir
        else controllers / "__pycache__"
    )
    where.mkdir(parents=True)
    entry = where / "backstepping._step-1.py311.nbi"

    entry.write_text("compiled")
    assert numba_cache.invalidate_if_sources_changed()  # no stamp yet: everything is stale
    assert not entry.exists()

    entry.write_text("compiled")
    assert not numba_cache.invalidate_if_sources_changed()  # sources unchanged: cache kept
    assert entry.exists()

    (root / "safety" / "mod.py").write_text("x = 2\n")  # an inlined dependency changed
    assert numba_cache.invalidate_if_sources_changed()
    assert not entry.exists()


def test_a_preset_edit_keeps_the_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """controllers/presets.py holds data only (gains reach the loop as arrays): re-tuning is no recompile."""
    root = tmp_path / "rig_worker"
    for pkg in ("plant", "controllers", "sim", "safety"):
        (root / pkg).mkdir(parents=True)
        (root / pkg / "mod.py").write_text("x = 1\n")
    (root / "controllers" / "presets.py").write_text("K = 1.0\n")
    monkeypatch.setattr(numba_cache, "_ROOT", root)
    monkeypatch.setattr(config, "CACHE_DIR", "")
    numba_cache.invalidate_if_sources_changed()
    (root / "controllers" / "presets.py").write_text("K = 2.0\n")
    assert not numba_cache.invalidate_if_sources_changed()
    (root / "controllers" / "mod.py").write_text("x = 2\n")
    assert numba_cache.invalidate_if_sources_changed()


def test_the_files_left_out_of_the_fingerprint_compile_nothing() -> None:
    for name in numba_cache._NOT_COMPILED:
        source = (numba_cache._ROOT / name).read_text()
        assert "numba" not in source and "njit" not in source, name
