"""a condition's budget and parameters stored once, complete

Revision ID: 0007_budget_once
Revises: 0006_study_names
Create Date: 2026-12-24 00:20:00

condition.params: every row holds its complete parameters (a row that left some out gets
the defaults of its task and algorithm, as they were read until now), so readers take the
stored value as it is. trial.total_steps goes: a trial's budget is its condition's
``budget`` (steps for evaluative guidance, queries for preference), stored once.
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0007_budget_once"
down_revision: str | None = "0006_study_names"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def _complete_params() -> None:
    """Fill each condition's params with the catalog's defaults for what it leaves out."""
    from learners import catalog

    bind = op.get_bind()
    study = sa.table("study", sa.column("id"), sa.column("task"), sa.column("guidance"))
    condition = sa.table(
        "condition", sa.column("id"), sa.column("study_id"), sa.column("algo"),
        sa.column("params", sa.JSON),
    )  # fmt: skip
    rows = bind.execute(
        sa.select(condition.c.id, condition.c.algo, condition.c.params, study.c.task, study.c.guidance)
        .join(study, study.c.id == condition.c.study_id)
    ).all()  # fmt: skip
    for cid, algo, params, task, guidance in rows:
        try:
            full = catalog.resolve_params(guidance, task, algo, params or {})
        except (KeyError, ValueError):  # a type or algorithm this version does not offer
            continue
        if full != (params or {}):
            bind.execute(condition.update().where(condition.c.id == cid).values(params=full))


def upgrade() -> None:
    _complete_params()
    with op.batch_alter_table("trial") as batch:
        batch.drop_column("total_steps")


def downgrade() -> None:
    with op.batch_alter_table("trial") as batch:
        batch.add_column(sa.Column("total_steps", sa.Integer(), nullable=True))
    op.execute(
        "UPDATE trial SET total_steps = "
        "(SELECT budget FROM condition WHERE condition.id = trial.condition_id)"
    )
    with op.batch_alter_table("trial") as batch:
        batch.alter_column("total_steps", existing_type=sa.Integer(), nullable=False)
