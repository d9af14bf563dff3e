"""Settings from the environment (prefix ROADLAB_), shared by server, worker and CLI."""

from __future__ import annotations

import json
import os
from functools import lru_cache
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="ROADLAB_", env_file=None, extra="ignore")

    data_dir: Path = Field(
        default=Path("data"), description="Directory for the SQLite file and other local state"
    )
    database_url: str | None = Field(
        default=None, description="SQLAlchemy URL; default sqlite:///<data_dir>/roadlab.sqlite3"
    )
    host: str = "127.0.0.1"
    port: int = 8000
    max_upload_bytes: int = Field(
        default=512 * 1024 * 1024,
        ge=0,
        description="Largest accepted file upload (recording, result) [bytes]",
    )
    max_json_bytes: int = Field(
        default=8 * 1024 * 1024,
        ge=0,
        description="Largest accepted request body of any other endpoint [bytes]",
    )
    max_decoded_bytes: int = Field(
        default=1024 * 1024 * 1024,
        ge=1024 * 1024,
        description="Largest decoded size of one upload (recording, run result, reference table) and"
        " of one sampled response, counted as float64 values before anything is decoded [bytes]",
    )
    max_header_bytes: int = Field(
        default=64 * 1024, ge=4096, description="Largest request line + headers; larger get 431/400 [bytes]"
    )
    header_timeout_s: float = Field(
        default=10.0, gt=0, description="A client must send its request head within this [s]"
    )
    body_idle_timeout_s: float = Field(
        default=30.0, gt=0, description="Longest pause while a client sends a request body; then 408 [s]"
    )
    max_connections: int = Field(
        default=1000, ge=8, description="Open connections + requests in flight; beyond it 503"
    )
    job_workers: int = Field(
        default=max(1, min(4, (os.cpu_count() or 2) - 1)),
        ge=1,
        le=64,
        description="Background jobs (fits, references) computed at once, each in its own process",
    )
    job_nice: int = Field(
        default=10,
        ge=0,
        le=19,
        description="CPU priority of job processes relative to the server (higher: lower priority;"
        " they also run SCHED_BATCH on Linux)",
    )
    job_timeout_s: float = Field(default=900.0, gt=0, description="A job running longer is killed [s]")
    result_child_bytes: int = Field(
        default=1024 * 1024,
        ge=0,
        description="A run-result upload larger than this is parsed and its report built in a child"
        " process (the jobs' limits), its lease held meanwhile; smaller ones in the request thread [bytes]",
    )
    job_memory_mb: int = Field(
        default=2048, ge=64, description="A job whose resident memory passes this is killed [MiB]"
    )
    job_inline_wait_s: float = Field(
        default=60.0,
        ge=0,
        description="How long a synchronous call waits for its job before answering 202 + job [s]",
    )
    upload_job_min_bytes: int = Field(
        default=8_000_000,
        ge=0,
        description="Recording uploads this large (or asked with ?async=true) are read as a background job",
    )
    job_lease_s: float = Field(
        default=10.0,
        ge=0.5,
        le=600,
        description="A running job's lease [s]; a job whose server stopped is re-run once it passed",
    )
    sqlite_busy_timeout_ms: int = 30_000
    sqlite_synchronous: Literal["NORMAL", "FULL"] = Field(
        default="NORMAL",
        description="SQLite durability: NORMAL (WAL: safe on a crash, a power loss may lose the last"
        " commits) or FULL (every commit synced; slower writes). docs/security.md",
    )
    request_slots: int = Field(
        default=32,
        ge=1,
        le=1024,
        description="Requests that run endpoint code at once; more wait without holding a thread",
    )
    lease_seconds: float = Field(
        default=15.0, description="Run lease length; a worker must heartbeat within it"
    )
    heartbeat_interval_s: float = Field(
        default=1.0, gt=0, description="How often a worker heartbeats a run [s]"
    )
    reaper_interval_s: float = Field(
        default=1.0, gt=0, description="How often the server reaps expired leases [s]"
    )
    run_max_retries: int = Field(
        default=2, ge=0, description="Automatic retries of an interrupted sim-rig run"
    )
    retry_backoff_s: float = Field(
        default=5.0, ge=0, description="Delay before retry k is claimable: base * 2**(k-1) [s]"
    )
    live_view_port: int | None = Field(
        default=None,
        ge=1,
        le=65535,
        description="port of a worker's viser live view on the server's host, linked from the run pages",
    )
    allowed_hosts: Annotated[list[str], NoDecode] = Field(
        default_factory=list,
        description="Host names (or IPs) the server answers to besides loopback; others get 400 (DNS"
        " rebinding). Required when serving on a non-loopback address. JSON list or comma-separated",
    )
    cors_origins: Annotated[list[str], NoDecode] = Field(
        default_factory=list,
        description="Origins (scheme://host[:port]) allowed to call the API from another web page;"
        " empty: CORS closed and cross-origin state-changing requests refused",
    )
    session_hours: float = Field(default=12.0, gt=0, le=24 * 30, description="Browser sign-in lifetime [h]")
    cookie_secure: Literal["auto", "always", "never"] = Field(
        default="auto",
        description="Secure flag of the session cookies: auto = when the request came over HTTPS",
    )
    login_max_failures: int = Field(
        default=5, ge=1, description="Failed sign-ins per user name and client within login_window_s"
    )
    login_window_s: float = Field(default=300.0, gt=0, description="Sign-in rate-limit window [s]")
    demo_data: bool = Field(
        default=True, description="Load demo recordings into an empty database on `roadlab serve`"
    )

    @field_validator("allowed_hosts", "cors_origins", mode="before")
    @classmethod
    def _comma_separated(cls, value: object) -> object:
        if isinstance(value, str):
            if value.lstrip().startswith("["):
                return json.loads(value)
            return [part.strip() for part in value.split(",") if part.strip()]
        return value

    @property
    def resolved_database_url(self) -> str:
        if self.database_url:
            return normalise_database_url(self.database_url)
        return f"sqlite:///{(self.data_dir / 'roadlab.sqlite3').resolve()}"


def normalise_database_url(url: str) -> str:
    """Let users write postgresql://... and still get the psycopg 3 driver."""
    for prefix in ("postgresql://", "postgres://"):
        if url.startswith(prefix):
            return "postgresql+psycopg://" + url[len(prefix) :]
    return url


@lru_cache
def get_settings() -> Settings:
    return Settings()
