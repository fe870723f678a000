"""Robot calibrations: each submitted probe or camera calibration kept as a numbered version.

Revision ID: 0004_robot_calibrations
Revises: 0003_dicom_archive
Create Date: 2026-12-21 19:30:00.000000
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op
from sqlalchemy.dialects import postgresql

revision: str = "0004_robot_calibrations"
down_revision: str | None = "0003_dicom_archive"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

JSON_DOC = sa.JSON().with_variant(postgresql.JSONB(), "postgresql")


def upgrade() -> None:
    op.create_table(
        "robot_calibrations",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("robot_id", sa.Integer(), nullable=False),
        sa.Column(
            "kind",
            sa.Enum("probe", "camera", name="calibration_kind", native_enum=False, create_constraint=True, length=16),
            nullable=False,
        ),
        sa.Column("version", sa.Integer(), nullable=False),
        sa.Column("document", JSON_DOC, nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("created_by_id", sa.Integer(), nullable=True),
        sa.CheckConstraint("version >= 1", name=op.f("ck_robot_calibrations_version_positive")),
        sa.ForeignKeyConstraint(
            ["robot_id"], ["robots.id"], name=op.f("fk_robot_calibrations_robot_id_robots"), ondelete="CASCADE"
        ),
        sa.ForeignKeyConstraint(
            ["created_by_id"], ["users.id"], name=op.f("fk_robot_calibrations_created_by_id_users"), ondelete="SET NULL"
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_robot_calibrations")),
        sa.UniqueConstraint("robot_id", "kind", "version", name="uq_robot_calibrations_robot_kind_version"),
    )
    op.create_index(op.f("ix_robot_calibrations_robot_id"), "robot_calibrations", ["robot_id"], unique=False)


def downgrade() -> None:
    op.drop_index(op.f("ix_robot_calibrations_robot_id"), table_name="robot_calibrations")
    op.drop_table("robot_calibrations")
