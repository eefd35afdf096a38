"""hardening: server-side experimenter sessions, study owners and collaborators

Revision ID: 0002_hardening
Revises: 0002_arch
Create Date: 2026-12-14 23:50:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0002_hardening"
down_revision: str | None = "0002_arch"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "experimenter_session",
        sa.Column("id", sa.String(length=64), nullable=False),
        sa.Column("experimenter_id", sa.Integer(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("expires_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(["experimenter_id"], ["experimenter.id"], ondelete="CASCADE"),
        sa.PrimaryKeyConstraint("id"),
    )
    op.create_index(
        "ix_experimenter_session_experimenter_id", "experimenter_session", ["experimenter_id"]
    )
    op.create_table(
        "study_collaborator",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("study_id", sa.Integer(), nullable=False),
        sa.Column("experimenter_id", sa.Integer(), nullable=False),
        sa.Column("added_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(["study_id"], ["study.id"], ondelete="CASCADE"),
        sa.ForeignKeyConstraint(["experimenter_id"], ["experimenter.id"], ondelete="CASCADE"),
        sa.PrimaryKeyConstraint("id"),
        sa.UniqueConstraint("study_id", "experimenter_id"),
    )
    op.create_index("ix_study_collaborator_study_id", "study_collaborator", ["study_id"])
    with op.batch_alter_table("study") as batch:
        batch.add_column(sa.Column("owner_id", sa.Integer(), nullable=True))
        batch.create_foreign_key("fk_study_owner_id_experimenter", "experimenter", ["owner_id"], ["id"])


def downgrade() -> None:
    with op.batch_alter_table("study") as batch:
        batch.drop_constraint("fk_study_owner_id_experimenter", type_="foreignkey")
        batch.drop_column("owner_id")
    op.drop_index("ix_study_collaborator_study_id", table_name="study_collaborator")
    op.drop_table("study_collaborator")
    op.drop_index("ix_experimenter_session_experimenter_id", table_name="experimenter_session")
    op.drop_table("experimenter_session")
