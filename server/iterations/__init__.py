"""Drive iterations: a response target replicated on a rig, each drive a queued run (docs/drive-iteration.md)."""
