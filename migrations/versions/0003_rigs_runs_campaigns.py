"""Rigs, workers, campaigns and their blocks, runs (lifecycle, leases) and run results.

Revision ID: 0003_rigs_runs_campaigns
Revises: 0002_fits_references
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

from server.db import UTCDateTime

revision: str = "0003_rigs_runs_campaigns"
down_revision: str | None = "0002_fits_references"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

_RUN_STATES = "'queued', 'claimed', 'running', 'completed', 'failed', 'aborted', 'interrupted'"


def upgrade() -> None:
    op.create_table(
        "rigs",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column("name", sa.String(200), nullable=False),
        sa.Column("kind", sa.String(8), nullable=False),
        sa.Column("description", sa.String(2000), nullable=False),
        sa.Column("geometry", sa.JSON(), nullable=False),
        sa.Column("limits", sa.JSON(), nullable=False),
        sa.Column("plant", sa.JSON(), nullable=True),
        sa.Column("imperfections", sa.JSON(), nullable=True),
        sa.Column("link_address", sa.String(300), nullable=True),
        sa.Column("created_at", UTCDateTime(), nullable=False),
        sa.Column("updated_at", UTCDateTime(), nullable=False),
        sa.CheckConstraint("kind IN ('sim', 'udp')", name="kind"),
        sa.UniqueConstraint("name"),
    )
    op.create_table(
        "workers",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column("rig_id", sa.Integer(), sa.ForeignKey("rigs.id", ondelete="CASCADE"), nullable=False),
        sa.Column("hostname", sa.String(255), nullable=False),
        sa.Column("pid", sa.Integer(), nullable=True),
        sa.Column("software_version", sa.String(100), nullable=False),
        sa.Column("registered_at", UTCDateTime(), nullable=False),
        sa.Column("last_seen_at", UTCDateTime(), nullable=False),
    )
    op.create_index("ix_workers_rig_id", "workers", ["rig_id"])
    op.create_table(
        "campaigns",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column("name", sa.String(200), nullable=False),
        sa.Column("rig_id", sa.Integer(), sa.ForeignKey("rigs.id", ondelete="RESTRICT"), nullable=False),
        sa.Column("priority", sa.Integer(), nullable=False),
        sa.Column("start_at", UTCDateTime(), nullable=True),
        sa.Column("state", sa.String(16), nullable=False),
        sa.Column("pause_reason", sa.Text(), nullable=True),
        sa.Column("created_at", UTCDateTime(), nullable=False),
        sa.Column("paused_at", UTCDateTime(), nullable=True),
        sa.Column("finished_at", UTCDateTime(), nullable=True),
        sa.CheckConstraint("state IN ('active', 'paused', 'completed', 'cancelled')", name="state"),
    )
    op.create_index("ix_campaigns_rig_id", "campaigns", ["rig_id"])
    op.create_table(
        "campaign_blocks",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column(
            "campaign_id", sa.Integer(), sa.ForeignKey("campaigns.id", ondelete="CASCADE"), nullable=False
        ),
        sa.Column("position", sa.Integer(), nullable=False),
        sa.Column(
            "reference_id",
            sa.Integer(),
            sa.ForeignKey("rig_references.id", ondelete="RESTRICT"),
            nullable=False,
        ),
        sa.Column("repetitions", sa.Integer(), nullable=False),
        sa.Column("duration_s", sa.Float(), nullable=True),
        sa.Column("reference_duration_s", sa.Float(), nullable=False),
        sa.Column("controller_kind", sa.String(20), nullable=False),
        sa.Column("gains", sa.JSON(), nullable=False),
        sa.Column("limit_overrides", sa.JSON(), nullable=False),
        sa.UniqueConstraint("campaign_id", "position", name="uq_campaign_blocks_position"),
    )
    op.create_index("ix_campaign_blocks_campaign_id", "campaign_blocks", ["campaign_id"])
    op.create_table(
        "runs",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column("rig_id", sa.Integer(), sa.ForeignKey("rigs.id", ondelete="RESTRICT"), nullable=False),
        sa.Column(
            "reference_id",
            sa.Integer(),
            sa.ForeignKey("rig_references.id", ondelete="RESTRICT"),
            nullable=False,
        ),
        sa.Column(
            "campaign_id", sa.Integer(), sa.ForeignKey("campaigns.id", ondelete="SET NULL"), nullable=True
        ),
        sa.Column(
            "block_id", sa.Integer(), sa.ForeignKey("campaign_blocks.id", ondelete="SET NULL"), nullable=True
        ),
        sa.Column("repetition", sa.Integer(), nullable=True),
        sa.Column("controller_kind", sa.String(20), nullable=False),
        sa.Column("gains", sa.JSON(), nullable=False),
        sa.Column("limit_overrides", sa.JSON(), nullable=False),
        sa.Column("limits", sa.JSON(), nullable=False),
        sa.Column("priority", sa.Integer(), nullable=False),
        sa.Column("state", sa.String(16), nullable=False),
        sa.Column("terminal_reason", sa.Text(), nullable=True),
        sa.Column("attempt", sa.Integer(), nullable=False),
        sa.Column("retry_of_id", sa.Integer(), sa.ForeignKey("runs.id", ondelete="SET NULL"), nullable=True),
        sa.Column("retried_by_id", sa.Integer(), nullable=True),
        sa.Column("not_before", UTCDateTime(), nullable=True),
        sa.Column("created_at", UTCDateTime(), nullable=False),
        sa.Column("claimed_at", UTCDateTime(), nullable=True),
        sa.Column("started_at", UTCDateTime(), nullable=True),
        sa.Column("finished_at", UTCDateTime(), nullable=True),
        sa.Column("worker_id", sa.Integer(), sa.ForeignKey("workers.id", ondelete="SET NULL"), nullable=True),
        sa.Column("lease_token", sa.String(64), nullable=True),
        sa.Column("lease_expires_at", UTCDateTime(), nullable=True),
        sa.Column("heartbeat_at", UTCDateTime(), nullable=True),
        sa.Column("abort_requested", sa.Boolean(), nullable=False),
        sa.Column("abort_requested_at", UTCDateTime(), nullable=True),
        sa.Column("progress", sa.JSON(), nullable=True),
        sa.Column("reference_duration_s", sa.Float(), nullable=False),
        sa.Column("fit_id", sa.Integer(), nullable=True),
        sa.Column("rear_fit_id", sa.Integer(), nullable=True),
        sa.Column("recording_id", sa.Integer(), nullable=True),
        sa.Column("server_version", sa.String(100), nullable=False),
        sa.Column("worker_software_version", sa.String(100), nullable=True),
        sa.CheckConstraint(f"state IN ({_RUN_STATES})", name="state"),
        sa.CheckConstraint("controller_kind IN ('adaptive', 'backstepping', 'pid')", name="controller_kind"),
    )
    op.create_index("ix_runs_rig_state", "runs", ["rig_id", "state"])
    op.create_index("ix_runs_campaign_state", "runs", ["campaign_id", "state"])
    op.create_index("ix_runs_reference_id", "runs", ["reference_id"])
    op.create_index("ix_runs_state_lease", "runs", ["state", "lease_expires_at"])
    op.create_table(
        "run_results",
        sa.Column("run_id", sa.Integer(), sa.ForeignKey("runs.id", ondelete="CASCADE"), primary_key=True),
        sa.Column("status", sa.String(16), nullable=False),
        sa.Column("reason", sa.Text(), nullable=True),
        sa.Column("lease_token", sa.String(64), nullable=False),
        sa.Column("safety_events", sa.JSON(), nullable=False),
        sa.Column("live_metrics", sa.JSON(), nullable=False),
        sa.Column("recording_npz", sa.LargeBinary(), nullable=False),
        sa.Column("recording_bytes", sa.Integer(), nullable=False),
        sa.Column("recording_sha256", sa.String(64), nullable=False),
        sa.Column("report", sa.JSON(), nullable=False),
        sa.Column("summary", sa.JSON(), nullable=False),
        sa.Column("uploaded_at", UTCDateTime(), nullable=False),
    )


def downgrade() -> None:
    op.drop_table("run_results")
    op.drop_index("ix_runs_state_lease", table_name="runs")
    op.drop_index("ix_runs_reference_id", table_name="runs")
    op.drop_index("ix_runs_campaign_state", table_name="runs")
    op.drop_index("ix_runs_rig_state", table_name="runs")
    op.drop_table("runs")
    op.drop_index("ix_campaign_blocks_campaign_id", table_name="campaign_blocks")
    op.drop_table("campaign_blocks")
    op.drop_index("ix_campaigns_rig_id", table_name="campaigns")
    op.drop_table("campaigns")
    op.drop_index("ix_workers_rig_id", table_name="workers")
    op.drop_table("workers")
    op.drop_table("rigs")
