"""Damage (k = 3, 5, 8, default count settings) stored with recordings, references and run results.

Nullable: a record created before this revision has none and gets it on its first read (computed
in a child process, stored in a short write of its own), so the upgrade itself counts nothing.

Revision ID: 0009_damage_at_creation
Revises: 0008_audit_limit_versions
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0009_damage_at_creation"
down_revision: str | None = "0008_audit_limit_versions"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

_TABLES = ("recordings", "rig_references", "run_results")


def upgrade() -> None:
    for table in _TABLES:
        with op.batch_alter_table(table) as batch:
            batch.add_column(sa.Column("damage", sa.JSON(), nullable=True))


def downgrade() -> None:
    for table in _TABLES:
        with op.batch_alter_table(table) as batch:
            batch.drop_column("damage")
