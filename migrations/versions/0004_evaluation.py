"""a done trial's final evaluation still to run

Revision ID: 0004_evaluation
Revises: 0003_px
Create Date: 2026-12-15 13:40:00

trial: ``evaluation_pending`` (True from the moment an evaluative trial is stored as done
until its worker has stored the final policy evaluation's metrics; a supervisor runs the
evaluation again from the checkpoint when that worker died first).
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0004_evaluation"
down_revision: str | None = "0003_px"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("trial") as batch:
        batch.add_column(sa.Column("evaluation_pending", sa.Boolean(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("trial") as batch:
        batch.drop_column("evaluation_pending")
