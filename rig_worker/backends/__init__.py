"""Rig backends: the small interface the worker drives (`RigBackend`) and its implementations."""

from rig_worker.backends.base import BackendUnavailable, RigBackend, RigSession, RunSpec, parse_rig_url

__all__ = ["BackendUnavailable", "RigBackend", "RigSession", "RunSpec", "parse_rig_url"]
