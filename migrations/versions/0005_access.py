"""who may STOP the arm, which browser holds a public-link slot

Revision ID: 0005_access
Revises: 0004_evaluation
Create Date: 2026-12-23 17:45:00

experimenter: ``is_admin`` (may STOP and release the robot arm without a study on it).
study: ``trust_external_ids`` (a returning recruiter id reaches its slot from any browser).
participant: ``recruit_browser`` (SHA-256 of the browser cookie of the public-link visit
that got the slot) and ``opened_at`` (when the participant link was first opened).
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0005_access"
down_revision: str | None = "0004_evaluation"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("experimenter") as batch:
        batch.add_column(
            sa.Column("is_admin", sa.Boolean(), nullable=False, server_default=sa.false())
        )
    with op.batch_alter_table("study") as batch:
        batch.add_column(
            sa.Column("trust_external_ids", sa.Boolean(), nullable=False, server_default=sa.false())
        )
    with op.batch_alter_table("participant") as batch:
        batch.add_column(sa.Column("recruit_browser", sa.String(64), nullable=True))
        batch.add_column(sa.Column("opened_at", sa.DateTime(timezone=True), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("participant") as batch:
        batch.drop_column("opened_at")
        batch.drop_column("recruit_browser")
    with op.batch_alter_table("study") as batch:
        batch.drop_column("trust_external_ids")
    with op.batch_alter_table("experimenter") as batch:
        batch.drop_column("is_admin")
