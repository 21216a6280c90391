"""uploaded maps keep what the world list shows of them (geometry, starts, free area), so
listing worlds after a restart rebuilds no map

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-25 14:00:00
"""

import sqlalchemy as sa
from alembic import op

revision = "0005"
down_revision = "0004"
branch_labels = None
depends_on = None


def upgrade() -> None:
    # Null for maps uploaded before this revision: the server fills it at their first listing.
    with op.batch_alter_table("uploaded_maps") as batch:
        batch.add_column(sa.Column("info", sa.Text(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("uploaded_maps") as batch:
        batch.drop_column("info")
