"""missions record the area their team map knows to be free

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-14 22:05:00
"""

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("missions") as batch:
        batch.add_column(sa.Column("area_covered_m2", sa.Float(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("missions") as batch:
        batch.drop_column("area_covered_m2")
