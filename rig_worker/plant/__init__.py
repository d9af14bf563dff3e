"""Simulated servo-hydraulic two-actuator rig with a pitch-plane motorcycle on it."""
