"""indexes for the per-mission reads the operator polls: panoramas, decisions and events by
mission in id order, and each mission's latest status event

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-19 21:40:00
"""

from alembic import op

revision = "0004"
down_revision = "0003"
branch_labels = None
depends_on = None

INDEXES = {
    "ix_panoramas_mission_id_id": ("panoramas", ["mission_id", "id"]),
    "ix_decisions_mission_id_id": ("decisions", ["mission_id", "id"]),
    "ix_events_mission_id_id": ("events", ["mission_id", "id"]),
    "ix_events_kind_mission_id_id": ("events", ["kind", "mission_id", "id"]),
}
"""Neither database indexes a foreign key by itself: without these, every mission's list,
its panoramas and its event replay scan the whole table."""


def upgrade() -> None:
    for name, (table, columns) in INDEXES.items():
        op.create_index(name, table, columns)


def downgrade() -> None:
    for name, (table, _columns) in INDEXES.items():
        op.drop_index(name, table_name=table)
