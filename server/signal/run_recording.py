"""The channels recorded during one run, as named arrays, and their compact binary transport.

Produced by the rig loop (simulated or real), uploaded by the worker, stored by the server,
and read by reports. Shapes: N loop ticks, 2 actuators (0 front, 1 rear), P parameter estimates.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field, fields

import numpy as np
from numpy.typing import NDArray

ACTUATORS = ("front", "rear")

# field name -> unit, for exports and reports
UNITS: dict[str, str] = {
    "t_s": "s",
    "ref_x_m": "m",
    "ref_v_m_s": "m/s",
    "ref_a_m_s2": "m/s^2",
    "x_m": "m",
    "p_a_pa": "Pa",
    "p_b_pa": "Pa",
    "u_v": "V",
    "theta": "1 (estimate / nominal)",
}


@dataclass(frozen=True)
class RunRecording:
    """Recorded channels of a run at the loop rate.

    t_s : (N,) s, loop tick times
    ref_x_m, ref_v_m_s, ref_a_m_s2 : (N, 2) the reference actually commanded (after any fade)
    x_m : (N, 2) measured actuator positions (what the controller saw)
    p_a_pa, p_b_pa : (N, 2) measured chamber pressures
    u_v : (N, 2) valve commands sent (after the supervisor)
    theta : (N, 2, P) normalised parameter estimates (estimate / nominal); P may be 0
    theta_names : names of the P estimates (e.g. "f1", "f2", "f3")
    theta_true : (2, P) true value / nominal for simulated rigs, NaN where unknown
    """

    t_s: NDArray[np.float64]
    ref_x_m: NDArray[np.float64]
    ref_v_m_s: NDArray[np.float64]
    ref_a_m_s2: NDArray[np.float64]
    x_m: NDArray[np.float64]
    p_a_pa: NDArray[np.float64]
    p_b_pa: NDArray[np.float64]
    u_v: NDArray[np.float64]
    theta: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2, 0)))
    theta_names: tuple[str, ...] = ()
    theta_true: NDArray[np.float64] = field(default_factory=lambda: np.zeros((2, 0)))

    def __post_init__(self) -> None:
        n = np.asarray(self.t_s).shape[0]
        for f in fields(self):
            if f.name in ("theta_names",):
                continue
            arr = np.asarray(getattr(self, f.name), dtype=np.float64)
            object.__setattr__(self, f.name, arr)
            if f.name in ("t_s",):
                continue
            if f.name == "theta_true":
                if arr.shape != (2, len(self.theta_names)):
                    raise ValueError(f"theta_true must have shape (2, {len(self.theta_names)})")
                continue
            if f.name == "theta" and arr.size == 0 and not self.theta_names:
                object.__setattr__(self, f.name, np.zeros((n, 2, 0)))
                continue
            if arr.shape[:2] != (n, 2):
                raise ValueError(f"{f.name} must have shape (N={n}, 2, ...), got {arr.shape}")
        object.__setattr__(self, "theta_names", tuple(self.theta_names))

    @property
    def n(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def error_m(self) -> NDArray[np.float64]:
        """Tracking error e = x_ref - x_meas, (N, 2) m."""
        return self.ref_x_m - self.x_m

    def to_npz_bytes(self) -> bytes:
        buf = io.BytesIO()
        arrays = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "theta_names"}
        np.savez_compressed(buf, theta_names=np.array(self.theta_names, dtype=str), **arrays)
        return buf.getvalue()

    @classmethod
    def from_npz_bytes(cls, data: bytes) -> RunRecording:
        """Parse an uploaded recording; raises ValueError with a reason on anything malformed."""
        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as z:
                kwargs = {f.name: z[f.name] for f in fields(cls) if f.name != "theta_names"}
                kwargs["theta_names"] = tuple(str(s) for s in z["theta_names"])
        except (OSError, KeyError, ValueError, EOFError) as exc:
            raise ValueError(f"not a valid run recording: {exc}") from None
        return cls(**kwargs)
