"""study names unique per owner, not across the server

Revision ID: 0006_study_names
Revises: 0005_access
Create Date: 2026-12-23 18:20:00

study: the unique constraint on ``name`` becomes one on (``owner_id``, ``name``), so two
experimenters may give their studies the same name and a refused name tells nothing of
another's studies (slugs, the public links, stay unique across the server).
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0006_study_names"
down_revision: str | None = "0005_access"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

#: names the constraints SQLite keeps unnamed, so a batch (table copy) can drop them
NAMING = {"uq": "uq_%(table_name)s_%(column_0_name)s"}


def _unique_on(columns: list[str]) -> str:
    """The name of the study table's unique constraint on ``columns`` (by NAMING if none)."""
    for found in sa.inspect(op.get_bind()).get_unique_constraints("study"):
        if found["column_names"] == columns:
            return found["name"] or NAMING["uq"] % {
                "table_name": "study",
                "column_0_name": columns[0],
            }
    raise RuntimeError(f"no unique constraint on study{tuple(columns)}")


def upgrade() -> None:
    old = _unique_on(["name"])
    with op.batch_alter_table("study", naming_convention=NAMING) as batch:
        batch.drop_constraint(old, type_="unique")
        batch.create_unique_constraint("uq_study_owner_name", ["owner_id", "name"])


def downgrade() -> None:
    with op.batch_alter_table("study", naming_convention=NAMING) as batch:
        batch.drop_constraint("uq_study_owner_name", type_="unique")
        batch.create_unique_constraint("uq_study_name", ["name"])
