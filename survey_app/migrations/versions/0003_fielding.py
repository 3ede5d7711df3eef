"""Fielding on Prolific: clip sources per format, attention checks, per-assignment media, endings, devices.

Revision ID: 0003
Revises: 0002
"""

import secrets

import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("stimulus", schema=None) as batch_op:
        batch_op.add_column(sa.Column("sources", sa.Text(), nullable=True))
        batch_op.add_column(sa.Column("is_attention", sa.Boolean(), server_default=sa.false(), nullable=False))
        batch_op.add_column(sa.Column("attention_panel", sa.String(length=1), nullable=True))
    with op.batch_alter_table("participant", schema=None) as batch_op:
        batch_op.add_column(sa.Column("pointer_coarse", sa.Boolean(), nullable=True))
        batch_op.add_column(sa.Column("os", sa.String(length=50), nullable=True))
        batch_op.add_column(sa.Column("ended_at", sa.DateTime(), nullable=True))
        batch_op.add_column(sa.Column("ended_reason", sa.String(length=100), nullable=True))
    with op.batch_alter_table("assignment", schema=None) as batch_op:
        batch_op.add_column(sa.Column("expected_answer", sa.String(length=3), nullable=True))
        batch_op.add_column(sa.Column("media_token", sa.String(length=64), nullable=True))
        batch_op.add_column(sa.Column("media_bytes", sa.Integer(), server_default="0", nullable=False))
        batch_op.add_column(sa.Column("media_size", sa.Integer(), nullable=True))
        batch_op.add_column(sa.Column("media_first_at", sa.DateTime(), nullable=True))
        batch_op.add_column(sa.Column("play_started_at", sa.DateTime(), nullable=True))
        batch_op.create_unique_constraint(batch_op.f("uq_assignment_media_token"), ["media_token"])
    # Assignments from before: each gets its media token now, so their participants can go on.
    connection = op.get_bind()
    assignment = sa.table("assignment", sa.column("id", sa.Integer), sa.column("media_token", sa.String))
    for (assignment_id,) in connection.execute(sa.select(assignment.c.id)).all():
        connection.execute(
            assignment.update().where(assignment.c.id == assignment_id).values(media_token=secrets.token_urlsafe(24))
        )


def downgrade() -> None:
    with op.batch_alter_table("assignment", schema=None) as batch_op:
        batch_op.drop_constraint(batch_op.f("uq_assignment_media_token"), type_="unique")
        for name in (
            "play_started_at",
            "media_first_at",
            "media_size",
            "media_bytes",
            "media_token",
            "expected_answer",
        ):
            batch_op.drop_column(name)
    with op.batch_alter_table("participant", schema=None) as batch_op:
        for name in ("ended_reason", "ended_at", "os", "pointer_coarse"):
            batch_op.drop_column(name)
    with op.batch_alter_table("stimulus", schema=None) as batch_op:
        for name in ("attention_panel", "is_attention", "sources"):
            batch_op.drop_column(name)
