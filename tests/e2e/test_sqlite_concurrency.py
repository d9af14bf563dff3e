"""SQLite under concurrency (issue 15): 64 concurrent clients, readers and writers mixed, on a real
`roadlab serve` process. Before the fix, 44 concurrent health checks deadlocked the thread pool and
the connection pool against the write lock until the 30 s busy timeout (500 "database is locked")."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import httpx

from tests.e2e.harness import ServerProcess

CLIENTS = 64
REQUESTS_PER_CLIENT = 6


def test_64_concurrent_clients_on_sqlite_get_no_5xx_and_no_stall(tmp_path: Path) -> None:
    server = ServerProcess(tmp_path / "srv")
    server.start()
    try:
        statuses: list[int] = []
        latencies: list[float] = []
        lock = threading.Lock()
        barrier = threading.Barrier(CLIENTS)
        auth = {"Authorization": f"Bearer {server.create_admin()}"}

        def client(index: int) -> None:
            with httpx.Client(base_url=server.url, timeout=60.0, headers=auth) as http:
                barrier.wait()
                for k in range(REQUESTS_PER_CLIENT):
                    started = time.monotonic()
                    if index % 2 and k % 2:  # half the clients also write (a rig each time)
                        r = http.post("/api/rigs", json={"name": f"c-{index}-{k}", "kind": "sim"})
                    else:
                        r = http.get("/api/health" if k % 3 else "/api/rigs")
                    with lock:
                        statuses.append(r.status_code)
                        latencies.append(time.monotonic() - started)

        threads = [threading.Thread(target=client, args=(i,)) for i in range(CLIENTS)]
        started = time.monotonic()
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=120)
        elapsed = time.monotonic() - started
        assert len(statuses) == CLIENTS * REQUESTS_PER_CLIENT
        assert all(s < 500 for s in statuses), sorted(set(statuses))
        assert statuses.count(201) == (CLIENTS // 2) * (REQUESTS_PER_CLIENT // 2)
        # no request waited for the 30 s busy timeout (the deadlock's signature): the slowest is below
        # it even on a loaded machine (bounds generous for shared CI cores; ~4 s when idle)
        assert max(latencies) < 25.0, max(latencies)
        assert elapsed < 180.0, elapsed
        rigs = httpx.get(f"{server.url}/api/rigs", params={"limit": 200}, timeout=10, headers=auth).json()
        names = {r["name"] for r in (rigs["items"] if isinstance(rigs, dict) else rigs)}
        assert sum(n.startswith("c-") for n in names) == (CLIENTS // 2) * (REQUESTS_PER_CLIENT // 2)
        # no request met SQLite's busy timeout, not even one that ended well after a retry
        assert "database is locked" not in server.log_tail(10**8)
    finally:
        server.stop()
