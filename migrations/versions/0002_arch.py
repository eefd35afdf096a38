"""condition parameters: each condition's own k, c, p, lambda, DRPL settings (JSON)

Revision ID: 0002_arch
Revises: 0001
Create Date: 2026-12-15 00:10:00

A condition's ``params`` holds its typed, complete parameters (``learners.catalog``);
rows from before it are NULL and read as the Table 4 / 5 defaults.
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0002_arch"
down_revision: str | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("condition") as batch:
        batch.add_column(sa.Column("params", sa.JSON(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("condition") as batch:
        batch.drop_column("params")
