"""Uploads are bounded by what they DECODE to, not by what was sent (issue 15): every reader counts
the values a file declares (MAT structs and cells by their real element count, MDF4 DZ blocks by
their inflated length, npz members by their headers, CSV rows x columns as they arrive) against
ROADLAB_MAX_DECODED_BYTES before decoding, and the peak resident memory of reading such a file
stays a small multiple of that cap.

Each file is read in a fresh Python process that has imported every reader first; its peak RSS
growth is VmHWM - VmRSS from /proc/self/status after resetting the peak (clear_refs 5).
"""

from __future__ import annotations

import io
import json
import os
import struct
import subprocess
import sys
import zipfile
import zlib
from pathlib import Path

import numpy as np
import scipy.io

ROOT = Path(__file__).resolve().parents[3]
CAP = 16 * 2**20  # the decoded-size cap these tests configure [bytes]
# "a small multiple of the cap", plus the reader's fixed working buffers (1 Mi characters of CSV text
# per parse step) for a file that is accepted
GROWTH_LIMIT = 4 * CAP + 16 * 2**20


_CHILD = r"""
import json, sys
import asammdf, scipy.io  # noqa: F401  (imported before the baseline, like a running server)
from roadlab_core.wire.run_recording import RunRecording
from server.errors import DomainError
from server.recordings.readers import read_recording
from server.recordings.readers import csv_reader, mat_reader, mdf4_reader  # noqa: F401

def status(key):
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(key + ":"):
                return int(line.split()[1]) * 1024

kind, path = sys.argv[1], sys.argv[2]
with open("/proc/self/clear_refs", "w") as fh:
    fh.write("5")  # the peak (VmHWM) starts again from here
base = status("VmRSS")
try:
    if kind == "npz":
        with open(path, "rb") as fh:
            RunRecording.from_npz_bytes(fh.read(), int(sys.argv[3]))
    else:
        read_recording(path, path, sample_rate_hz=1000.0)
    out = {"status": 200, "detail": None}
except DomainError as exc:
    out = {"status": exc.status_code, "detail": str(exc.detail)}
except ValueError as exc:
    out = {"status": 413 if type(exc).__name__ == "TooLarge" else 422, "detail": str(exc)}
out["growth"] = status("VmHWM") - base
print(json.dumps(out))
"""


