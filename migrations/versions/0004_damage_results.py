"""Stored fatigue damage results (recordings, references, runs, campaign targets).

Revision ID: 0004_damage_results
Revises: 0003_rigs_runs_campaigns
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

from server.db import UTCDateTime

revision: str = "0004_damage_results"
down_revision: str | None = "0003_rigs_runs_campaigns"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "damage_results",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column("subject", sa.String(20), nullable=False),
        sa.Column("subject_id", sa.Integer(), nullable=False),
        sa.Column("key", sa.String(400), nullable=False),
        sa.Column("result", sa.JSON(), nullable=False),
        sa.Column("created_at", UTCDateTime(), nullable=False),
        sa.UniqueConstraint("subject", "subject_id", "key", name="uq_damage_results_subject"),
    )
    op.create_index("ix_damage_results_subject_id", "damage_results", ["subject_id"])


def downgrade() -> None:
    op.drop_index("ix_damage_results_subject_id", table_name="damage_results")
    op.drop_table("damage_results")
