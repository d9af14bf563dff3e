"""RoadLab server: the system of record (recordings, fits, references, rigs, runs, campaigns)."""
