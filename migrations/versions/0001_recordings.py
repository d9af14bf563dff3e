"""Recordings, recording channels and chunked channel data.

Revision ID: 0001_recordings
Revises: (none, first revision)
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

from server.db import UTCDateTime

revision: str = "0001_recordings"
down_revision: str | None = None
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "recordings",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column("name", sa.String(200), nullable=False),
        sa.Column("road_surface", sa.String(100), nullable=True),
        sa.Column("vehicle", sa.String(200), nullable=True),
        sa.Column("speed_m_s", sa.Float(), nullable=True),
        sa.Column("sensor_locations", sa.JSON(), nullable=False),
        sa.Column("notes", sa.Text(), nullable=False),
        sa.Column("tags", sa.JSON(), nullable=False),
        sa.Column("original_filename", sa.String(255), nullable=False),
        sa.Column("sha256", sa.String(64), nullable=False),
        sa.Column("size_bytes", sa.BigInteger(), nullable=False),
        sa.Column("format", sa.String(16), nullable=False),
        sa.Column("file_metadata", sa.JSON(), nullable=False),
        sa.Column("quality", sa.JSON(), nullable=False),
        sa.Column("duration_s", sa.Float(), nullable=False),
        sa.Column("created_at", UTCDateTime(), nullable=False),
        sa.Column("updated_at", UTCDateTime(), nullable=False),
        sa.UniqueConstraint("sha256", name="uq_recordings_sha256"),
    )
    op.create_index("ix_recordings_road_surface", "recordings", ["road_surface"])
    op.create_table(
        "recording_channels",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column(
            "recording_id",
            sa.Integer(),
            sa.ForeignKey(
                "recordings.id", ondelete="CASCADE", name="fk_recording_channels_recording_id_recordings"
            ),
            nullable=False,
        ),
        sa.Column("position", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(200), nullable=False),
        sa.Column("unit", sa.String(50), nullable=False),
        sa.Column("original_unit", sa.String(50), nullable=False),
        sa.Column("unit_known", sa.Boolean(), nullable=False),
        sa.Column("sample_rate_hz", sa.Float(), nullable=False),
        sa.Column("n_samples", sa.Integer(), nullable=False),
        sa.Column("start_s", sa.Float(), nullable=False),
        sa.Column("uniform", sa.Boolean(), nullable=False),
        sa.Column("stats", sa.JSON(), nullable=False),
        sa.Column("header_stats", sa.JSON(), nullable=True),
        sa.UniqueConstraint("recording_id", "name", name="uq_recording_channels_recording_id_name"),
    )
    op.create_index("ix_recording_channels_recording_id", "recording_channels", ["recording_id"])
    op.create_table(
        "channel_data",
        sa.Column(
            "channel_id",
            sa.Integer(),
            sa.ForeignKey(
                "recording_channels.id",
                ondelete="CASCADE",
                name="fk_channel_data_channel_id_recording_channels",
            ),
            primary_key=True,
        ),
        sa.Column("chunk_index", sa.Integer(), primary_key=True),
        sa.Column("first_sample", sa.Integer(), nullable=False),
        sa.Column("n_samples", sa.Integer(), nullable=False),
        sa.Column("encoding", sa.String(32), nullable=False),
        sa.Column("samples", sa.LargeBinary(), nullable=False),
        sa.Column("time_encoding", sa.String(32), nullable=True),
        sa.Column("time_s", sa.LargeBinary(), nullable=True),
    )


def downgrade() -> None:
    op.drop_table("channel_data")
    op.drop_index("ix_recording_channels_recording_id", table_name="recording_channels")
    op.drop_table("recording_channels")
    op.drop_index("ix_recordings_road_surface", table_name="recordings")
    op.drop_table("recordings")
