"""Pure road-signal numerics (no web, no database): preprocessing, harmonic fits, references."""
