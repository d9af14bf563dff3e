"""Pydantic schemas of the recordings API: RecordingCreate/Update/Read/List, channels and sample windows."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from server.ids import refuse_nul

_TAG_MAX = 64
_TAGS_MAX = 50


def _clean_tags(tags: list[str] | None) -> list[str] | None:
    if tags is None:
        return None
    out: list[str] = []
    for t in tags:
        t = t.strip()
        if not t:
            continue
        if len(t) > _TAG_MAX:
            raise ValueError(f"tag longer than {_TAG_MAX} characters")
        if t not in out:
            out.append(t)
    if len(out) > _TAGS_MAX:
        raise ValueError(f"at most {_TAGS_MAX} tags")
    return out


class RecordingMetadata(BaseModel):
    """Descriptive metadata shared by create and update. Speeds in m/s."""

    model_config = ConfigDict(extra="forbid")

    road_surface: str | None = Field(
        default=None, max_length=100, description="asphalt, paving stones, cobblestones, ..."
    )
    vehicle: str | None = Field(default=None, max_length=200)
    speed_m_s: float | None = Field(default=None, ge=0, le=150, description="vehicle speed [m/s]")
    sensor_locations: dict[str, str] | None = Field(
        default=None, description="channel name -> sensor location (front axle, rear axle, frame, ...)"
    )
    notes: str | None = Field(default=None, max_length=20000)
    tags: list[str] | None = None

    @model_validator(mode="before")
    @classmethod
    def _no_nul(cls, data: Any) -> Any:
        """PostgreSQL text cannot hold NUL characters: refuse them in any field (a 422, not a 500)."""
        return refuse_nul(data)

    @field_validator("tags")
    @classmethod
    def _tags(cls, v: list[str] | None) -> list[str] | None:
        return _clean_tags(v)

    @field_validator("sensor_locations")
    @classmethod
    def _locations(cls, v: dict[str, str] | None) -> dict[str, str] | None:
        if v is not None and (len(v) > 1000 or any(len(k) > 200 or len(x) > 200 for k, x in v.items())):
            raise ValueError(
                "sensor_locations: at most 1000 entries, names and locations up to 200 characters"
            )
        return v


class RecordingCreate(RecordingMetadata):
    """Form fields of ``POST /api/recordings`` besides ``file`` (tags: comma separated or JSON list;
    sensor_locations: JSON object)."""

    name: str | None = Field(default=None, max_length=200, description="default: the file name")
    sample_rate_hz: float | None = Field(
        default=None, gt=0, description="for files without a time column [Hz]"
    )
    time_column: str | None = Field(default=None, max_length=200)
    resample: bool = Field(default=False, description="resample irregular channels to a uniform grid")
    resample_rate_hz: float | None = Field(default=None, gt=0, description="target rate when resampling [Hz]")
    units: dict[str, str] | None = Field(
        default=None,
        description='channel -> unit for channels without one in the file (JSON object; key "*" for every '
        'channel without a unit), converted to SI, e.g. {"AccZ": "m/s^2"} or {"*": "g"}',
    )

    @field_validator("units")
    @classmethod
    def _units(cls, v: dict[str, str] | None) -> dict[str, str] | None:
        if v is not None and (len(v) > 4096 or any(len(k) > 200 or len(u) > 50 for k, u in v.items())):
            raise ValueError("units: at most 4096 entries, names up to 200 and units up to 50 characters")
        return v


class ChannelUpdate(BaseModel):
    """``PATCH /api/recordings/{id}/channels/{name}``: correct a channel's unit (values re-converted to SI)."""

    model_config = ConfigDict(extra="forbid")

    unit: str = Field(min_length=1, max_length=50, description="the unit the values were recorded in, e.g. g")


class RecordingUpdate(RecordingMetadata):
    name: str | None = Field(default=None, min_length=1, max_length=200)


class ChannelRead(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    name: str
    unit: str
    original_unit: str
    unit_known: bool
    sample_rate_hz: float
    n_samples: int
    start_s: float
    uniform: bool = Field(description="False: the channel keeps its own (irregular) timestamps")
    stats: dict[str, float] = Field(description="min, max, mean, std, rms of the stored samples (SI)")
    header_stats: dict[str, float] | None = Field(
        default=None, description="statistics stated by the file (SI)"
    )


class RecordingSummary(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    name: str
    road_surface: str | None
    vehicle: str | None
    speed_m_s: float | None
    tags: list[str]
    format: str
    original_filename: str
    sha256: str
    size_bytes: int
    duration_s: float
    created_at: datetime
    updated_at: datetime


class RecordingRead(RecordingSummary):
    sensor_locations: dict[str, str]
    notes: str
    file_metadata: dict[str, Any]
    quality: dict[str, Any]
    channels: list[ChannelRead]


class RecordingList(BaseModel):
    items: list[RecordingSummary]
    total: int
    limit: int
    offset: int


class SamplesRead(BaseModel):
    """A window of one channel for plotting. With decimation, ``min``/``max`` hold the envelope of each bucket
    (peaks are never lost) and ``value`` the bucket mean; without, all three are the samples."""

    name: str
    unit: str
    sample_rate_hz: float
    start_s: float
    end_s: float
    n_samples: int = Field(description="samples in the window before decimation")
    decimated: bool
    t: list[float]
    value: list[float]
    min: list[float]
    max: list[float]


class ResampleRequest(BaseModel):
    """``POST /api/recordings/{id}/resample``: a uniform copy of a stored recording, stored as a new one."""

    model_config = ConfigDict(extra="forbid")

    rate_hz: float | None = Field(
        default=None,
        gt=0,
        le=1_000_000,
        description="target rate [Hz]; default: each irregular channel at its median rate (uniform ones unchanged)",
    )
    name: str | None = Field(default=None, max_length=200, description='default: "<name> (resampled ...)"')