def _read_in_child(kind: str, path: Path) -> dict[str, object]:
    env = {**os.environ, "ROADLAB_MAX_DECODED_BYTES": str(CAP), "PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        [sys.executable, "-c", _CHILD, kind, str(path), str(CAP)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def _mat(path: Path, variables: dict[str, object], compress: bool = True) -> Path:
    scipy.io.savemat(path, variables, do_compression=compress)
    return path


def _struct_declaring(path: Path, values: tuple[int, int]) -> Path:
    """An uncompressed v5 file whose struct field declares `values` dims (but holds 100 doubles):
    the old size check counted the struct as one value."""
    buf = io.BytesIO()
    scipy.io.savemat(buf, {"s": {"a": np.zeros((10, 10))}, "fs": 100.0}, do_compression=False)
    pattern = struct.pack("<IIii", 5, 8, 10, 10)  # miINT32, 8 bytes, dims (10, 10)
    assert buf.getvalue().count(pattern) == 1
    path.write_bytes(buf.getvalue().replace(pattern, struct.pack("<IIii", 5, 8, *values)))
    return path


def _mdf(path: Path, n: int) -> Path:
    from asammdf import MDF, Signal

    mdf = MDF(version="4.10")
    mdf.append([Signal(np.zeros(n), np.arange(n) / 1000.0, name="az", unit="m/s^2")])
    mdf.save(path, compression=2)  # DZ blocks (deflate + transposition)
    return path


def _mdf_lying_dz(path: Path, inflated_mib: int) -> Path:
    """A small valid MDF4 (1000 samples in one DZ block), its data link pointing at an appended DZ
    block that states the original block's length but deflates `inflated_mib` MiB of zeros."""
    from asammdf import MDF, Signal

    mdf = MDF(version="4.10")
    mdf.append([Signal(np.sin(np.arange(1000) / 10.0), np.arange(1000) / 1000.0, name="az", unit="m/s^2")])
    mdf.save(path, compression=1, overwrite=True)  # one deflated DZ block
    with MDF(path) as opened:
        (info,) = opened.groups[0].data_blocks
        payload_at, stated = info.address, info.original_size
    raw = bytearray(path.read_bytes())
    start = payload_at - 48  # the DZ block's header: id, reserved, length, link count, 24 bytes of fields
    assert raw[start : start + 4] == b"##DZ"
    deflate = zlib.compressobj(9)
    zeros = bytes(2**20)
    payload = b"".join(deflate.compress(zeros) for _ in range(inflated_mib)) + deflate.flush()
    raw += bytes(-len(raw) % 8)
    new_at = len(raw)
    raw += b"##DZ" + bytes(4) + struct.pack("<QQ", 48 + len(payload), 0)
    raw += b"DT" + bytes(2) + struct.pack("<IQQ", 0, stated, len(payload)) + payload
    link = struct.pack("<Q", start)
    assert raw.count(link) == 1  # the data group's link to its data block
    path.write_bytes(bytes(raw.replace(link, struct.pack("<Q", new_at))))
    return path


def _npz_bomb(path: Path, n: int) -> Path:
    """A run-result npz whose t_s member inflates from a few KB to n float64 zeros."""
    member = io.BytesIO()
    np.save(member, np.zeros(n))
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("t_s.npy", member.getvalue())
    return path


def test_refused_before_decoding_and_memory_stays_bounded(tmp_path: Path) -> None:
    cases = {
        "MAT, 128 MiB of compressed zeros": (
            "recording",
            _mat(tmp_path / "zeros.mat", {"z": np.zeros(2**27, np.uint8), "fs": 100.0}),
        ),
        "MAT, 6.4 GiB declared inside a struct": (
            "recording",
            _struct_declaring(tmp_path / "struct.mat", (100_000, 8600)),
        ),
        "MDF4, compressed DZ blocks of 4M samples": ("recording", _mdf(tmp_path / "dz.mf4", 4_000_000)),
        "npz run result, 8M float64 zeros deflated": ("npz", _npz_bomb(tmp_path / "result.npz", 8_000_000)),
        "CSV, 25M rows of 1 and 0": ("recording", tmp_path / "rows.csv"),
    }
    (tmp_path / "rows.csv").write_bytes(b"1\n0\n" * 12_500_000)  # 50 MB, 200 MB decoded
    for name, (kind, path) in cases.items():
        got = _read_in_child(kind, path)
        assert got["status"] == 413, (name, got)
        assert "ROADLAB_MAX_DECODED_BYTES" in str(got["detail"]), (name, got)
        assert int(got["growth"]) < GROWTH_LIMIT, (name, got["growth"] / 2**20)  # type: ignore[operator]


def test_a_dz_block_inflating_past_what_it_states_is_refused_with_bounded_memory(tmp_path: Path) -> None:
    """It states 16 kB (the declared-size check passes) and inflates to 128 MiB: refused while
    inflating, never held whole (asammdf alone took 340 MB for 256 MiB)."""
    path = _mdf_lying_dz(tmp_path / "lying.mf4", 128)
    assert path.stat().st_size < 200_000
    got = _read_in_child("recording", path)
    assert got["status"] == 422, got
    assert "inflates to more than the 16,000 bytes it states" in str(got["detail"]), got
    assert int(got["growth"]) < GROWTH_LIMIT, got["growth"] / 2**20  # type: ignore[operator]


def test_files_within_the_cap_are_read_with_bounded_memory(tmp_path: Path) -> None:
    rows = int(CAP * 0.9) // (8 * 2)  # two columns, 90 % of the cap
    t = np.arange(rows) / 1000.0
    csv = tmp_path / "ok.csv"
    csv.write_text("t,az\n" + "\n".join(f"{a:.3f},{b:.4f}" for a, b in zip(t, np.sin(t), strict=True)))
    mat = _mat(tmp_path / "ok.mat", {"s": {"az": np.sin(t[: rows // 2])}, "fs": 1000.0})
    for path in (csv, mat):
        got = _read_in_child("recording", path)
        assert got["status"] == 200, got
        assert int(got["growth"]) < GROWTH_LIMIT, (path.name, got["growth"] / 2**20)  # type: ignore[operator]
