"""Imported by the jobs' forkserver (JobRunner's set_forkserver_preload), and nowhere else: loads the
numba kernels of the fits and references once, so that every job and upload process forked from the
forkserver inherits their machine code.

numba loads a compiled function lazily, on its first call in a process, from its disk cache (or
compiles it on a machine's first start). Without this every fit and reference job paid that load
itself, in its own fresh process: measured on the loaded 2-core machine, a fit job took 2.4 s and a
reference job 4.0 s, with the kernels preloaded 0.7 s and 2.4 s.

The tiny inputs below take the same code paths (and argument types, so the same cached
specialisations) as a real fit and reference. A failure here only costs the speed-up: the
forkserver goes on and each job loads the kernels itself.
"""

from __future__ import annotations

import logging

import numpy as np

from roadlab_core.signal.harmonic import HarmonicSeries
from roadlab_core.signal.harmonic_fit import fit_harmonics
from roadlab_core.signal.source_eval import grid_derivatives

log = logging.getLogger("roadlab.jobs")


def load_kernels() -> None:
    """Call each kernel once: the estimated harmonic fit (DTFT projections) and the reference grid."""
    t_s = np.arange(512) / 256.0
    y = np.cos(2 * np.pi * 3.0 * t_s) + 0.5 * np.sin(2 * np.pi * 7.0 * t_s)
    fit_harmonics(t_s, y, 2)
    series = HarmonicSeries(np.array([3.0]), np.array([1.0]), np.array([0.0]))
    grid_derivatives(series, 0.0, 1e-3, 0, 8)


try:
    load_kernels()
except Exception:  # never stop the forkserver: the jobs then load the kernels themselves
    log.exception("preloading the numba kernels for the jobs")
