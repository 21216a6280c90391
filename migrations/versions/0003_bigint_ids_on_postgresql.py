"""ids, foreign keys and shared-byte counters are 64-bit on PostgreSQL

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-15 15:40:00
"""

import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None

COLUMNS = {
    "missions": ["id", "bytes_shared", "messages_shared"],
    "uploaded_maps": ["id"],
    "robots": ["id", "mission_id"],
    "panoramas": ["id", "mission_id", "robot_id"],
    "decisions": ["id", "mission_id", "robot_id"],
    "events": ["id", "mission_id"],
}


def upgrade() -> None:
    # SQLite's INTEGER is already 64-bit, and its INTEGER PRIMARY KEY must stay the rowid:
    # nothing to do there (models.BigInt is INTEGER on SQLite).
    if op.get_bind().dialect.name != "postgresql":
        return
    for table, columns in COLUMNS.items():
        for column in columns:
            op.alter_column(table, column, type_=sa.BigInteger(), existing_type=sa.Integer())
        # SERIAL made an integer sequence, which would stop at 2**31 - 1 all the same.
        op.execute(f"ALTER SEQUENCE {table}_id_seq AS bigint")


def downgrade() -> None:
    if op.get_bind().dialect.name != "postgresql":
        return
    for table, columns in COLUMNS.items():
        op.execute(f"ALTER SEQUENCE {table}_id_seq AS integer")
        for column in columns:
            op.alter_column(table, column, type_=sa.Integer(), existing_type=sa.BigInteger())
