"""Fixtures of the process-level tests: a real server process per module, API helpers, workers."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.e2e.harness import ServerProcess, WorkerProcess, reference_csv, start_worker


class Lab:
    """A running server with helpers to make rigs, references, runs and campaigns, and start workers."""

    def __init__(self, server: ServerProcess) -> None:
        self.server = server
        self.api = server.api()
        self.workers: list[WorkerProcess] = []
        self._rigs = 0

    def rig(self, **fields: Any) -> dict[str, Any]:
        self._rigs += 1
        body = {"name": f"sim-e2e-{self._rigs}", "kind": "sim", **fields}
        return self.api.post("/api/rigs", body)

    def reference(self, rig_id: int, duration_s: float = 2.0, **csv_kw: Any) -> dict[str, Any]:
        resp = self.api.http.post(
            "/api/references/upload",
            files={"file": ("ref.csv", reference_csv(duration_s, **csv_kw), "text/csv")},
            data={"rig_id": str(rig_id), "fade_s": str(min(0.3, duration_s / 4))},
        )
        return self.api._check(resp)

    def run(self, rig_id: int, reference_id: int, **fields: Any) -> dict[str, Any]:
        return self.api.post("/api/runs", {"reference_id": reference_id, "rig_id": rig_id, **fields})

    def worker(self, rig: dict[str, Any], *extra: str, **kw: Any) -> WorkerProcess:
        w = start_worker(self.server, rig["name"], *extra, **kw)
        self.workers.append(w)
        return w

    def close(self) -> None:
        for w in self.workers:
            w.kill()
        self.api.close()


def _lab(tmp: Path, **server_kw: Any) -> Iterator[Lab]:
    server = ServerProcess(tmp, **server_kw)
    server.start()
    lab = Lab(server)
    try:
        yield lab
    finally:
        lab.close()
        server.stop()


@pytest.fixture(scope="module")
def lab(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Lab]:
    """A server with 4 s leases and the default bounded retries."""
    yield from _lab(tmp_path_factory.mktemp("e2e"), lease_seconds=4.0)


@pytest.fixture(scope="module")
def lab_no_retry(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Lab]:
    """A server with 3 s leases and no automatic retries (interrupted runs pause their campaign)."""
    yield from _lab(
        tmp_path_factory.mktemp("e2e-noretry"), lease_seconds=3.0, env_extra={"ROADLAB_RUN_MAX_RETRIES": "0"}
    )
