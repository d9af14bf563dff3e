"""Real objects for the API fuzz tests, made through the public REST API so that fuzzed path ids exist.

One `seed(client)` call uploads a small generated CSV recording, fits it, builds a reference from
the fit, registers a simulated rig (POST /api/workers/register), queues runs on it, executes one to
completion (claim, start, result upload) so its report exists, leaves one claimed with a live lease,
schedules a campaign and starts a drive iteration. The ids are returned in a frozen `Seeds`. `seed(client, index, data)` makes only
the rig-side objects (rig, worker, runs, campaign, drive iteration) on the recording, fit and reference of an earlier
`seed_data`: what an operation needs that consumes runs or campaigns but never touches the
recordings, fits or references (an upload, a fit and a reference job less per such operation).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from tests.server.fits.recording_helpers import create_fit, created, upload_recording
from tests.server.runs.lab import Lab


@dataclass(frozen=True)
class Seeds:
    """Ids of live objects (all existing right after `seed`), per path parameter name."""

    recording_id: int
    channel_names: tuple[str, ...]
    fit_id: int
    reference_id: int
    rig_id: int
    worker_id: int
    completed_run_id: int  # has a result and a report
    leased_run_id: int  # claimed by `worker_id`, started, lease held by `lease_token`
    lease_token: str
    queued_run_id: int
    campaign_id: int
    rig_name: str  # the worker protocol's calls carry a worker token bound to it
    iteration_id: int  # a drive iteration on the rig (its first step queues a probe run)

    def ids_for(self, parameter: str) -> tuple[Any, ...]:
        """Existing values for a path parameter (empty when the name is not one we seed)."""
        return {
            "recording_id": (self.recording_id,),
            "channel_name": self.channel_names,
            "fit_id": (self.fit_id,),
            "reference_id": (self.reference_id,),
            "rig_id": (self.rig_id,),
            "worker_id": (self.worker_id,),
            "run_id": (self.completed_run_id, self.leased_run_id, self.queued_run_id),
            "campaign_id": (self.campaign_id,),
            "iteration_id": (self.iteration_id,),
        }.get(parameter, ())

    @property
    def data(self) -> DataSeeds:
        """The recording, fit and reference of these seeds."""
        return DataSeeds(self.recording_id, self.channel_names, self.fit_id, self.reference_id)


@dataclass(frozen=True)
class DataSeeds:
    """A recording, a fit of it and a reference built from the fit."""

    recording_id: int
    channel_names: tuple[str, ...]
    fit_id: int
    reference_id: int

    def exist(self, client: Any) -> bool:
        """All three still there (a fuzzed DELETE or PATCH may have met them)."""
        paths = (
            f"/api/recordings/{self.recording_id}",
            f"/api/fits/{self.fit_id}",
            f"/api/references/{self.reference_id}",
        )
        return all(client.get(p).status_code == 200 for p in paths)


def seed_data(client: Any, index: int) -> DataSeeds:
    """Upload a recording, fit it and build a reference; a distinct `index` keeps the content unique."""
    recording_id = upload_recording(client, seed=index)
    channels = client.get(f"/api/recordings/{recording_id}/channels")
    assert channels.status_code == 200, channels.text
    names = tuple(str(c["name"]) for c in channels.json()) if isinstance(channels.json(), list) else ()
    fit = create_fit(client, recording_id)
    r = client.post("/api/references", json={"front_fit_id": fit["id"], "delay_s": 0.1, "scale_to_fit": True})
    reference_id = int(created(client, r)["id"])
    return DataSeeds(recording_id, names or ("az_front",), int(fit["id"]), reference_id)


def seed(client: Any, index: int, data: DataSeeds | None = None) -> Seeds:
    """Create one of everything through the API (the recording, fit and reference: `data` when given);
    a distinct `index` per call keeps names and content unique."""
    lab = Lab(client)
    if data is None:
        data = seed_data(client, index)
    reference_id = data.reference_id

    rig_name = f"fuzz-sim-{index}"
    r = client.post(
        "/api/workers/register",
        json={"rig_name": rig_name, "rig_kind": "sim", "hostname": "fuzz", "pid": 1},
        headers=lab.worker_headers(rig_name),
    )
    assert r.status_code == 201, r.text
    worker_id, rig_id = int(r.json()["worker_id"]), int(r.json()["rig_id"])
    lab.adopt_worker(worker_id, rig_name)

    completed = lab.run(rig_id, reference_id, priority=3)
    claim = lab.execute_next(worker_id)
    assert claim is not None and claim["run"]["id"] == completed["id"], claim
    leased = lab.run(rig_id, reference_id, priority=2)
    lease = lab.claim(worker_id)
    assert lease is not None and lease["run"]["id"] == leased["id"], lease
    assert lab.start(leased["id"], lease["lease_token"]).status_code == 200
    queued = lab.run(rig_id, reference_id, priority=1)

    r = client.post(
        "/api/campaigns",
        json={
            "name": f"fuzz {index}",
            "rig_id": rig_id,
            "blocks": [{"reference_id": reference_id, "repetitions": 2}],
        },
    )
    assert r.status_code == 201, r.text
    campaign_id = int(r.json()["id"])
    r = client.post(
        "/api/iterations",
        json={
            "recording_id": data.recording_id,
            "rig_id": rig_id,
            "channels": {"axle_front_acc": "az_front"},
            "settings": {"identification_s": 10, "max_iterations": 0},
        },
    )
    assert r.status_code == 201, r.text
    return Seeds(
        recording_id=data.recording_id,
        channel_names=data.channel_names,
        fit_id=data.fit_id,
        reference_id=reference_id,
        rig_id=rig_id,
        worker_id=worker_id,
        completed_run_id=int(completed["id"]),
        leased_run_id=int(leased["id"]),
        lease_token=str(lease["lease_token"]),
        queued_run_id=int(queued["id"]),
        campaign_id=campaign_id,
        rig_name=rig_name,
        iteration_id=int(r.json()["id"]),
    )
