"""Running tracking metrics of the run in flight (live view, progress, the result's live_metrics)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


class RunningMetrics:
    """Running tracking metrics per actuator from chunk windows: RMSE, max |e|, u_rms."""

    def __init__(self) -> None:
        self.n = 0
        self.sum_e2 = np.zeros(2)
        self.sum_u2 = np.zeros(2)
        self.max_e = np.zeros(2)

    def add(self, window: dict[str, np.ndarray]) -> None:
        e = window["ref_x_m"] - window["x_m"]
        u = window["u_v"]
        finite = np.isfinite(e).all(axis=1) & np.isfinite(u).all(axis=1)
        e, u = e[finite], u[finite]
        if e.shape[0] == 0:
            return
        self.n += e.shape[0]
        self.sum_e2 += np.sum(e * e, axis=0)
        self.sum_u2 += np.sum(u * u, axis=0)
        self.max_e = np.maximum(self.max_e, np.max(np.abs(e), axis=0))

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for i, name in enumerate(("front", "rear")):
            n = max(self.n, 1)
            out[name] = {
                "rmse_m": float(math.sqrt(self.sum_e2[i] / n)),
                "max_error_m": float(self.max_e[i]),
                "u_rms_v": float(math.sqrt(self.sum_u2[i] / n)),
            }
        return out
