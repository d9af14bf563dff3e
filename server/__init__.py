"""RoadLab server: the system of record (recordings, fits, references, rigs, runs, campaigns)."""

__version__ = "0.1.0"
