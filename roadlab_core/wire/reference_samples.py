"""A reference sampled at the loop rate, and its npz transport (server -> worker).

`GET /api/references/{id}/samples?format=npz` writes it with `to_npz_bytes`; the worker reads
it with `from_npz_bytes`, which refuses a malformed file with the reason.
"""

from __future__ import annotations

import io
import math
import zipfile
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from roadlab_core.errors import InvalidInput


@dataclass(frozen=True)
class ReferenceSamples:
    """A reference sampled at a loop rate.

    t_s : (N,) s, reference time (0 = start of the fade-in)
    x_m, v_m_s, a_m_s2, j_m_s3 : (N, 2) position [m, actuator coordinate], velocity, acceleration,
        jerk; columns front, rear
    """

    t_s: NDArray[np.float64]
    x_m: NDArray[np.float64]
    v_m_s: NDArray[np.float64]
    a_m_s2: NDArray[np.float64]
    j_m_s3: NDArray[np.float64]

    FIELDS: ClassVar[tuple[str, ...]] = ("t_s", "x_m", "v_m_s", "a_m_s2", "j_m_s3")

    @property
    def n(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0])

    @property
    def rate_hz(self) -> float:
        return float(1.0 / np.median(np.diff(self.t_s))) if self.t_s.size > 1 else math.nan

    def per_tick(self) -> NDArray[np.float64]:
        """(N, 2, 4): per tick and actuator x, v, a, jerk (the layout the loop reads per tick)."""
        return np.stack([self.x_m, self.v_m_s, self.a_m_s2, self.j_m_s3], axis=-1)

    def to_npz_bytes(self) -> bytes:
        buf = io.BytesIO()
        np.savez(buf, **{name: getattr(self, name) for name in self.FIELDS})
        return buf.getvalue()

    @classmethod
    def from_npz_bytes(cls, data: bytes) -> ReferenceSamples:
        """Parse the npz transport; InvalidInput (a ValueError) with the reason if malformed."""
        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as z:
                arrays = {k: np.asarray(z[k], dtype=np.float64) for k in cls.FIELDS}
        except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise InvalidInput(f"not a valid reference sample file: {exc}") from None
        n = arrays["t_s"].shape[0] if arrays["t_s"].ndim == 1 else -1
        if n < 2:
            raise InvalidInput("reference t_s must be a 1-D array of at least 2 samples")
        for k in cls.FIELDS[1:]:
            if arrays[k].shape != (n, 2):
                raise InvalidInput(f"reference {k} must have shape ({n}, 2), got {arrays[k].shape}")
        return cls(**arrays)
