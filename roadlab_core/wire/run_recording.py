"""The channels recorded during one run, as named arrays, and their compact binary transport.

Produced by the rig loop (simulated or real), uploaded by the worker, stored by the server,
and read by reports. Shapes: N loop ticks, 2 actuators (0 front, 1 rear), P parameter estimates.
"""

from __future__ import annotations

import io
import zipfile
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from roadlab_core.errors import TooLarge

ACTUATORS = ("front", "rear")

# By default a recording may declare at most this much array data in total, as float64 after
# decompression (the server passes its ROADLAB_MAX_DECODED_BYTES for uploads).
MAX_DECODED_BYTES = 2 * 1024**3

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
    "response": "per channel: response_units",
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
    response : (N, C) response channels of the rig and the specimen (e.g. wheel-pan and bike
        accelerometers), in SI units; C may be 0. Generic, one column per channel: a physical rig's
        link channels (docs/rig-link.md) or a simulated rig's computed responses
    response_names : names of the C response channels (unique, e.g. "wheel_pan_front_acc")
    response_units : their units (C strings, e.g. "m/s^2")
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
    response: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 0)))
    response_names: tuple[str, ...] = ()
    response_units: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        """Validate shapes and the time base: anything malformed raises ValueError with the reason."""
        t = _numeric("t_s", self.t_s)
        if t.ndim != 1:  # empty is fine: a run refused in pre-flight recorded nothing
            raise ValueError(f"t_s must be a 1-D array, got shape {t.shape}")
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise ValueError("t_s must be finite and strictly increasing")
        object.__setattr__(self, "t_s", t)
        n = t.size
        names = self.theta_names
        if isinstance(names, str) or not all(isinstance(x, str) for x in names):
            raise ValueError("theta_names must be a sequence of strings")
        object.__setattr__(self, "theta_names", tuple(names))
        for label in ("response_names", "response_units"):
            values = getattr(self, label)
            if isinstance(values, str) or not all(isinstance(x, str) for x in values):
                raise ValueError(f"{label} must be a sequence of strings")
            object.__setattr__(self, label, tuple(values))
        c = len(self.response_names)
        if len(self.response_units) != c:
            raise ValueError(
                f"response_units must give one unit per response channel ({c}), got {len(self.response_units)}"
            )
        if len(set(self.response_names)) != c or not all(name.strip() for name in self.response_names):
            raise ValueError("response_names must be unique, non-blank names")
        response = _numeric("response", self.response)
        if response.size == 0 and c == 0:
            response = np.zeros((n, 0))
        if response.shape != (n, c):
            raise ValueError(f"response must have shape {(n, c)}, got {response.shape}")
        object.__setattr__(self, "response", response)
        p = len(self.theta_names)
        theta = self.theta if np.size(self.theta) or p else np.zeros((n, 2, 0))
        expected = {name: (n, 2) for name in _CHANNELS} | {"theta": (n, 2, p), "theta_true": (2, p)}
        for name, shape in expected.items():
            arr = _numeric(name, theta if name == "theta" else getattr(self, name))
            if arr.shape != shape:
                raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
            object.__setattr__(self, name, arr)

    @property
    def n(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def error_m(self) -> NDArray[np.float64]:
        """Tracking error e = x_ref - x_meas, (N, 2) m."""
        return self.ref_x_m - self.x_m

    def response_channel(self, name: str) -> NDArray[np.float64]:
        """(N,) one response channel by name; KeyError naming the channels there are."""
        if name not in self.response_names:
            raise KeyError(
                f"no response channel {name!r} (recorded: {', '.join(self.response_names) or 'none'})"
            )
        return self.response[:, self.response_names.index(name)]

    def to_npz_bytes(self) -> bytes:
        buf = io.BytesIO()
        arrays: dict[str, Any] = {f.name: getattr(self, f.name) for f in fields(self) if f.name not in _NAMES}
        arrays.update({name: np.array(getattr(self, name), dtype=str) for name in _NAMES})
        np.savez_compressed(buf, **arrays)
        return buf.getvalue()

    @classmethod
    def from_npz_bytes(cls, data: bytes, max_decoded_bytes: int = MAX_DECODED_BYTES) -> RunRecording:
        """Parse an uploaded recording; raises ValueError with a reason on anything malformed.

        Array headers are checked against the archive before any array is read, so a member
        that promises terabytes is refused instead of allocated, and the arrays' total as float64
        must stay within `max_decoded_bytes` (TooLarge, a ValueError, otherwise). The response
        arrays are optional (recordings from before they existed have none).
        """
        try:
            _check_declared_sizes(data, max_decoded_bytes)
            with np.load(io.BytesIO(data), allow_pickle=False) as z:
                missing = [f.name for f in fields(cls) if f.name not in z.files and f.name not in _OPTIONAL]
                if missing:
                    raise ValueError(f"missing arrays: {', '.join(missing)}")
                kwargs = {
                    f.name: z[f.name] for f in fields(cls) if f.name not in _NAMES and f.name in z.files
                }
                names = {name: z[name] for name in _NAMES if name in z.files}
        except (OSError, KeyError, EOFError, zipfile.BadZipFile, TypeError) as exc:
            raise ValueError(f"not a valid run recording: {exc}") from None
        for name, values in names.items():
            if values.ndim != 1 or (values.size and values.dtype.kind not in "US"):
                raise ValueError(f"{name} must be a 1-D array of strings")
        if ("response" in kwargs) != ("response_names" in names) or ("response_names" in names) != (
            "response_units" in names
        ):
            raise ValueError("response, response_names and response_units come together")
        texts: dict[str, Any] = {name: tuple(str(s) for s in values) for name, values in names.items()}
        return cls(**texts, **kwargs)


_NAMES = ("theta_names", "response_names", "response_units")  # string arrays in the archive
_OPTIONAL = ("response", "response_names", "response_units")
_CHANNELS = ("ref_x_m", "ref_v_m_s", "ref_a_m_s2", "x_m", "p_a_pa", "p_b_pa", "u_v")


def _numeric(name: str, value: object) -> NDArray[np.float64]:
    arr = np.asarray(value)
    if arr.dtype.kind not in "fiu":
        raise ValueError(f"{name} must be real numbers, got dtype {arr.dtype}")
    return arr.astype(np.float64, copy=False)


def _check_declared_sizes(data: bytes, max_decoded_bytes: int) -> None:
    """Refuse archives whose .npy headers declare more data than they hold or than we accept."""
    total = 0
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        for info in archive.infolist():
            with archive.open(info) as member:
                version = np.lib.format.read_magic(member)
                if version == (1, 0):
                    shape, _, dtype = np.lib.format.read_array_header_1_0(member)
                else:
                    shape, _, dtype = np.lib.format.read_array_header_2_0(member)
            declared = int(np.prod(shape, dtype=object)) * dtype.itemsize
            if declared > info.file_size:
                raise ValueError(
                    f"{info.filename}: header declares {declared} bytes, the archive holds {info.file_size}"
                )
            total += int(np.prod(shape, dtype=object)) * max(dtype.itemsize, 8)  # read as float64
            if total > max_decoded_bytes:
                raise TooLarge(
                    f"its arrays decode to more than {max_decoded_bytes / 2**20:,.0f} MiB as float64"
                    " (the decoded-size limit, ROADLAB_MAX_DECODED_BYTES on a server)"
                )
