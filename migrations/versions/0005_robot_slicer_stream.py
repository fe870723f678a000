"""Robot slicer stream: each robot keeps its own 3D Slicer (OpenIGTLink) stream setting, off until enabled.

Revision ID: 0005_robot_slicer_stream
Revises: 0004_robot_calibrations
Create Date: 2026-12-21 23:10:00.000000
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op
from sqlalchemy.dialects import postgresql

revision: str = "0005_robot_slicer_stream"
down_revision: str | None = "0004_robot_calibrations"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

JSON_DOC = sa.JSON(none_as_null=True).with_variant(postgresql.JSONB(none_as_null=True), "postgresql")


def upgrade() -> None:
    # Nullable: a plain ADD COLUMN on both dialects; existing robots read NULL, which is "off".
    op.add_column("robots", sa.Column("slicer_stream", JSON_DOC, nullable=True))


def downgrade() -> None:
    op.drop_column("robots", "slicer_stream")
