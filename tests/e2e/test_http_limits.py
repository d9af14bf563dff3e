"""HTTP-layer limits of `roadlab serve` (issue 15): a huge header line is refused at once, a client
that trickles its request head or pauses its body is cut off, a chunked upload is refused as soon as
it passes the upload cap, and the server keeps answering."""

from __future__ import annotations

import select
import socket
import time
from collections.abc import Iterator

import httpx
import pytest

from tests.e2e.harness import ServerProcess

UPLOAD_CAP = 1 << 20  # bytes


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServerProcess]:
    srv = ServerProcess(
        tmp_path_factory.mktemp("limits"),
        env_extra={
            "ROADLAB_HEADER_TIMEOUT_S": "1.0",
            "ROADLAB_BODY_IDLE_TIMEOUT_S": "1.0",
            "ROADLAB_MAX_UPLOAD_BYTES": str(UPLOAD_CAP),
        },
    )
    srv.start()
    yield srv
    srv.stop()


def _connect(server: ServerProcess) -> socket.socket:
    sock = socket.create_connection(("127.0.0.1", server.port), timeout=10)
    return sock


def _read_all(sock: socket.socket, timeout_s: float) -> bytes:
    sock.settimeout(timeout_s)
    chunks = []
    try:
        while chunk := sock.recv(65536):
            chunks.append(chunk)
    except (TimeoutError, ConnectionResetError, BrokenPipeError):
        pass
    return b"".join(chunks)


def test_a_huge_header_line_is_refused_quickly(server: ServerProcess) -> None:
    sock = _connect(server)
    started = time.monotonic()
    sock.sendall(b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Big: ")
    try:
        for _ in range(64):  # up to 4 MiB; the server stops reading after 64 KiB
            sock.sendall(b"a" * 65536)
    except (BrokenPipeError, ConnectionResetError):
        pass
    answer = _read_all(sock, 5.0)
    sock.close()
    assert time.monotonic() - started < 5.0
    assert answer == b"" or answer.split(b" ", 2)[1] in (b"400", b"431"), answer[:200]
    assert httpx.get(f"{server.url}/api/health", timeout=5).status_code == 200


def test_a_client_trickling_its_headers_is_disconnected(server: ServerProcess) -> None:
    sock = _connect(server)
    sock.sendall(b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\n")
    started = time.monotonic()
    closed_after = None
    sock.settimeout(0.2)
    while time.monotonic() - started < 6.0:
        try:
            sock.sendall(b"X-Slow: 1\r\n")  # one header line every 0.2 s, never the blank line
            if sock.recv(1) == b"":
                closed_after = time.monotonic() - started
                break
        except TimeoutError:
            continue
        except (BrokenPipeError, ConnectionResetError):
            closed_after = time.monotonic() - started
            break
    sock.close()
    assert closed_after is not None and closed_after < 3.0, closed_after
    assert httpx.get(f"{server.url}/api/health", timeout=5).status_code == 200


def test_a_paused_body_gets_408(server: ServerProcess) -> None:
    token = server.create_admin().encode()  # signed in: an anonymous body is refused (401) before it is read
    sock = _connect(server)
    sock.sendall(
        b"POST /api/rigs HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
        b"Authorization: Bearer " + token + b"\r\n"
        b'Content-Length: 100\r\n\r\n{"name": '
    )
    answer = _read_all(sock, 5.0)
    sock.close()
    assert answer.startswith(b"HTTP/1.1 408"), answer[:200]


def test_keep_alive_requests_are_not_cut_by_the_head_deadline(server: ServerProcess) -> None:
    with httpx.Client(base_url=server.url, timeout=5) as http:
        for _ in range(3):
            assert http.get("/api/health").status_code == 200
            time.sleep(0.6)  # below keep-alive (5 s); total beyond the 1 s head deadline


def test_a_chunked_upload_is_refused_once_it_passes_the_cap(server: ServerProcess) -> None:
    """No Content-Length: the server counts the body as it arrives and answers 413 at the chunk that
    passes the cap, while the client is still sending (it does not read on to the end first)."""
    token = server.create_admin().encode()
    sock = _connect(server)
    boundary = b"b0undary"
    sock.sendall(
        b"POST /api/recordings HTTP/1.1\r\nHost: 127.0.0.1\r\nTransfer-Encoding: chunked\r\n"
        b"Authorization: Bearer " + token + b"\r\n"
        b"Content-Type: multipart/form-data; boundary=" + boundary + b"\r\n\r\n"
    )
    head = (
        b"--" + boundary + b'\r\nContent-Disposition: form-data; name="file"; filename="a.csv"\r\n\r\nt,az\n'
    )
    chunk = b"0.001,1.0\n" * 6554  # 64 KiB of CSV rows
    sent, limit = 0, 64 * UPLOAD_CAP  # the client would send 64 times the cap
    answered = False
    try:
        for part in [head] + [chunk] * (limit // len(chunk)):
            sock.sendall(b"%x\r\n%s\r\n" % (len(part), part))
            sent += len(part)
            if select.select([sock], [], [], 0)[0]:
                answered = True
                break
    except (BrokenPipeError, ConnectionResetError):
        answered = True  # the server answered and closed while we were sending
    answer = _read_all(sock, 5.0)
    sock.close()
    assert answered and answer.startswith(b"HTTP/1.1 413"), (sent, answer[:200])
    assert b"ROADLAB_MAX_UPLOAD_BYTES" in answer
    # the cap plus what the loopback socket buffers hold, far below what the client meant to send
    assert sent < limit // 2, sent
    assert httpx.get(f"{server.url}/api/health", timeout=5).status_code == 200
