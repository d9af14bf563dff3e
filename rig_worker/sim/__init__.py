"""Closed-loop simulation of the rig: compiled kernel and resumable session."""

from rig_worker.sim.session import (
    SimulatedRigSession,
    SimulationChunk,
    SimulationResult,
    default_limits,
    simulate,
)

__all__ = ["SimulatedRigSession", "SimulationChunk", "SimulationResult", "default_limits", "simulate"]
