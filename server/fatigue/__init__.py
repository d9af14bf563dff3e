"""Fatigue damage of recordings, references and runs (the numerics are in roadlab_core.fatigue)."""
