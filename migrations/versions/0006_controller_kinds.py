"""Runs may name the `pid-dp` controller (PID + FF with delta-P feedback, issue 10).

Revision ID: 0006_controller_kinds
Revises: 0005_jobs
"""

from collections.abc import Sequence

from alembic import op

revision: str = "0006_controller_kinds"
down_revision: str | None = "0005_jobs"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

_OLD = "controller_kind IN ('adaptive', 'backstepping', 'pid')"
_NEW = "controller_kind IN ('adaptive', 'backstepping', 'pid', 'pid-dp')"


def _replace_check(sql: str) -> None:
    # SQLite cannot alter a constraint: batch mode copies the table there (ALTER on PostgreSQL)
    with op.batch_alter_table("runs") as batch:
        batch.drop_constraint(op.f("ck_runs_controller_kind"), type_="check")
        batch.create_check_constraint(op.f("ck_runs_controller_kind"), sql)


def upgrade() -> None:
    _replace_check(_NEW)


def downgrade() -> None:
    op.execute("UPDATE runs SET controller_kind = 'pid' WHERE controller_kind = 'pid-dp'")
    _replace_check(_OLD)
