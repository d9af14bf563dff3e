"""Request schemas of the fatigue endpoints: count settings (query) and campaign planning (body)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, Field

from roadlab_core.fatigue import CountSettings
from server.ids import BodyId


class DamageSettings(BaseModel):
    """How to count: the `roadlab damage` options (see docs/fatigue.md)."""

    method: Literal["astm", "four-point"] = "astm"
    residue: Literal["half", "repeated", "full", "none"] = "half"
    k: list[float] = Field(default_factory=lambda: [3.0, 5.0, 8.0], description="Basquin slopes")
    hysteresis: float | None = Field(
        default=None, ge=0, description="hysteresis gate, channel unit (default 1 class)"
    )
    class_count: int | None = Field(
        default=None, ge=2, le=1024, description="classes (default 1000 over the span)"
    )
    matrix_bins: int = Field(default=16, ge=2, le=64, description="bins of the range-mean matrix returned")

    def count_settings(self) -> CountSettings:
        return CountSettings(
            method=self.method, residue=self.residue, hysteresis=self.hysteresis, class_count=self.class_count
        )

    def key(self) -> str:
        ks = ",".join(f"{k:g}" for k in self.k)
        return f"{self.method}|{self.residue}|{ks}|{self.hysteresis}|{self.class_count}|{self.matrix_bins}"


class PlanRequest(BaseModel):
    """Plan a block (a reference) to "D km of this road": repetitions, governing actuator, rig time."""

    reference_id: BodyId
    distance_km: float = Field(gt=0, le=1e6, description="target: equivalent to this many km of the road")
    road_km: float | None = Field(
        default=None, gt=0, description="km of road the reference's window covers (default: speed x duration)"
    )
    k: float = Field(default=5.0, ge=1, le=30, description="slope the plan is made for")
    behind_threshold: float = Field(
        default=0.9, gt=0, le=1, description="damage ratio below which a campaign is behind plan"
    )


class CampaignTarget(BaseModel):
    """The damage target of a campaign: every block's reference counts towards D km of its road."""

    distance_km: float = Field(gt=0, le=1e6)
    road_km: float | None = Field(default=None, gt=0)
    k: float = Field(default=5.0, ge=1, le=30)
    behind_threshold: float = Field(default=0.9, gt=0, le=1)
    over_threshold: float = Field(
        default=1.5, gt=1, le=1e6, description="damage ratio to plan above which the campaign is over-testing"
    )
