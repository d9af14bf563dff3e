"""Drive iterations (a response target replicated on a rig) and their steps, one run each.

Revision ID: 0010_drive_iterations
Revises: 0009_damage_at_creation
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

from server.db import UTCDateTime

revision: str = "0010_drive_iterations"
down_revision: str | None = "0009_damage_at_creation"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

_STATES = "'queued', 'identifying', 'iterating', 'completed', 'stopped', 'failed', 'aborted'"


def upgrade() -> None:
    op.create_table(
        "drive_iterations",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column("name", sa.String(200), nullable=False),
        sa.Column("rig_id", sa.Integer(), sa.ForeignKey("rigs.id", ondelete="RESTRICT"), nullable=False),
        sa.Column(
            "recording_id", sa.Integer(), sa.ForeignKey("recordings.id", ondelete="RESTRICT"), nullable=False
        ),
        sa.Column("channel_map", sa.JSON(), nullable=False),
        sa.Column("start_s", sa.Float(), nullable=True),
        sa.Column("end_s", sa.Float(), nullable=True),
        sa.Column("controller_kind", sa.String(20), nullable=False),
        sa.Column("gains", sa.JSON(), nullable=False),
        sa.Column("settings", sa.JSON(), nullable=False),
        sa.Column("state", sa.String(16), nullable=False),
        sa.Column("message", sa.String(500), nullable=False),
        sa.Column("stop_reason", sa.Text(), nullable=True),
        sa.Column("converged", sa.Boolean(), nullable=False),
        sa.Column("unmet", sa.JSON(), nullable=True),
        sa.Column("best_index", sa.Integer(), nullable=True),
        sa.Column("identification", sa.JSON(), nullable=True),
        sa.Column("target_npz", sa.LargeBinary(), nullable=True),
        sa.Column("frf_npz", sa.LargeBinary(), nullable=True),
        sa.Column(
            "final_reference_id",
            sa.Integer(),
            sa.ForeignKey("rig_references.id", ondelete="SET NULL"),
            nullable=True,
        ),
        sa.Column("job_id", sa.Integer(), nullable=True),
        sa.Column("created_by", sa.String(300), nullable=True),
        sa.Column("created_at", UTCDateTime(), nullable=False),
        sa.Column("finished_at", UTCDateTime(), nullable=True),
        sa.CheckConstraint(f"state IN ({_STATES})", name="state"),
    )
    op.create_index("ix_drive_iterations_rig_id", "drive_iterations", ["rig_id"])
    op.create_index("ix_drive_iterations_recording_id", "drive_iterations", ["recording_id"])
    op.create_table(
        "drive_iteration_steps",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column(
            "iteration_id",
            sa.Integer(),
            sa.ForeignKey("drive_iterations.id", ondelete="CASCADE"),
            nullable=False,
        ),
        sa.Column("position", sa.Integer(), nullable=False),
        sa.Column("kind", sa.String(16), nullable=False),
        sa.Column("drive_index", sa.Integer(), nullable=True),
        sa.Column(
            "reference_id",
            sa.Integer(),
            sa.ForeignKey("rig_references.id", ondelete="SET NULL"),
            nullable=True,
        ),
        sa.Column("run_id", sa.Integer(), sa.ForeignKey("runs.id", ondelete="SET NULL"), nullable=True),
        sa.Column("gain", sa.Float(), nullable=True),
        sa.Column("limited_by", sa.String(200), nullable=True),
        sa.Column("noise_rms_m", sa.JSON(), nullable=True),
        sa.Column("scores", sa.JSON(), nullable=True),
        sa.Column("worst_rms_error", sa.Float(), nullable=True),
        sa.Column("drive_npz", sa.LargeBinary(), nullable=True),
        sa.Column("response_npz", sa.LargeBinary(), nullable=True),
        sa.Column("created_at", UTCDateTime(), nullable=False),
        sa.CheckConstraint("kind IN ('probe', 'identification', 'drive')", name="kind"),
    )
    op.create_index(
        "ix_drive_iteration_steps_iteration", "drive_iteration_steps", ["iteration_id", "position"]
    )
    op.create_index("ix_drive_iteration_steps_run_id", "drive_iteration_steps", ["run_id"])


def downgrade() -> None:
    op.drop_index("ix_drive_iteration_steps_run_id", table_name="drive_iteration_steps")
    op.drop_index("ix_drive_iteration_steps_iteration", table_name="drive_iteration_steps")
    op.drop_table("drive_iteration_steps")
    op.drop_index("ix_drive_iterations_recording_id", table_name="drive_iterations")
    op.drop_index("ix_drive_iterations_rig_id", table_name="drive_iterations")
    op.drop_table("drive_iterations")
