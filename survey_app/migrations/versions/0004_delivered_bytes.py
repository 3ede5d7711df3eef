"""Watching proven by the bytes sent: one row per clip response instead of a count of bytes asked for.

Revision ID: 0004
Revises: 0003

A count of bytes asked for cannot tell a union of ranges from their sum, so it
is dropped rather than carried over: a participant in the middle of a trial
during the upgrade downloads the clip again when the page reloads.
"""

import sqlalchemy as sa
from alembic import op

revision = "0004"
down_revision = "0003"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "media_delivery",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("assignment_id", sa.Integer(), nullable=False),
        sa.Column("fmt", sa.String(length=10), nullable=False),
        sa.Column("size", sa.BigInteger(), nullable=False),
        sa.Column("first_byte", sa.BigInteger(), nullable=False),
        sa.Column("end_byte", sa.BigInteger(), nullable=True),
        sa.Column("sender", sa.String(length=20), nullable=False),
        sa.Column("opened_at", sa.DateTime(), nullable=False),
        sa.Column("closed_at", sa.DateTime(), nullable=True),
        sa.ForeignKeyConstraint(["assignment_id"], ["assignment.id"]),
        sa.PrimaryKeyConstraint("id"),
    )
    op.create_index("ix_media_delivery_assignment_id", "media_delivery", ["assignment_id"], unique=False)
    with op.batch_alter_table("assignment", schema=None) as batch_op:
        for name in ("media_first_at", "media_size", "media_bytes"):
            batch_op.drop_column(name)


def downgrade() -> None:
    with op.batch_alter_table("assignment", schema=None) as batch_op:
        batch_op.add_column(sa.Column("media_bytes", sa.Integer(), server_default="0", nullable=False))
        batch_op.add_column(sa.Column("media_size", sa.Integer(), nullable=True))
        batch_op.add_column(sa.Column("media_first_at", sa.DateTime(), nullable=True))
    op.drop_index("ix_media_delivery_assignment_id", table_name="media_delivery")
    op.drop_table("media_delivery")
