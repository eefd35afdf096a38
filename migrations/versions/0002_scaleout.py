"""scale-out: trial.seen_at and worker_node; clips and checkpoints kept in the database

trial.seen_at: when a standby web process last saw the trial's participant.
trial.worker_node: where its worker runs (host, or Ray node).
stored_clip, stored_checkpoint: clips and checkpoints of trials run on other machines
(Ray executor), so no file system needs to be shared.

Revision ID: 0002_scaleout
Revises: 0002_hardening
Create Date: 2026-12-14 23:55:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0002_scaleout"
down_revision: str | None = "0002_hardening"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("trial", schema=None) as batch_op:
        batch_op.add_column(sa.Column("seen_at", sa.DateTime(timezone=True), nullable=True))
        batch_op.add_column(sa.Column("worker_node", sa.String(length=100), nullable=True))
    op.create_table(
        "stored_clip",
        sa.Column("path", sa.String(length=300), nullable=False),
        sa.Column("data", sa.LargeBinary(), nullable=False),
        sa.PrimaryKeyConstraint("path"),
    )
    op.create_table(
        "stored_checkpoint",
        sa.Column("trial_id", sa.Integer(), nullable=False),
        sa.Column("data", sa.LargeBinary(), nullable=False),
        sa.Column("saved_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(["trial_id"], ["trial.id"]),
        sa.PrimaryKeyConstraint("trial_id"),
    )


def downgrade() -> None:
    op.drop_table("stored_checkpoint")
    op.drop_table("stored_clip")
    with op.batch_alter_table("trial", schema=None) as batch_op:
        batch_op.drop_column("worker_node")
        batch_op.drop_column("seen_at")
