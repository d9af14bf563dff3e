"""Audit log; versioned rig limits (who set them, when); runs record their limits' version and author.

Revision ID: 0008_audit_limit_versions
Revises: 0007_auth
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

from server.db import UTCDateTime

revision: str = "0008_audit_limit_versions"
down_revision: str | None = "0007_auth"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "audit_events",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column("at", UTCDateTime(), nullable=False),
        sa.Column("actor", sa.String(300), nullable=False),
        sa.Column("user_id", sa.Integer(), nullable=True),
        sa.Column("role", sa.String(12), nullable=True),
        sa.Column("client", sa.String(100), nullable=False),
        sa.Column("action", sa.String(60), nullable=False),
        sa.Column("target_type", sa.String(40), nullable=True),
        sa.Column("target_id", sa.Integer(), nullable=True),
        sa.Column("detail", sa.JSON(), nullable=False),
    )
    op.create_index("ix_audit_events_at", "audit_events", ["at"])
    op.create_index("ix_audit_events_action", "audit_events", ["action"])
    op.create_index("ix_audit_events_user_id", "audit_events", ["user_id"])
    op.create_table(
        "rig_limit_versions",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column("rig_id", sa.Integer(), sa.ForeignKey("rigs.id", ondelete="CASCADE"), nullable=False),
        sa.Column("version", sa.Integer(), nullable=False),
        sa.Column("limits", sa.JSON(), nullable=False),
        sa.Column("set_by", sa.String(300), nullable=False),
        sa.Column("set_at", UTCDateTime(), nullable=False),
        sa.UniqueConstraint("rig_id", "version", name="uq_rig_limit_versions_version"),
    )
    with op.batch_alter_table("rigs") as batch:
        batch.add_column(sa.Column("limits_version", sa.Integer(), nullable=False, server_default="1"))
    with op.batch_alter_table("runs") as batch:
        batch.add_column(sa.Column("limits_version", sa.Integer(), nullable=True))
        batch.add_column(sa.Column("limits_set_by", sa.String(300), nullable=True))
        batch.add_column(sa.Column("created_by", sa.String(300), nullable=True))
    # every existing rig's limits become its version 1 (author unknown: before versioning)
    op.execute(
        "INSERT INTO rig_limit_versions (rig_id, version, limits, set_by, set_at)"
        " SELECT id, 1, limits, 'before versioning', updated_at FROM rigs"
    )


def downgrade() -> None:
    with op.batch_alter_table("runs") as batch:
        batch.drop_column("created_by")
        batch.drop_column("limits_set_by")
        batch.drop_column("limits_version")
    with op.batch_alter_table("rigs") as batch:
        batch.drop_column("limits_version")
    op.drop_table("rig_limit_versions")
    op.drop_index("ix_audit_events_user_id", table_name="audit_events")
    op.drop_index("ix_audit_events_action", table_name="audit_events")
    op.drop_index("ix_audit_events_at", table_name="audit_events")
    op.drop_table("audit_events")
