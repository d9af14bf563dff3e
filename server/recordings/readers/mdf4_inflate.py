"""Bounded inflation of MDF4's compressed (DZ) blocks: a block may not inflate to more than it states.

`mdf4_reader` checks the sizes a file's DZ blocks state against ROADLAB_MAX_DECODED_BYTES, but
asammdf inflates a block whole without looking at its stated size, so a block stating 16 kB whose
deflate stream holds 256 MiB of zeros (a 270 kB file) took 340 MB to read. Two bounds:

- `check_stated_sizes`: before any sample is read, every compressed block of the file is inflated
  in 1 MiB pieces that are counted and dropped (memory: one piece) and refused (422) when it yields
  more than it states, so what asammdf inflates afterwards is what was checked;
- `inflation_limit`: while active in a thread, every inflation asammdf does there (also while it
  opens and sorts an unsorted file, before the check can run) yields at most `limit_bytes` and
  is refused (413) past it, not allocated first.
"""

from __future__ import annotations

import contextlib
import threading
import zlib
from collections.abc import Callable, Iterator
from typing import IO, Any

from server.errors import BadInput, TooLarge, decoded_too_large

PIECE_BYTES = 1 << 20
_DEFLATE, _LZ4, _ZSTD = "deflate", "lz4", "zstd"
# asammdf's block types (v4_constants.DZ_BLOCK_*): 1/2 deflate (plain/transposed), 3/4 LZ4, 5/6 zstd
_KIND_OF_BLOCK_TYPE = {1: _DEFLATE, 2: _DEFLATE, 3: _LZ4, 4: _LZ4, 5: _ZSTD, 6: _ZSTD}


def _pieces(compressed: bytes, kind: str) -> Iterator[bytes]:
    """The inflated stream in pieces of at most PIECE_BYTES (stops at the end of the stream or
    when the input runs out)."""
    if kind == _DEFLATE:
        d = zlib.decompressobj()
        data = compressed
        while True:
            out = d.decompress(data, PIECE_BYTES)
            if out:
                yield out
            data = d.unconsumed_tail
            if d.eof or not (data or out):
                return
    elif kind == _LZ4:
        import lz4.frame

        f = lz4.frame.LZ4FrameDecompressor()
        data = compressed
        while True:
            out = f.decompress(data, max_length=PIECE_BYTES)
            data = b""
            if out:
                yield out
            if f.eof or (not out and f.needs_input):
                return
    else:
        import zstandard

        reader = zstandard.ZstdDecompressor().stream_reader(compressed)
        while out := reader.read(PIECE_BYTES):
            yield out


def inflated_size(compressed: bytes, kind: str, limit_bytes: int) -> int:
    """What `compressed` inflates to, counted up to just past `limit_bytes` (then it stops)."""
    total = 0
    for piece in _pieces(compressed, kind):
        total += len(piece)
        if total > limit_bytes:
            break
    return total


def _block_infos(group: Any) -> Iterator[Any]:
    """Every block asammdf will inflate for a group: data, invalidation and signal data (VLSD)."""
    for info in getattr(group, "data_blocks", None) or []:
        yield info
        if getattr(info, "invalidation_block", None) is not None:
            yield info.invalidation_block
    for entry in getattr(group, "signal_data", None) or []:
        if isinstance(entry, tuple):  # (blocks read so far, the rest): asammdf's lazily read form
            entry = entry[0]
        yield from entry or []


def check_stated_sizes(mdf: Any, fh: IO[bytes]) -> None:
    """Refuse (422) a file with a compressed block that inflates to more than it states."""
    seen: set[int] = set()
    position = fh.tell()
    try:
        for group in mdf.groups:
            for info in _block_infos(group):
                kind = _KIND_OF_BLOCK_TYPE.get(int(getattr(info, "block_type", 0) or 0))
                if kind is None or info.address in seen:  # not compressed, or checked already
                    continue
                seen.add(info.address)
                stated = int(info.original_size or 0)
                fh.seek(info.address)
                got = inflated_size(fh.read(int(info.compressed_size or 0)), kind, stated)
                if got > stated:
                    raise BadInput(
                        f"the MDF file's compressed block at byte {info.address:#x} inflates to more than"
                        f" the {stated:,} bytes it states (a corrupt or crafted file)"
                    )
    finally:
        fh.seek(position)


# ---- asammdf's own inflations, bounded per thread -------------------------------------------------
_local = threading.local()
_installed = False
_install_lock = threading.Lock()


def _bounded(kind: str, unbounded: Callable[..., bytes]) -> Callable[..., bytes]:
    def inflate(data: Any, *args: Any, **kwargs: Any) -> bytes:
        limit = getattr(_local, "limit_bytes", None)
        if limit is None:  # not inside `inflation_limit`: asammdf's own behaviour
            return unbounded(data, *args, **kwargs)
        out = bytearray()
        for piece in _pieces(bytes(data), kind):
            out += piece
            if len(out) > limit:
                _local.exceeded = True
                raise TooLarge(decoded_too_large("a compressed block of the MDF file", len(out), limit))
        return bytes(out)

    return inflate


def _install() -> None:
    """Put the bounded inflaters where asammdf looks them up (once per process)."""
    global _installed
    with _install_lock:
        if _installed:
            return
        from asammdf.blocks import utils, v4_blocks

        for block_type, kind in _KIND_OF_BLOCK_TYPE.items():
            utils.DECOMPRESS_FUNC_MAP[block_type] = _bounded(kind, utils.DECOMPRESS_FUNC_MAP[block_type])
        v4_blocks.decompress = _bounded(_DEFLATE, v4_blocks.decompress)  # type: ignore[assignment]
        v4_blocks.lz_decompress = _bounded(_LZ4, v4_blocks.lz_decompress)
        v4_blocks.zstd_decompress = _bounded(_ZSTD, v4_blocks.zstd_decompress)
        _installed = True


class Inflation:
    """What `inflation_limit` yields: `exceeded` is True once an inflation was refused (asammdf
    catches exceptions broadly, so the reader asks this rather than relying on the TooLarge)."""

    @property
    def exceeded(self) -> bool:
        return bool(getattr(_local, "exceeded", False))


@contextlib.contextmanager
def inflation_limit(limit_bytes: int) -> Iterator[Inflation]:
    _install()
    previous = getattr(_local, "limit_bytes", None), getattr(_local, "exceeded", False)
    _local.limit_bytes, _local.exceeded = limit_bytes, False
    try:
        yield Inflation()
    finally:
        _local.limit_bytes, _local.exceeded = previous
