"""Simulated servo-hydraulic two-actuator rig with a pitch-plane motorcycle on it."""

from rig_worker.numba_cache import invalidate_if_sources_changed

invalidate_if_sources_changed()  # numba keys caches on one file only: drop them when a dependency changed
