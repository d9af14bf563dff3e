"""Fits of recording channels and rig-safe references (table rig_references).

Revision ID: 0002_fits_references
Revises: 0001_recordings
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

from server.db import UTCDateTime

revision: str = "0002_fits_references"
down_revision: str | None = "0001_recordings"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "fits",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column(
            "recording_id",
            sa.Integer(),
            sa.ForeignKey("recordings.id", ondelete="RESTRICT", name="fk_fits_recording_id_recordings"),
            nullable=False,
        ),
        sa.Column("channel_name", sa.String(200), nullable=False),
        sa.Column("unit", sa.String(50), nullable=False),
        sa.Column("start_s", sa.Float(), nullable=False),
        sa.Column("end_s", sa.Float(), nullable=False),
        sa.Column("sample_rate_hz", sa.Float(), nullable=False),
        sa.Column("n_samples", sa.Integer(), nullable=False),
        sa.Column("method", sa.String(16), nullable=False),
        sa.Column("segmented", sa.Boolean(), nullable=False),
        sa.Column("k", sa.Integer(), nullable=False),
        sa.Column("preprocessing", sa.JSON(), nullable=False),
        sa.Column("parameters", sa.JSON(), nullable=False),
        sa.Column("model", sa.JSON(), nullable=False),
        sa.Column("r2", sa.Float(), nullable=False),
        sa.Column("rmse", sa.Float(), nullable=False),
        sa.Column("mae", sa.Float(), nullable=False),
        sa.Column("quality", sa.JSON(), nullable=False),
        sa.Column("seconds", sa.Float(), nullable=False),
        sa.Column("created_at", UTCDateTime(), nullable=False),
    )
    op.create_index("ix_fits_recording_id", "fits", ["recording_id"])
    op.create_table(
        "rig_references",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column("name", sa.String(200), nullable=False),
        sa.Column("kind", sa.String(16), nullable=False),
        sa.Column(
            "front_fit_id",
            sa.Integer(),
            sa.ForeignKey("fits.id", ondelete="RESTRICT", name="fk_rig_references_front_fit_id_fits"),
            nullable=True,
        ),
        sa.Column(
            "rear_fit_id",
            sa.Integer(),
            sa.ForeignKey("fits.id", ondelete="RESTRICT", name="fk_rig_references_rear_fit_id_fits"),
            nullable=True,
        ),
        sa.Column("rear_delay_s", sa.Float(), nullable=False),
        sa.Column("speed_m_s", sa.Float(), nullable=True),
        sa.Column("envelope", sa.JSON(), nullable=False),
        sa.Column("options", sa.JSON(), nullable=False),
        sa.Column("parameters", sa.JSON(), nullable=False),
        sa.Column("usage", sa.JSON(), nullable=False),
        sa.Column("duration_s", sa.Float(), nullable=False),
        sa.Column("bandwidth_hz", sa.Float(), nullable=True),
        sa.Column("source_filename", sa.String(255), nullable=True),
        sa.Column("samples_npz", sa.LargeBinary(), nullable=True),
        sa.Column("created_at", UTCDateTime(), nullable=False),
    )
    op.create_index("ix_rig_references_front_fit_id", "rig_references", ["front_fit_id"])
    op.create_index("ix_rig_references_rear_fit_id", "rig_references", ["rear_fit_id"])


def downgrade() -> None:
    op.drop_index("ix_rig_references_rear_fit_id", table_name="rig_references")
    op.drop_index("ix_rig_references_front_fit_id", table_name="rig_references")
    op.drop_table("rig_references")
    op.drop_index("ix_fits_recording_id", table_name="fits")
    op.drop_table("fits")
