"""Rig position controllers: adaptive backstepping (paper Eq. 8-16, extended), fixed backstepping, PID + velocity feed-forward."""

from rig_worker.numba_cache import invalidate_if_sources_changed

invalidate_if_sources_changed()  # see rig_worker.numba_cache
