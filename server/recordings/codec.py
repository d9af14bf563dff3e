"""Compact binary encoding of channel samples: float32 (samples) / float64 (timestamps), byte-shuffled, zlib.

Byte shuffling (all first bytes, then all second bytes, ...) puts the slowly varying
exponent bytes together, which zlib compresses far better than interleaved floats.
"""

from __future__ import annotations

import zlib

import numpy as np

SAMPLES_ENCODING = "f4le-shuffle-zlib"
TIME_ENCODING = "f8le-shuffle-zlib"
ZLIB_LEVEL = 3  # speed over the last few percent of size
CHUNK_SAMPLES = 1 << 20  # samples per stored chunk row (4 MiB of float32 before compression)

_DTYPES: dict[str, np.dtype[np.floating]] = {
    SAMPLES_ENCODING: np.dtype("<f4"),
    TIME_ENCODING: np.dtype("<f8"),
}


def encode(values: np.ndarray, encoding: str) -> bytes:
    """(N,) float array -> compressed bytes in ``encoding``."""
    dtype = _DTYPES[encoding]
    arr = np.ascontiguousarray(values, dtype=dtype)
    shuffled = arr.view(np.uint8).reshape(-1, dtype.itemsize).T.copy()
    return zlib.compress(shuffled.tobytes(), ZLIB_LEVEL)


def decode(blob: bytes, encoding: str) -> np.ndarray:
    """Compressed bytes -> (N,) float64 array."""
    dtype = _DTYPES[encoding]
    raw = np.frombuffer(zlib.decompress(blob), dtype=np.uint8)
    unshuffled = raw.reshape(dtype.itemsize, -1).T.copy()
    return unshuffled.view(dtype).reshape(-1).astype(np.float64)
