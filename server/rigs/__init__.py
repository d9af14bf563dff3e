"""Rigs: the simulated and physical road simulators runs execute on (geometry, limits, plant, link)."""
