"""participant experience: public study links, catch queries, provenance

Revision ID: 0003_px
Revises: 0002_scaleout
Create Date: 2026-12-15 00:10:00

study: ``slug`` (the public link ``/s/<slug>``), ``external_id_param`` (the query-string
name of the recruiter's id), ``completion_code`` / ``completion_url`` (the thanks page),
``recruit_cap`` (most participants the public link assigns), ``catch_rate`` (share of
known-answer queries). participant: ``external_id`` (unique per study) and
``recruited_at``. trial: ``code_version``, ``learner_seed``, ``checkpoint_sha256``.
query: ``catch``, ``expected_answer``, ``clip_sha256`` / ``clip_sha256_b``.
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0003_px"
down_revision: str | None = "0002_scaleout"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("study") as batch:
        batch.add_column(sa.Column("slug", sa.String(80), nullable=True))
        batch.add_column(sa.Column("external_id_param", sa.String(40), nullable=True))
        batch.add_column(sa.Column("completion_code", sa.String(80), nullable=True))
        batch.add_column(sa.Column("completion_url", sa.String(500), nullable=True))
        batch.add_column(sa.Column("recruit_cap", sa.Integer(), nullable=True))
        batch.add_column(sa.Column("catch_rate", sa.Float(), nullable=True))
        batch.create_unique_constraint("uq_study_slug", ["slug"])
    with op.batch_alter_table("participant") as batch:
        batch.add_column(sa.Column("external_id", sa.String(200), nullable=True))
        batch.add_column(sa.Column("recruited_at", sa.DateTime(timezone=True), nullable=True))
        batch.create_unique_constraint("uq_participant_external", ["study_id", "external_id"])
    with op.batch_alter_table("trial") as batch:
        batch.add_column(sa.Column("code_version", sa.String(80), nullable=True))
        batch.add_column(sa.Column("learner_seed", sa.Integer(), nullable=True))
        batch.add_column(sa.Column("checkpoint_sha256", sa.String(64), nullable=True))
    with op.batch_alter_table("query") as batch:
        batch.add_column(sa.Column("catch", sa.Boolean(), nullable=True))
        batch.add_column(sa.Column("expected_answer", sa.Integer(), nullable=True))
        batch.add_column(sa.Column("clip_sha256", sa.String(64), nullable=True))
        batch.add_column(sa.Column("clip_sha256_b", sa.String(64), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("query") as batch:
        for name in ("clip_sha256_b", "clip_sha256", "expected_answer", "catch"):
            batch.drop_column(name)
    with op.batch_alter_table("trial") as batch:
        for name in ("checkpoint_sha256", "learner_seed", "code_version"):
            batch.drop_column(name)
    with op.batch_alter_table("participant") as batch:
        batch.drop_constraint("uq_participant_external", type_="unique")
        batch.drop_column("recruited_at")
        batch.drop_column("external_id")
    with op.batch_alter_table("study") as batch:
        batch.drop_constraint("uq_study_slug", type_="unique")
        for name in (
            "catch_rate",
            "recruit_cap",
            "completion_url",
            "completion_code",
            "external_id_param",
            "slug",
        ):
            batch.drop_column(name)
