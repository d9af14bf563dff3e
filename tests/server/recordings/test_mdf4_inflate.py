"""Bounded inflation of MDF4 DZ blocks (server/recordings/readers/mdf4_inflate.py)."""

from __future__ import annotations

import zlib

import lz4.frame
import pytest
import zstandard

from server.errors import TooLarge
from server.recordings.readers.mdf4_inflate import PIECE_BYTES, inflated_size, inflation_limit

DATA = bytes(range(256)) * 20_000  # 5.1 MB, several pieces


@pytest.mark.parametrize(
    ("kind", "compress"),
    [("deflate", zlib.compress), ("lz4", lz4.frame.compress), ("zstd", zstandard.ZstdCompressor().compress)],
)
def test_counts_what_the_library_inflates_and_stops_past_the_limit(kind, compress) -> None:
    packed = compress(DATA)
    assert inflated_size(packed, kind, 10 * len(DATA)) == len(DATA)
    assert len(DATA) // 2 < inflated_size(packed, kind, len(DATA) // 2) <= len(DATA) // 2 + PIECE_BYTES


def test_asammdfs_inflaters_are_bounded_inside_the_limit_only() -> None:
    from asammdf.blocks.utils import DECOMPRESS_FUNC_MAP

    packed = zlib.compress(bytes(8 * 2**20))
    with inflation_limit(2**20) as inflation:
        with pytest.raises(TooLarge, match="ROADLAB_MAX_DECODED_BYTES"):
            DECOMPRESS_FUNC_MAP[1](packed)
        assert inflation.exceeded
        assert DECOMPRESS_FUNC_MAP[1](zlib.compress(DATA[:1000])) == DATA[:1000]
    assert DECOMPRESS_FUNC_MAP[1](packed) == bytes(8 * 2**20)  # outside: asammdf's own behaviour
