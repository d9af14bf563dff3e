"""Closed-loop simulation of the rig: compiled kernel and resumable session."""
