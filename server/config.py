"""Settings from the environment (prefix ROADLAB_), shared by server, worker and CLI."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict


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
    sqlite_busy_timeout_ms: int = 30_000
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
    demo_data: bool = Field(
        default=True, description="Load demo recordings into an empty database on `roadlab serve`"
    )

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
