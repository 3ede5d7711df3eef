"""Questionnaires: each submitted page (block, occasion, strategy, the clip it rated) and its items' answers;
single-robot stimuli.

Revision ID: 0006
Revises: 0005
"""

import sqlalchemy as sa
from alembic import op

revision = "0006"
down_revision = "0005"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("stimulus", schema=None) as batch_op:
        batch_op.add_column(sa.Column("is_solo", sa.Boolean(), server_default=sa.false(), nullable=False))
    op.create_table(
        "questionnaire_response",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("participant_id", sa.Integer(), nullable=False),
        sa.Column("block", sa.String(length=40), nullable=False),
        sa.Column("occasion", sa.String(length=10), nullable=False),
        sa.Column("strategy", sa.String(length=100), nullable=False),
        sa.Column("assignment_id", sa.Integer(), nullable=True),
        sa.Column("idempotency_key", sa.String(length=64), nullable=False),
        sa.Column("answered_at", sa.DateTime(), nullable=False),
        sa.ForeignKeyConstraint(["participant_id"], ["participant.id"]),
        sa.ForeignKeyConstraint(["assignment_id"], ["assignment.id"]),
        sa.PrimaryKeyConstraint("id"),
        sa.UniqueConstraint("idempotency_key"),
        sa.UniqueConstraint("participant_id", "block", "occasion", "strategy"),
    )
    op.create_index(
        "ix_questionnaire_response_participant_id", "questionnaire_response", ["participant_id"], unique=False
    )
    op.create_table(
        "questionnaire_answer",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("response_id", sa.Integer(), nullable=False),
        sa.Column("item", sa.String(length=40), nullable=False),
        sa.Column("value", sa.Text(), nullable=False),
        sa.Column("detail", sa.Text(), nullable=False),
        sa.ForeignKeyConstraint(["response_id"], ["questionnaire_response.id"]),
        sa.PrimaryKeyConstraint("id"),
        sa.UniqueConstraint("response_id", "item"),
    )


def downgrade() -> None:
    op.drop_table("questionnaire_answer")
    op.drop_index("ix_questionnaire_response_participant_id", table_name="questionnaire_response")
    op.drop_table("questionnaire_response")
    with op.batch_alter_table("stimulus", schema=None) as batch_op:
        batch_op.drop_column("is_solo")
