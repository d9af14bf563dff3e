"""RoadLab's pure core, shared by the server and the rig worker.

Signal numerics, fatigue, wire formats and the rig description: numpy/scipy (numba kernels,
rfcnt for rainflow counting) only. It never imports FastAPI, SQLAlchemy, `server` or
`rig_worker`; tests/test_architecture.py enforces it.
"""

__version__ = "0.1.0"  # the software version recorded with every run
