"""Keeps numba's on-disk cache of the compiled loop honest when a module it calls into changes.

numba's `cache=True` keys a cached function on its OWN source file only. The closed-loop
kernel inlines code from the safety runtime, the controllers, the plant and their index
constants; after an edit to, say, `rig_worker/safety/runtime.py` the cached kernel would keep
running the old supervisor. `invalidate_if_sources_changed()` fingerprints every source file
the compiled loop depends on and, when the fingerprint differs from the one recorded next to
the cache, deletes the cached machine code of the loop's packages (plant, controllers, sim, and
link: the real-rig loop tick and the emulator's plant cycle) so numba recompiles them. Called from `rig_worker/plant/__init__.py` and
`rig_worker/controllers/__init__.py` (it lives outside both: controllers never import the
plant package), i.e. before any of their compiled functions (or the
kernel, which imports both) can have loaded a cache.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

_ROOT = Path(__file__).resolve().parent  # rig_worker/
_SOURCES = ("plant", "controllers", "sim", "safety", "link")  # packages whose source the loops compile in
_CACHED = ("plant", "controllers", "sim", "link")  # packages whose cache entries hold callers across files
_STAMP_NAME = "compiled-loop-sources.sha256"  # kept in the plant package's cache directory
# files of those packages with no compiled code in them: the tuned gains reach the loop as arrays
# (ControllerSpec.build), so re-tuning a preset must not cost a full recompile of the loop
_NOT_COMPILED = ("controllers/presets.py",)


def sources_fingerprint() -> str:
    """SHA-256 over the names and contents of the loop's source files."""
    h = hashlib.sha256()
    for pkg in _SOURCES:
        for path in sorted((_ROOT / pkg).glob("*.py")):
            if f"{pkg}/{path.name}" in _NOT_COMPILED:
                continue
            h.update(path.name.encode())
            h.update(path.read_bytes())
    return h.hexdigest()


def _cache_dir(pkg: str) -> Path:
    """Where numba keeps the cache of `pkg`: beside the source, or under NUMBA_CACHE_DIR when that
    is set (numba's user-provided locator: <dir>/<package>_<sha1 of the package path>)."""
    from numba import config

    pkg_dir = _ROOT / pkg
    custom = getattr(config, "CACHE_DIR", "")  # set from NUMBA_CACHE_DIR at import (untyped module)
    if custom:
        return Path(custom) / f"{pkg}_{hashlib.sha1(str(pkg_dir).encode()).hexdigest()}"
    return pkg_dir / "__pycache__"


def invalidate_if_sources_changed() -> bool:
    """Delete stale numba cache files of the loop's packages; True if it did."""
    try:
        current = sources_fingerprint()
        stamp = _cache_dir("plant") / _STAMP_NAME
        recorded = stamp.read_text().strip() if stamp.is_file() else ""
        if recorded == current:
            return False
        for pkg in _CACHED:
            for f in _cache_dir(pkg).glob("*.nb[ic]"):
                f.unlink(missing_ok=True)
        stamp.parent.mkdir(parents=True, exist_ok=True)
        stamp.write_text(current + "\n")
        return True
    except OSError:  # read-only install: numba falls back to compiling in memory anyway
        return False
